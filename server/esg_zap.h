/* esg_zap.h: CURVE security for esgd: key files, `esgd keygen`, and a ZAP
   handler (RFC 27) on inproc://zeromq.zap.01 that lets in only the CURVE
   client public keys of an allow-list (--allow-keys FILE). The handler is
   served from the daemon's poll loop; it never blocks. */
#ifndef ESG_ZAP_H
#define ESG_ZAP_H

#include "esg_error.h"

#include <stddef.h>

/* The ZAP domain the ROUTER asks for; other domains are refused. */
#define ESG_ZAP_DOMAIN "esg"

/* Read a key file: the first line that is not empty and does not start with
   '#' must be a 40-character Z85 key. out receives it NUL-terminated. */
esg_status esg_zap_read_key(const char *path, char out[41], esg_error_t *err);

/* The same for the daemon's secret key, refusing a file that keygen marked
   as a public key (a .pub given as --curve-secret refused every client,
   silently). */
esg_status esg_zap_read_secret(const char *path, char out[41], esg_error_t *err);

typedef struct esg_zap esg_zap_t;

/* Check the daemon's secret against the allow-list (an allowed public key
   given as the secret is refused) and derive its public key into pub. */
esg_status esg_zap_check_secret(const esg_zap_t *self, const char secret[41], char pub[41],
                                esg_error_t *err);

/* Load the allow-list (one Z85 public key per line, '#' comments) and bind
   the handler on zctx. NULL with err filled on a bad file or socket. */
esg_zap_t *esg_zap_new(void *zctx, const char *allow_file, esg_error_t *err);
void esg_zap_destroy(esg_zap_t **self_p);

/* The REP socket to poll (borrowed). */
void *esg_zap_socket(const esg_zap_t *self);

/* Answer every pending ZAP request. */
void esg_zap_serve(esg_zap_t *self);

/* Keys allowed; handshakes accepted and refused so far. */
size_t esg_zap_keys(const esg_zap_t *self);
void esg_zap_counts(const esg_zap_t *self, unsigned long *accepted, unsigned long *refused);

/* `esgd keygen PREFIX`: write PREFIX.key (secret, mode 0600) and PREFIX.pub
   and print the public key. Returns the exit status. */
int esg_zap_keygen_main(int argc, char **argv);

#endif
