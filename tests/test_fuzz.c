/* test_fuzz.c: hostile input straight into the daemon's dispatcher
   (esg_server_handle, through tests/fuzz_harness.h: no socket on the way
   in, the real pool and replies read back from a DEALER): a table of more
   than 40 kinds of bad input, each with its expected error code and a
   valid request answered after it; a bounded, deterministic mutation
   fuzzer over valid requests (byte flips, truncation, garbage, wrong types
   and shapes, NaN/Inf, huge numbers, deep nesting, duplicate and
   case-variant keys, frame references to missing or wrong-sized frames);
   and a replay of the libFuzzer seed corpus (tests/fuzz/corpus). Every
   message must get a proper JSON-RPC reply or none (notifications), and the
   daemon must stay alive and consistent. */
#include "fuzz_harness.h"

#include <check.h>
#include <dirent.h>
#include <math.h>
#include <stdint.h>

/* A session with surface "s" (a plane), patches "p" (5x5, solved) and "q"
   (7x7), so that every kind of object exists for the bad requests. */
static void fh_populate(fh_t *h)
{
    ck_assert(fh_probe(h, "hello", "{\"protocol\":\"esg/1.0\"}", 0));
    ck_assert(fh_probe(h, "session.open", NULL, 0));
    ck_assert(fh_probe(h, "surface.define",
                       "{\"surface\":{\"name\":\"s\",\"kind\":\"builtin\",\"builtin\":\"plane\"}}",
                       0));
    ck_assert(fh_probe(h, "patch.define",
                       "{\"patch\":{\"name\":\"p\",\"surface\":\"s\",\"dims\":[5,5],\"edges\":"
                       "{\"imin\":{\"u\":0},\"imax\":{\"u\":1},\"jmin\":{\"v\":0},\"jmax\":{\"v\":1}}}}",
                       0));
    ck_assert(fh_probe(h, "patch.define",
                       "{\"patch\":{\"name\":\"q\",\"surface\":\"s\",\"dims\":[7,7],\"edges\":"
                       "{\"imin\":{\"u\":0},\"imax\":{\"u\":1},\"jmin\":{\"v\":0},\"jmax\":{\"v\":1}}}}",
                       0));
    /* Solve p and wait for its reply. */
    snprintf(h->want, sizeof h->want, "\"solve-1\"");
    h->want_got = 0;
    fh_feed_text(h, "{\"jsonrpc\":\"2.0\",\"id\":\"solve-1\",\"method\":\"solve\","
                    "\"params\":{\"patches\":[\"p\"],\"progress\":false}}");
    double end = esg_rpc_now() + 20;
    while (!h->want_got && esg_rpc_now() < end)
        fh_pump(h, 20);
    h->want[0] = '\0';
    ck_assert_msg(h->want_got && h->want_code == 0, "the setup solve failed (%d)", h->want_code);
}

/* ---- the table ---- */

#define R(M, P) "{\"jsonrpc\":\"2.0\",\"id\":7,\"method\":\"" M "\",\"params\":" P "}"

typedef struct {
    const char *what;
    const char *text;     /* frame 0                                      */
    const void *extra;    /* one extra frame, or NULL                     */
    size_t extra_len;
    int too_many;         /* the receive loop drained extra frames        */
    int code;             /* expected error code                          */
} bad_t;

static const double eight[8] = {0, 0.5, 1, 0, 0.5, 1, 0, 1};

