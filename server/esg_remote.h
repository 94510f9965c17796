/* esg_remote.h: a surface evaluated live by a remote geometry engine: its
   eval sends one batch of (u,v) per call to the engine connection that
   defined it, through the worker's channel to the main loop
   (esg_pool_call), and checks the reply's size and values. */
#ifndef ESG_REMOTE_H
#define ESG_REMOTE_H

#include "esg_surface.h"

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

/* Batches of at most this many points go in one eval request; larger
   batches are split (a documented limit, reported by hello). */
#define ESG_REMOTE_MAX_BATCH ((size_t)4 << 20)

#endif
