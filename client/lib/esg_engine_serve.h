/* esg_engine_serve.h: the body of a geometry engine, shared by
   bin/esg-engine (builtin formulas) and bin/esg-occt (OpenCASCADE faces):
   join or open a daemon session, serve a set of surfaces there as `remote`
   (answering the daemon's eval requests with r, ru, rv, ruu, ruv, rvv over
   the same connection) or stream them as `lattice` surfaces (r, ru, rv,
   ruv on a uniform (u,v) lattice of the surface's domain, in chunks of
   rows, then commit), and write the session file. proto/PROTOCOL.md, "RPC:
   engine callbacks". Any evaluator wrapped as an esg_surface_t can be
   served, and any esg_curve_t (remote: curve.eval; lattice: c, c', c''
   at samples). */
#ifndef ESG_ENGINE_SERVE_H
#define ESG_ENGINE_SERVE_H

#include "esg_curve.h"
#include "esg_surface.h"

#include <signal.h>
#include <stddef.h>

typedef struct {
    const char *prog;          /* log prefix, e.g. "esg-engine"                       */
    const char *server;        /* daemon endpoint                                     */
    const char *session, *token; /* join this session (both or neither; NULL: open one) */
    const char *session_file;  /* write {"session","token","server"} there, or NULL  */
    int lattice;               /* 1: stream lattices, commit and return; 0: remote    */
    size_t nu, nv;             /* lattice nodes per surface                           */
    size_t chunk_rows;         /* rows per surface.stream (0: about 1 MB)             */
    const char *transport;     /* remote: "binary" or "json"                          */
    double timeout;            /* seconds to wait for each daemon reply               */
    double exit_after;         /* remote: return after this many idle seconds (0: never) */
    int quiet;                 /* no log lines                                        */
    esg_curve_t *const *curves; /* curves served besides the surfaces (borrowed), or  */
    size_t ncurves;            /* NULL/0: as remote (curve.eval) or, with lattice, as */
                               /* lattice curves of nu samples of c, c', c''          */
} esg_engine_opts_t;

/* Fills the defaults of esg-engine (201x101, binary, 30 s). */
void esg_engine_opts_default(esg_engine_opts_t *o, const char *prog, const char *server);

/* Serve surf[0..n) (borrowed; names as the daemon will know them) with the
   options. Remote: returns when *stop becomes nonzero (a signal handler
   sets it), after exit_after idle seconds, or when the connection fails.
   Returns the process exit status: 0, or 1 with a message on stderr. */
int esg_engine_serve(esg_surface_t *const *surf, size_t n, const esg_engine_opts_t *o,
                     volatile sig_atomic_t *stop);

#endif
