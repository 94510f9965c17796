/* esg_log.h: leveled logging to stderr for the daemon and the programs. */
#ifndef ESG_LOG_H
#define ESG_LOG_H

typedef enum { ESG_LOG_ERROR = 0, ESG_LOG_WARN, ESG_LOG_INFO, ESG_LOG_DEBUG } esg_log_level;

/* Messages above `level` are dropped (default ESG_LOG_INFO). Set it once at
   start-up, before threads run. `tag` prefixes every line ("esgd"); borrowed,
   must stay valid. */
void esg_log_setup(const char *tag, esg_log_level level);

/* One line to stderr: "<time> <tag> <LEVEL> message". Thread-safe (one
   write per line). */
void esg_log(esg_log_level level, const char *fmt, ...) __attribute__((format(printf, 2, 3)));

#endif
