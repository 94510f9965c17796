/* esg_remote.h: a surface evaluated live by a remote geometry engine: its
   eval sends one batch of (u,v) per call to the engine connection that
   defined it, through the worker's channel to the main loop
   (esg_pool_call), and checks the reply's size and values. */
#ifndef ESG_REMOTE_H
#define ESG_REMOTE_H

#include "esg_curve.h"
#include "esg_surface.h"

#include <cjson/cJSON.h>

/* A remote surface named `name` (also the name the engine knows it by)
   over dom, in session `session` (copied), served by the connection with
   address route[route_len] (copied; esg_pool.h: connection serial and
   routing id; 0 bytes: no engine bound yet, every eval fails at once). binary: 1 sends uv as frames, 0 as
   JSON arrays. The caller owns the result (esg_surface_destroy). */
esg_surface_t *esg_remote_new(const char *name, const char *session, const double dom[4],
                              const void *route, size_t route_len, int binary, esg_error_t *err);

/* Re-bind a remote surface to another engine connection (an engine that
   came back). Only while no job uses the surface. */
void esg_remote_rebind(esg_surface_t *s, const void *route, size_t route_len, int binary);

/* A remote curve (METHOD §9): the same proxy for curves, evaluated with
   `curve.eval` requests {session, curve, t: [n]} answered by {out: [n, 9]}
   (c, c', c''). The caller owns the result (esg_curve_destroy). */
esg_curve_t *esg_remote_curve_new(const char *name, const char *session, const double dom[2],
                                  const void *route, size_t route_len, int binary,
                                  esg_error_t *err);
void esg_remote_curve_rebind(esg_curve_t *c, const void *route, size_t route_len, int binary);

/* A curve object of any kind (PROTOCOL.md, "Curve objects"): builtin and
   lattice through esg_curve_from_json, "remote" {name, kind, domain:
   [tmin, tmax], transport?} as a proxy to the connection `route` (may be
   empty: unbound until the engine defines it again). *binary (may be
   NULL) tells a remote curve's transport, *remote whether it is one.
   ESG_EINVAL names the field by `path`. Caller owns *out. */
esg_status esg_remote_curve_from_json(const cJSON *def, const char *path, const char *session,
                                      const void *route, size_t route_len, int *remote,
                                      int *binary, esg_curve_t **out, esg_error_t *err);

/* Batches of at most this many points go in one eval request; larger
   batches are split (a documented limit, reported by hello). */
#define ESG_REMOTE_MAX_BATCH ((size_t)4 << 20)

#endif