static const bad_t table[] = {
    {"empty frame", "", NULL, 0, 0, -32700},
    {"not JSON", "hello", NULL, 0, 0, -32700},
    {"unterminated object", "{\"jsonrpc\":\"2.0\",\"id\":1", NULL, 0, 0, -32700},
    {"trailing garbage", "{\"jsonrpc\":\"2.0\",\"id\":1,\"method\":\"status\"} x", NULL, 0, 0,
     -32700},
    {"two objects", "{\"jsonrpc\":\"2.0\",\"id\":1,\"method\":\"status\"}{}", NULL, 0, 0, -32700},
    {"NaN literal", R("surface.define", "{\"surface\":{\"name\":\"n\",\"kind\":\"builtin\","
                                        "\"builtin\":\"plane\",\"params\":{\"ox\":NaN}}}"),
     NULL, 0, 0, -32700},
    {"Infinity literal", R("hello", "{\"protocol\":Infinity}"), NULL, 0, 0, -32700},
    {"leading zero", R("solve", "{\"solver\":{\"max_iter\":01}}"), NULL, 0, 0, -32700},
    {"NUL escape", R("hello", "{\"protocol\":\"esg/1.0\\u0000\"}"), NULL, 0, 0, -32700},
    {"raw control char", "{\"jsonrpc\":\"2.0\",\"id\":1,\"method\":\"st\001atus\"}", NULL, 0, 0,
     -32700},
    {"deep nesting", NULL, NULL, 0, 0, -32700},   /* built below */
    {"batch", "[{\"jsonrpc\":\"2.0\",\"id\":1,\"method\":\"status\"}]", NULL, 0, 0, -32600},
    {"a number", "42", NULL, 0, 0, -32600},
    {"jsonrpc 1.0", "{\"jsonrpc\":\"1.0\",\"id\":1,\"method\":\"status\"}", NULL, 0, 0, -32600},
    {"no jsonrpc", "{\"id\":1,\"method\":\"status\"}", NULL, 0, 0, -32600},
    {"method not a string", "{\"jsonrpc\":\"2.0\",\"id\":1,\"method\":5}", NULL, 0, 0, -32600},
    {"object id", "{\"jsonrpc\":\"2.0\",\"id\":{},\"method\":\"status\"}", NULL, 0, 0, -32600},
    {"unknown envelope member", "{\"jsonrpc\":\"2.0\",\"id\":1,\"method\":\"status\",\"x\":1}",
     NULL, 0, 0, -32600},
    {"case-variant envelope key",
     "{\"jsonrpc\":\"2.0\",\"id\":1,\"method\":\"hello\",\"Params\":{}}", NULL, 0, 0, -32600},
    {"duplicate envelope key",
     "{\"jsonrpc\":\"2.0\",\"id\":1,\"method\":\"status\",\"method\":\"stats\"}", NULL, 0, 0,
     -32600},
    {"duplicate params key", R("patch.delete", "{\"name\":\"p\",\"name\":\"q\"}"), NULL, 0, 0,
     -32600},
    {"params a string", R("status", "\"x\""), NULL, 0, 0, -32600},
    {"params an array", R("status", "[1]"), NULL, 0, 0, -32602},
    {"unknown method", R("nope", "{}"), NULL, 0, 0, -32601},
    {"case-variant method", R("STATUS", "{}"), NULL, 0, 0, -32601},
    {"unknown params key", R("status", "{\"verbose\":true}"), NULL, 0, 0, -32602},
    {"case-variant params key", R("grid.get", "{\"Patch\":\"p\"}"), NULL, 0, 0, -32602},
    {"protocol major 2", R("hello", "{\"protocol\":\"esg/2.0\"}"), NULL, 0, 0, -32001},
    {"protocol malformed", R("hello", "{\"protocol\":\"esg/1\"}"), NULL, 0, 0, -32602},
    {"protocol a number", R("hello", "{\"protocol\":1.0}"), NULL, 0, 0, -32602},
    {"bad token", R("session.resume", "{\"session\":\"s1\",\"token\":\"00\"}"), NULL, 0, 0,
     -32002},
    {"unknown session", R("session.resume", "{\"session\":\"s999999\",\"token\":\"00\"}"), NULL,
     0, 0, -32002},
    {"existing surface", R("surface.define", "{\"surface\":{\"name\":\"s\",\"kind\":\"builtin\","
                                             "\"builtin\":\"plane\"}}"),
     NULL, 0, 0, -32004},
    {"unknown builtin", R("surface.define", "{\"surface\":{\"name\":\"t\",\"kind\":\"builtin\","
                                            "\"builtin\":\"klein\"}}"),
     NULL, 0, 0, -32602},
    {"unknown kind", R("surface.define", "{\"surface\":{\"name\":\"t\",\"kind\":\"nurbs\"}}"),
     NULL, 0, 0, -32602},
    {"name with a slash", R("surface.define", "{\"surface\":{\"name\":\"a/b\",\"kind\":"
                                              "\"builtin\",\"builtin\":\"plane\"}}"),
     NULL, 0, 0, -32602},
    {"huge builtin parameter", R("surface.define", "{\"surface\":{\"name\":\"t\",\"kind\":"
                                                   "\"builtin\",\"builtin\":\"plane\","
                                                   "\"params\":{\"ox\":1e999}}}"),
     NULL, 0, 0, -32602},
    {"patch on a missing surface",
     R("patch.define", "{\"patch\":{\"name\":\"r\",\"surface\":\"zz\",\"dims\":[5,5]}}"), NULL, 0,
     0, -32003},
    {"patch dims too small",
     R("patch.define", "{\"patch\":{\"name\":\"r\",\"surface\":\"s\",\"dims\":[1,1],\"edges\":"
                       "{\"imin\":{\"u\":0},\"imax\":{\"u\":1},\"jmin\":{\"v\":0},\"jmax\":{\"v\":1}}}}"),
     NULL, 0, 0, -32602},
    {"patch dims over the limit",
     R("patch.define", "{\"patch\":{\"name\":\"r\",\"surface\":\"s\",\"dims\":[1000,1000],"
                       "\"edges\":{\"imin\":{\"u\":0},\"imax\":{\"u\":1},\"jmin\":{\"v\":0},"
                       "\"jmax\":{\"v\":1}}}}"),
     NULL, 0, 0, -32009},
    {"patch dims huge numbers",
     R("patch.define", "{\"patch\":{\"name\":\"r\",\"surface\":\"s\",\"dims\":[1e300,-1e300]}}"),
     NULL, 0, 0, -32602},
    {"patch dims wrong shape",
     R("patch.define", "{\"patch\":{\"name\":\"r\",\"surface\":\"s\",\"dims\":[5,5,5]}}"), NULL,
     0, 0, -32602},
    {"existing patch",
     R("patch.define", "{\"patch\":{\"name\":\"p\",\"surface\":\"s\",\"dims\":[5,5]}}"), NULL, 0,
     0, -32004},
    {"patch update renames", R("patch.update", "{\"name\":\"p\",\"patch\":{\"name\":\"z\"}}"),
     NULL, 0, 0, -32602},
    {"update of a missing patch", R("patch.update", "{\"name\":\"zz\",\"patch\":{}}"), NULL, 0, 0,
     -32003},
    {"edge node counts differ",
     R("edge.share", "{\"a\":{\"patch\":\"p\",\"edge\":\"imax\"},\"b\":{\"patch\":\"q\","
                     "\"edge\":\"imin\"}}"),
     NULL, 0, 0, -32602},
    {"edge weights not summing to 1",
     R("edge.share", "{\"a\":{\"patch\":\"p\",\"edge\":\"imax\"},\"b\":{\"patch\":\"p\","
                     "\"edge\":\"imin\"},\"weights\":[0.3,0.3]}"),
     NULL, 0, 0, -32602},
    {"edge side unknown",
     R("edge.share", "{\"a\":{\"patch\":\"p\",\"edge\":\"north\"},\"b\":{\"patch\":\"p\","
                     "\"edge\":\"imin\"}}"),
     NULL, 0, 0, -32602},
    {"edge with itself",
     R("edge.share", "{\"a\":{\"patch\":\"p\",\"edge\":\"imin\"},\"b\":{\"patch\":\"p\","
                     "\"edge\":\"imin\"}}"),
     NULL, 0, 0, -32602},
    {"grid of an unsolved patch", R("grid.get", "{\"patch\":\"q\"}"), NULL, 0, 0, -32015},
    {"grid of a missing patch", R("grid.get", "{\"patch\":\"zz\"}"), NULL, 0, 0, -32003},
    {"grid fields unknown", R("grid.get", "{\"patch\":\"p\",\"fields\":[\"rho\"]}"), NULL, 0, 0,
     -32602},
    {"export without --export-dir", R("export", "{\"format\":\"vtk\",\"path\":\"a.vtm\"}"), NULL,
     0, 0, -32012},
    {"export up the tree", R("export", "{\"format\":\"vtk\",\"path\":\"../a.vtm\"}"), NULL, 0, 0,
     -32012},
    {"stream into a builtin",
     R("surface.stream", "{\"name\":\"s\",\"j0\":0,\"rows\":[[0,0,0,0,0,0,0,0,0,0,0,0]]}"), NULL,
     0, 0, -32015},
    {"delete a used surface", R("surface.delete", "{\"name\":\"s\"}"), NULL, 0, 0, -32011},
    {"cancel with a numeric job", R("cancel", "{\"job\":5}"), NULL, 0, 0, -32602},
    {"solve lists a patch twice", R("solve", "{\"patches\":[\"p\",\"p\"]}"), NULL, 0, 0, -32602},
    {"solve of a missing patch", R("solve", "{\"patches\":[\"zz\"]}"), NULL, 0, 0, -32003},
    {"solver option mistyped", R("solve", "{\"solver\":{\"tol\":\"small\"}}"), NULL, 0, 0,
     -32602},
    {"solver option NaN-like", R("solve", "{\"solver\":{\"tol\":-1e999}}"), NULL, 0, 0, -32602},
    {"lattice u not increasing",
     R("surface.define", "{\"surface\":{\"name\":\"l\",\"kind\":\"lattice\",\"u\":[0,1,0.5],"
                         "\"v\":[0,1]}}"),
     NULL, 0, 0, -32602},
    {"frame reference to a missing frame",
     R("surface.define", "{\"surface\":{\"name\":\"l\",\"kind\":\"lattice\",\"u\":{\"frame\":3,"
                         "\"dtype\":\"f8\",\"shape\":[4]},\"v\":[0,1]}}"),
     NULL, 0, 0, -32010},
    {"frame length against shape",
     R("surface.define", "{\"surface\":{\"name\":\"l\",\"kind\":\"lattice\",\"u\":{\"frame\":1,"
                         "\"dtype\":\"f8\",\"shape\":[5]},\"v\":[0,1]}}"),
     eight, 8 * sizeof(double), 0, -32010},
    {"frame dtype f4",
     R("surface.define", "{\"surface\":{\"name\":\"l\",\"kind\":\"lattice\",\"u\":{\"frame\":1,"
                         "\"dtype\":\"f4\",\"shape\":[8]},\"v\":[0,1]}}"),
     eight, 8 * sizeof(double), 0, -32010},
    {"frame length not a multiple of 8",
     R("surface.define", "{\"surface\":{\"name\":\"l\",\"kind\":\"lattice\",\"u\":{\"frame\":1,"
                         "\"dtype\":\"f8\",\"shape\":[8]},\"v\":[0,1]}}"),
     eight, 8 * sizeof(double) - 3, 0, -32010},
    {"frame shape negative",
     R("surface.define", "{\"surface\":{\"name\":\"l\",\"kind\":\"lattice\",\"u\":{\"frame\":1,"
                         "\"dtype\":\"f8\",\"shape\":[-8]},\"v\":[0,1]}}"),
     eight, 8 * sizeof(double), 0, -32010},
    {"too many frames", R("status", "{}"), NULL, 0, 1, -32009},
};

