/* esg_zap.c: CURVE key files, keygen, and the ZAP allow-list handler. */
#include "esg_zap.h"

#include "esg_log.h"

#include <errno.h>
#include <fcntl.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>
#include <zmq.h>

#define ZAP_ENDPOINT "inproc://zeromq.zap.01"
#define ZAP_FRAMES 8

struct esg_zap {
    void *sock;                   /* REP bound on ZAP_ENDPOINT          */
    unsigned char (*key)[32];     /* [nkey] allowed public keys (binary) */
    size_t nkey;
    unsigned long accepted, refused;
};

/* A line's key: strip blanks; "" for a comment or blank line. */
static char *trim(char *line)
{
    while (*line == ' ' || *line == '\t')
        line++;
    size_t n = strlen(line);
    while (n && (line[n - 1] == '\n' || line[n - 1] == '\r' || line[n - 1] == ' ' ||
                 line[n - 1] == '\t'))
        line[--n] = '\0';
    if (line[0] == '#')
        line[0] = '\0';
    return line;
}

static int z85_ok(const char *s, unsigned char bin[32])
{
    unsigned char tmp[32];
    return strlen(s) == 40 && zmq_z85_decode(bin ? bin : tmp, s) != NULL;
}

esg_status esg_zap_read_key(const char *path, char out[41], esg_error_t *err)
{
    FILE *fp = fopen(path, "r");
    if (!fp)
        return esg_error_set(err, ESG_EIO, "%s: %s", path, strerror(errno));
    char line[512];
    esg_status st = esg_error_set(err, ESG_EINVAL, "%s: no key in the file", path);
    while (fgets(line, sizeof line, fp)) {
        char *k = trim(line);
        if (!k[0])
            continue;
        if (z85_ok(k, NULL)) {
            memcpy(out, k, 41);
            st = ESG_OK;
        } else {
            st = esg_error_set(err, ESG_EINVAL, "%s: not a 40-character Z85 key", path);
        }
        break;
    }
    fclose(fp);
    return st;
}

esg_status esg_zap_read_secret(const char *path, char out[41], esg_error_t *err)
{
    FILE *fp = fopen(path, "r");
    if (!fp)
        return esg_error_set(err, ESG_EIO, "%s: %s", path, strerror(errno));
    char line[512];
    int public = 0;
    while (fgets(line, sizeof line, fp))
        if (line[0] == '#' && strstr(line, "public key"))
            public = 1;
    fclose(fp);
    if (public)
        return esg_error_set(err, ESG_EINVAL,
                             "%s is a public key (esgd keygen PREFIX writes the secret key to "
                             "PREFIX.key, the public one to PREFIX.pub)", path);
    return esg_zap_read_key(path, out, err);
}

esg_status esg_zap_check_secret(const esg_zap_t *self, const char secret[41], char pub[41],
                                esg_error_t *err)
{
    if (zmq_curve_public(pub, secret) != 0)
        return esg_error_set(err, ESG_EINVAL, "--curve-secret: not a CURVE secret key");
    unsigned char bin[32];
    if (!zmq_z85_decode(bin, secret))
        return esg_error_set(err, ESG_EINVAL, "--curve-secret: not a Z85 key");
    for (size_t k = 0; k < self->nkey; k++)
        if (memcmp(bin, self->key[k], 32) == 0)
            return esg_error_set(err, ESG_EINVAL,
                                 "--curve-secret holds a key of the --allow-keys list: a client's "
                                 "public key given as the server's secret (every handshake "
                                 "would fail)");
    return ESG_OK;
}

esg_zap_t *esg_zap_new(void *zctx, const char *allow_file, esg_error_t *err)
{
    esg_zap_t *self = calloc(1, sizeof *self);
    FILE *fp = fopen(allow_file, "r");
    if (!self || !fp) {
        esg_error_set(err, self ? ESG_EIO : ESG_ENOMEM, "--allow-keys %s: %s", allow_file,
                      strerror(errno));
        goto fail;
    }
    char line[512];
    size_t cap = 0, lineno = 0;
    while (fgets(line, sizeof line, fp)) {
        lineno++;
        char *k = trim(line);
        if (!k[0])
            continue;
        if (self->nkey == cap) {
            size_t c = cap ? 2 * cap : 16;
            void *p = realloc(self->key, c * sizeof *self->key);
            if (!p) {
                esg_error_set(err, ESG_ENOMEM, "--allow-keys: out of memory");
                goto fail;
            }
            self->key = p;
            cap = c;
        }
        if (!z85_ok(k, self->key[self->nkey])) {
            esg_error_set(err, ESG_EINVAL, "--allow-keys %s:%zu: not a 40-character Z85 key",
                          allow_file, lineno);
            goto fail;
        }
        self->nkey++;
    }
    fclose(fp);
    fp = NULL;
    int linger = 0;
    self->sock = zmq_socket(zctx, ZMQ_REP);
    if (!self->sock || zmq_setsockopt(self->sock, ZMQ_LINGER, &linger, sizeof linger) ||
        zmq_bind(self->sock, ZAP_ENDPOINT)) {
        esg_error_set(err, ESG_EIO, "ZAP handler: %s", zmq_strerror(errno));
        goto fail;
    }
    return self;
fail:
    if (fp)
        fclose(fp);
    esg_zap_destroy(&self);
    return NULL;
}

void esg_zap_destroy(esg_zap_t **self_p)
{
    if (!self_p || !*self_p)
        return;
    esg_zap_t *self = *self_p;
    if (self->sock)
        zmq_close(self->sock);
    free(self->key);
    free(self);
    *self_p = NULL;
}

void *esg_zap_socket(const esg_zap_t *self)
{
    return self->sock;
}

