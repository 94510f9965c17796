/* esg_state.h: --state-dir: sessions, their accepted definitions and their
   finished grids written durably before the daemon acknowledges them, and
   read back at start-up (after a crash or kill -9). Every whole file is
   written to a temporary name, fsync'ed, renamed into place, and its
   directory fsync'ed; lattice rows are appended to a log with fdatasync (a
   torn last record was never acknowledged and is dropped on reading).

   Layout (proto/PROTOCOL.md, "State directory"):
     DIR/<session id>/session.json     token, surfaces, patches, edges, last solve
     DIR/<session id>/grid-<patch>.bin uv, xyz, f, g, r..rvv of a solved patch
     DIR/<session id>/lat-<surf>.bin   a lattice's u and v abscissae
     DIR/<session id>/lat-<surf>.rows  its streamed rows (append-only log)
   Main thread only. */
#ifndef ESG_STATE_H
#define ESG_STATE_H

#include "esg_session.h"

/* Create DIR when missing; check that it is a writable directory; take an
   exclusive lock on DIR/.lock (flock), held through *lock_fd (the caller
   closes it at exit): a second daemon on the same DIR is refused. */
esg_status esg_state_init(const char *dir, int *lock_fd, esg_error_t *err);

/* Rewrite DIR/<id>/session.json from the session (creating DIR/<id>). */
esg_status esg_state_save_session(const char *dir, const esg_session_t *s, esg_error_t *err);

/* Write the grid of patch o (uv, xyz, f, g and the 18 derivatives at the
   nodes, which quality measures read) to grid-<name>.bin. */
esg_status esg_state_save_grid(const char *dir, const esg_session_t *s,
                               const esg_patch_obj_t *o, esg_error_t *err);

/* A lattice definition: its abscissae; truncates the rows log. */
esg_status esg_state_save_lattice(const char *dir, const esg_session_t *s, const char *name,
                                  size_t nu, size_t nv, const double *u, const double *v,
                                  esg_error_t *err);

/* Append rows j0..j0+nrows-1 (nu nodes of 12 doubles each) to the log as
   one record with its checksum, fdatasync'ed. On failure the log is cut
   back to where it was, so no torn record stays; *before (may be NULL)
   receives that offset, for esg_state_rows_cut. */
esg_status esg_state_append_rows(const char *dir, const esg_session_t *s, const char *name,
                                 size_t j0, size_t nrows, size_t nu, const double *rows,
                                 long long *before, esg_error_t *err);

/* Cut the rows log back to offset `before` (a record appended and then
   refused by the lattice). */
void esg_state_rows_cut(const char *dir, const esg_session_t *s, const char *name,
                        long long before);

/* Remove a session's directory, or one object's files ("grid" or "lat").
   Write-ahead order: call these only once the session.json that no longer
   lists the object is durable (a failed write keeps the files). */
void esg_state_remove_session(const char *dir, const char *sid);
void esg_state_remove_object(const char *dir, const char *sid, const char *kind,
                             const char *name);

/* Read every session under DIR and hand each to add(ctx, s) (which takes
   ownership; nonzero refuses it and the session is freed). A session that
   cannot be read is skipped with a warning in err_count. Returns the
   number of sessions restored. */
size_t esg_state_load(const char *dir, int (*add)(void *ctx, esg_session_t *s), void *ctx,
                      size_t *err_count);

#endif