/* frame 0: {"jsonrpc":"2.0","id":7,"method":"status","params":{"a":[[[...]]]}} */
static char *deep_nesting(int depth)
{
    size_t n = (size_t)depth * 2 + 256;
    char *s = malloc(n);
    int at = snprintf(s, n, "{\"jsonrpc\":\"2.0\",\"id\":7,\"method\":\"status\",\"params\":{\"a\":");
    for (int k = 0; k < depth; k++)
        s[at++] = '[';
    for (int k = 0; k < depth; k++)
        s[at++] = ']';
    snprintf(s + at, n - (size_t)at, "}}");
    return s;
}

START_TEST(bad_input_table)
{
    fh_t h;
    ck_assert_int_eq(fh_open(&h, 1), 0);
    fh_populate(&h);
    size_t nkinds = sizeof table / sizeof table[0];
    ck_assert_uint_ge(nkinds, 40);
    for (size_t k = 0; k < nkinds; k++) {
        const bad_t *b = &table[k];
        char *text = b->text ? NULL : deep_nesting(5000);
        const char *t = b->text ? b->text : text;
        esg_frame_t fr[2] = {{t, strlen(t)}, {b->extra, b->extra_len}};
        unsigned long before = h.replies;
        fh_feed(&h, fr, b->extra ? 2 : 1, b->too_many);
        fh_pump(&h, 0);
        free(text);
        ck_assert_msg(h.replies == before + 1, "%s: %lu replies", b->what, h.replies - before);
        ck_assert_msg(h.last_code == b->code, "%s: code %d, expected %d", b->what, h.last_code,
                      b->code);
        ck_assert_msg(h.bad == 0, "%s: %s", b->what, h.last_bad);
        /* A valid request is answered after each. */
        ck_assert_msg(fh_probe(&h, "status", NULL, 0), "%s: status after it failed", b->what);
    }
    /* A notification that is bad gets no reply, not even an error. */
    unsigned long before = h.replies;
    fh_feed_text(&h, "{\"jsonrpc\":\"2.0\",\"method\":\"nope\"}");
    fh_feed_text(&h, "{\"jsonrpc\":\"2.0\",\"method\":\"patch.delete\",\"params\":{\"x\":1}}");
    fh_pump(&h, 20);
    ck_assert_uint_eq(h.replies, before);
    /* Nothing bad changed anything: the objects are as they were. */
    ck_assert(fh_probe(&h, "grid.get", "{\"patch\":\"p\",\"binary\":false}", 0));
    ck_assert(fh_probe(&h, "grid.get", "{\"patch\":\"q\"}", -32015));
    fprintf(stderr, "bad input: %zu kinds, each answered with its code, status after each\n",
            nkinds);
    fh_close(&h);
}
END_TEST

