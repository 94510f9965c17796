/* esg_daemon.h: the esgd daemon (JSON-RPC over ZeroMQ). */
#ifndef ESG_DAEMON_H
#define ESG_DAEMON_H

/* Parses the daemon's options and serves until SIGINT/SIGTERM; returns the
   process exit status. */
int esg_daemon_main(int argc, char **argv);

#endif