size_t esg_zap_keys(const esg_zap_t *self)
{
    return self->nkey;
}

void esg_zap_counts(const esg_zap_t *self, unsigned long *accepted, unsigned long *refused)
{
    *accepted = self->accepted;
    *refused = self->refused;
}

static int frame_is(const zmq_msg_t *m, const char *s)
{
    size_t n = strlen(s);
    return zmq_msg_size((zmq_msg_t *)m) == n && memcmp(zmq_msg_data((zmq_msg_t *)m), s, n) == 0;
}

/* One request: [version, request id, domain, address, identity, mechanism,
   credentials...]; reply [version, request id, status, text, user id, metadata]. */
static void serve_one(esg_zap_t *self)
{
    zmq_msg_t f[ZAP_FRAMES], extra;
    size_t n = 0;
    int more = 1;
    zmq_msg_init(&extra);
    while (more) {
        zmq_msg_t *m = n < ZAP_FRAMES ? &f[n] : &extra;
        if (m != &extra)
            zmq_msg_init(m);
        if (zmq_msg_recv(m, self->sock, n ? 0 : ZMQ_DONTWAIT) < 0) {
            if (m != &extra)
                zmq_msg_close(m);
            for (size_t k = 0; k < n; k++)
                zmq_msg_close(&f[k]);
            zmq_msg_close(&extra);
            return;
        }
        more = zmq_msg_more(m);
        if (m != &extra)
            n++;
    }
    zmq_msg_close(&extra);
    const char *status = "400", *text = "refused";
    char user[41] = "";
    if (n < 6 || !frame_is(&f[0], "1.0")) {
        status = "500";
        text = "malformed ZAP request";
    } else if (!frame_is(&f[2], ESG_ZAP_DOMAIN)) {
        text = "unknown ZAP domain";
    } else if (!frame_is(&f[5], "CURVE") || n < 7 || zmq_msg_size(&f[6]) != 32) {
        text = "CURVE required";
    } else {
        for (size_t k = 0; k < self->nkey; k++)
            if (memcmp(zmq_msg_data(&f[6]), self->key[k], 32) == 0) {
                status = "200";
                text = "OK";
                zmq_z85_encode(user, self->key[k], 32);
                break;
            }
        if (status[0] != '2')
            text = "client key not allowed";
    }
    if (status[0] == '2')
        self->accepted++;
    else
        self->refused++;
    esg_log(status[0] == '2' ? ESG_LOG_DEBUG : ESG_LOG_INFO, "ZAP: %s %s", status, text);
    const void *rid = n > 1 ? zmq_msg_data(&f[1]) : "";
    size_t rlen = n > 1 ? zmq_msg_size(&f[1]) : 0;
    zmq_send(self->sock, "1.0", 3, ZMQ_SNDMORE);
    zmq_send(self->sock, rid, rlen, ZMQ_SNDMORE);
    zmq_send(self->sock, status, 3, ZMQ_SNDMORE);
    zmq_send(self->sock, text, strlen(text), ZMQ_SNDMORE);
    zmq_send(self->sock, user, strlen(user), ZMQ_SNDMORE);
    zmq_send(self->sock, "", 0, 0);
    for (size_t k = 0; k < n; k++)
        zmq_msg_close(&f[k]);
}

void esg_zap_serve(esg_zap_t *self)
{
    for (int k = 0; k < 64; k++) {
        int ev = 0;
        size_t sz = sizeof ev;
        if (zmq_getsockopt(self->sock, ZMQ_EVENTS, &ev, &sz) || !(ev & ZMQ_POLLIN))
            return;
        serve_one(self);
    }
}

static int write_key(const char *path, const char *key, const char *what, mode_t mode)
{
    int fd = open(path, O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, mode);
    if (fd < 0) {
        fprintf(stderr, "esgd keygen: %s: %s\n", path, strerror(errno));
        return -1;
    }
    char buf[256];
    int n = snprintf(buf, sizeof buf, "# esgd CURVE %s key (Z85)\n%s\n", what, key);
    int bad = write(fd, buf, (size_t)n) != n;
    bad |= fsync(fd) != 0;
    bad |= close(fd) != 0;
    if (bad)
        fprintf(stderr, "esgd keygen: %s: %s\n", path, strerror(errno));
    return bad ? -1 : 0;
}

int esg_zap_keygen_main(int argc, char **argv)
{
    if (argc != 2 || argv[1][0] == '-') {
        fprintf(argc == 2 ? stdout : stderr,
                "usage: esgd keygen PREFIX\n"
                "  writes PREFIX.key (CURVE secret key, mode 0600, for --curve-secret or a\n"
                "  client's ESG_CURVE_KEY) and PREFIX.pub (its public key: a line of\n"
                "  --allow-keys, or a client's ESG_CURVE_SERVER_KEY); prints the public key.\n"
                "  Existing files are never overwritten.\n");
        return argc == 2 && (!strcmp(argv[1], "--help") || !strcmp(argv[1], "-h")) ? 0 : 2;
    }
    if (!zmq_has("curve")) {
        fprintf(stderr, "esgd keygen: this libzmq has no CURVE support\n");
        return 1;
    }
    char pub[41], sec[41], path[4096];
    if (zmq_curve_keypair(pub, sec)) {
        fprintf(stderr, "esgd keygen: %s\n", zmq_strerror(errno));
        return 1;
    }
    snprintf(path, sizeof path, "%s.key", argv[1]);
    if (write_key(path, sec, "secret", 0600))
        return 1;
    snprintf(path, sizeof path, "%s.pub", argv[1]);
    if (write_key(path, pub, "public", 0644))
        return 1;
    printf("%s\n", pub);
    return 0;
}