/* ---- the mutation fuzzer ---- */

static uint64_t rng_state;

static uint64_t rnd(void)
{
    /* xorshift64* */
    rng_state ^= rng_state >> 12;
    rng_state ^= rng_state << 25;
    rng_state ^= rng_state >> 27;
    return rng_state * 2685821657736338717ull;
}

static size_t rndn(size_t n)
{
    return n ? (size_t)(rnd() % n) : 0;
}

static const char *const seeds[] = {
    R("hello", "{\"protocol\":\"esg/1.0\",\"client\":\"fuzz\"}"),
    R("status", "{}"),
    R("stats", "{}"),
    R("session.open", "{}"),
    R("session.resume", "{\"session\":\"s1\",\"token\":\"0123456789abcdef0123456789abcdef\"}"),
    R("surface.define", "{\"surface\":{\"name\":\"f1\",\"kind\":\"builtin\",\"builtin\":\"plane\","
                        "\"params\":{\"ox\":0.5,\"ay\":1}}}"),
    R("surface.define", "{\"surface\":{\"name\":\"f2\",\"kind\":\"builtin\",\"builtin\":"
                        "\"distorted_plane\",\"params\":{\"amp\":0.15}}}"),
    R("surface.define", "{\"surface\":{\"name\":\"l1\",\"kind\":\"lattice\",\"u\":[0,0.5,1],"
                        "\"v\":[0,1]}}"),
    R("surface.stream", "{\"name\":\"l1\",\"j0\":0,\"rows\":[[0,0,0,1,0,0,0,1,0,0,0,0],"
                        "[0.5,0,0,1,0,0,0,1,0,0,0,0],[1,0,0,1,0,0,0,1,0,0,0,0]]}"),
    R("surface.commit", "{\"name\":\"l1\"}"),
    R("surface.define", "{\"surface\":{\"name\":\"r1\",\"kind\":\"remote\",\"domain\":[0,1,0,1],"
                        "\"transport\":\"json\"}}"),
    R("patch.define", "{\"patch\":{\"name\":\"fp\",\"surface\":\"f2\",\"dims\":[9,7],\"edges\":"
                      "{\"imin\":{\"u\":0},\"imax\":{\"u\":1},\"jmin\":{\"v\":0},\"jmax\":{\"v\":1}}}}"),
    R("patch.update", "{\"name\":\"fp\",\"patch\":{\"dims\":[11,9]}}"),
    R("edge.share", "{\"a\":{\"patch\":\"fp\",\"edge\":\"imin\"},\"b\":{\"patch\":\"fp\","
                    "\"edge\":\"imax\"},\"weights\":[0.5,0.5],\"kind\":\"fixed\"}"),
    R("solve", "{\"patches\":[\"fp\"],\"solver\":{\"tol\":1e-8,\"max_iter\":20},\"progress\":true}"),
    R("cancel", "{\"job\":\"j1\"}"),
    R("grid.get", "{\"patch\":\"fp\",\"fields\":[\"xyz\",\"uv\"],\"binary\":true}"),
    R("grid.get", "{\"format\":\"report\",\"case\":\"c\"}"),
    R("export", "{\"format\":\"plot3d\",\"path\":\"out/g.x\"}"),
    R("patch.delete", "{\"name\":\"fp\"}"),
    R("surface.delete", "{\"name\":\"f1\"}"),
    "{\"jsonrpc\":\"2.0\",\"method\":\"status\"}",
    "{\"jsonrpc\":\"2.0\",\"id\":\"e1\",\"result\":{\"out\":[1,2,3]}}",
    "{\"jsonrpc\":\"2.0\",\"id\":\"ev:0:1\",\"error\":{\"code\":-32000,\"message\":\"x\"}}",
};

static const char *const tokens[] = {
    "NaN", "Infinity", "-Infinity", "1e309", "-1e309", "1e-400", "-0", "0", "1",
    "9007199254740993", "18446744073709551617", "-2147483649", "true", "false", "null",
    "\"\"", "\"x\"", "[]", "{}", "[[[[[[[[[[]]]]]]]]]]", "{\"frame\":1,\"dtype\":\"f8\",\"shape\":[2,2]}",
    "{\"frame\":99,\"dtype\":\"f8\",\"shape\":[1]}", "{\"frame\":-1}", "\"\\u0000\"",
    "\"\\ud800\"", "[1,2", "\"frame\"", "1.", "01", ".5", "[0,1,0,1,0,1]",
};

static const char *const keys[] = {"\"name\"", "\"Name\"", "\"NAME\"", "\"patch\"", "\"Patch\"",
                                   "\"method\"", "\"Method\"", "\"params\"", "\"id\"",
                                   "\"dims\"", "\"surface\"", "\"kind\""};

/* One mutated message from a seed: frames[0] in buf; maybe an extra frame. */
static size_t mutate(const char *seed, char *buf, size_t cap, unsigned char *extra,
                     size_t *extra_len)
{
    size_t n = strlen(seed);
    if (n >= cap)
        n = cap - 1;
    memcpy(buf, seed, n);
    *extra_len = 0;
    int rounds = 1 + (int)rndn(4);
    for (int r = 0; r < rounds; r++) {
        size_t at = rndn(n + 1);
        switch (rndn(10)) {
        case 0: /* flip a byte */
            if (n)
                buf[rndn(n)] ^= (char)(1u << rndn(8));
            break;
        case 1: /* truncate */
            n = rndn(n + 1);
            break;
        case 2: { /* random bytes */
            size_t k = 1 + rndn(8);
            if (n + k < cap) {
                memmove(buf + at + k, buf + at, n - at);
                for (size_t q = 0; q < k; q++)
                    buf[at + q] = (char)rnd();
                n += k;
            }
            break;
        }
        case 3: /* replace a number or value with a hostile token */
        case 4: {
            const char *t = tokens[rndn(sizeof tokens / sizeof tokens[0])];
            size_t tl = strlen(t);
            /* find a ':' and replace the value after it up to , or } */
            char *c = memchr(buf + at, ':', n - at);
            if (!c)
                break;
            size_t s0 = (size_t)(c - buf) + 1, s1 = s0;
            while (s1 < n && buf[s1] != ',' && buf[s1] != '}' && buf[s1] != ']')
                s1++;
            if (n - (s1 - s0) + tl < cap) {
                memmove(buf + s0 + tl, buf + s1, n - s1);
                memcpy(buf + s0, t, tl);
                n = n - (s1 - s0) + tl;
            }
            break;
        }
        case 5: { /* duplicate a member: insert a key copy after a '{' */
            char *c = memchr(buf + at, '{', n - at);
            const char *k = keys[rndn(sizeof keys / sizeof keys[0])];
            char ins[64];
            int il = snprintf(ins, sizeof ins, "%s:%s,", k, tokens[rndn(sizeof tokens / sizeof tokens[0])]);
            if (c && n + (size_t)il < cap) {
                size_t p = (size_t)(c - buf) + 1;
                memmove(buf + p + il, buf + p, n - p);
                memcpy(buf + p, ins, (size_t)il);
                n += (size_t)il;
            }
            break;
        }
        case 6: /* case-variant a key letter */
            for (size_t q = at; q < n; q++)
                if (buf[q] >= 'a' && buf[q] <= 'z' && q > 0 && buf[q - 1] == '"') {
                    buf[q] = (char)(buf[q] - 32);
                    break;
                }
            break;
        case 7: { /* deep nesting in front */
            size_t d = 100 + rndn(1500);
            if (n + 2 * d < cap) {
                memmove(buf + d, buf, n);
                memset(buf, '[', d);
                n += d;
                memset(buf + n, ']', d);
                n += d;
            }
            break;
        }
        case 8: { /* an extra frame of random size (wrong shapes) */
            size_t len = rndn(64) * (rndn(2) ? 8 : 1);
            for (size_t q = 0; q < len; q++)
                extra[q] = (unsigned char)rnd();
            if (rndn(2))
                for (size_t q = 0; q + 8 <= len; q += 8) {
                    double v = rndn(3) == 0 ? NAN : rndn(2) ? INFINITY : (double)rnd();
                    memcpy(extra + q, &v, 8);
                }
            *extra_len = len ? len : 1;
            break;
        }
        default: /* splice another seed's tail */
        {
            const char *o = seeds[rndn(sizeof seeds / sizeof seeds[0])];
            size_t ol = strlen(o), from = rndn(ol);
            size_t take = ol - from;
            if (at + take < cap) {
                memcpy(buf + at, o + from, take);
                n = at + take;
            }
        }
        }
    }
    buf[n] = '\0';
    return n;
}

START_TEST(mutation_fuzzer)
{
    const char *env = getenv("ESG_FUZZ_ITERS");
    long iters = env ? atol(env) : 40000;
    if (iters < 100)
        iters = 100;
    fh_t h;
    ck_assert_int_eq(fh_open(&h, 1), 0);
    fh_populate(&h);
    rng_state = 0x9e3779b97f4a7c15ull;
    static char buf[1 << 16];
    static unsigned char extra[1024];
    double t0 = esg_rpc_now();
    unsigned long fed = 0;
    for (long it = 0; it < iters; it++) {
        const char *seed = seeds[rndn(sizeof seeds / sizeof seeds[0])];
        size_t elen = 0;
        size_t n = mutate(seed, buf, sizeof buf - 1, extra, &elen);
        esg_frame_t fr[2] = {{buf, n}, {extra, elen}};
        fh_feed(&h, fr, elen ? 2 : 1, rndn(200) == 0);
        fed++;
        fh_pump(&h, 0);
        ck_assert_msg(h.bad == 0, "iteration %ld: %s (input %.200s)", it, h.last_bad, buf);
        if (it % 16 == 0)
            ck_assert_msg(fh_probe(&h, "status", NULL, 0), "iteration %ld: no status reply", it);
    }
    /* Let running solves end; then the daemon is still consistent: a fresh
       session can do the whole round trip. */
    fh_pump(&h, 200);
    ck_assert(fh_probe(&h, "session.open", NULL, 0));
    ck_assert(fh_probe(&h, "surface.define",
                       "{\"surface\":{\"name\":\"ok\",\"kind\":\"builtin\",\"builtin\":\"plane\"}}",
                       0));
    ck_assert(fh_probe(&h, "patch.define",
                       "{\"patch\":{\"name\":\"okp\",\"surface\":\"ok\",\"dims\":[5,5],\"edges\":"
                       "{\"imin\":{\"u\":0},\"imax\":{\"u\":1},\"jmin\":{\"v\":0},\"jmax\":{\"v\":1}}}}",
                       0));
    snprintf(h.want, sizeof h.want, "\"final-solve\"");
    h.want_got = 0;
    fh_feed_text(&h, "{\"jsonrpc\":\"2.0\",\"id\":\"final-solve\",\"method\":\"solve\"}");
    double end = esg_rpc_now() + 30;
    while (!h.want_got && esg_rpc_now() < end)
        fh_pump(&h, 20);
    h.want[0] = '\0';
    ck_assert_msg(h.want_got && h.want_code == 0, "final solve: %d", h.want_code);
    ck_assert(fh_probe(&h, "grid.get", "{\"patch\":\"okp\"}", 0));
    ck_assert_uint_eq(h.bad, 0);
    fprintf(stderr, "fuzz: %lu mutated messages in %.2f s, %lu replies (%lu errors), no "
                    "malformed reply, daemon consistent\n",
            fed, esg_rpc_now() - t0, h.replies, h.errors);
    fh_close(&h);
}
END_TEST

/* ---- the libFuzzer corpus, replayed ---- */

START_TEST(corpus_replay)
{
    const char *dir = "tests/fuzz/corpus";
    struct dirent **names = NULL;
    int nn = scandir(dir, &names, NULL, alphasort);
    ck_assert_msg(nn > 0, "no %s", dir);
    fh_t h;
    ck_assert_int_eq(fh_open(&h, 1), 0);
    ck_assert(fh_probe(&h, "hello", "{\"protocol\":\"esg/1.0\"}", 0));
    int files = 0;
    static unsigned char data[1 << 20];
    for (int q = 0; q < nn; q++) {
        const struct dirent *e = names[q];
        if (e->d_name[0] == '.')
            continue;
        char path[1024];
        snprintf(path, sizeof path, "%s/%s", dir, e->d_name);
        FILE *fp = fopen(path, "rb");
        if (!fp)
            continue;
        size_t n = fread(data, 1, sizeof data, fp);
        fclose(fp);
        fh_feed_blob(&h, data, n);
        ck_assert_msg(h.bad == 0, "%s: %s", path, h.last_bad);
        ck_assert_msg(fh_probe(&h, "status", NULL, 0), "%s: no status after it", path);
        files++;
    }
    for (int q = 0; q < nn; q++)
        free(names[q]);
    free(names);
    fh_pump(&h, 100);
    ck_assert_int_ge(files, 20);
    ck_assert_uint_eq(h.bad, 0);
    fprintf(stderr, "corpus: %d inputs replayed\n", files);
    fh_close(&h);
}
END_TEST

static Suite *fuzz_suite(void)
{
    Suite *s = suite_create("fuzz");
    TCase *tc = tcase_create("fuzz");
    tcase_set_timeout(tc, 120);
    tcase_add_test(tc, bad_input_table);
    tcase_add_test(tc, mutation_fuzzer);
    tcase_add_test(tc, corpus_replay);
    suite_add_tcase(s, tc);
    return s;
}

int main(void)
{
    SRunner *sr = srunner_create(fuzz_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
