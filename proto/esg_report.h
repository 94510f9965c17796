/* esg_report.h: the one codec of a solve's outcome: the result
   (esg_solve_result_t) with its iteration records, the quality measures of
   a patch, and the report object made of them. report.json (`esgd run`,
   `esg solve`), the daemon's solve and grid.get replies and its state file
   all encode with these functions; the state file decodes with
   esg_result_from_json. The schema, and the one vocabulary of times, are in
   proto/PROTOCOL.md, "Reports". */
#ifndef ESG_REPORT_H
#define ESG_REPORT_H

#include "esg_quality.h"
#include "esg_solve.h"

#include <cjson/cJSON.h>

/* Add the members of a result to the object obj: converged, iterations,
   residual0, residual, unknowns, nnz, residual_history, history (one
   record per iteration), solver and timing. Every field of
   esg_solve_result_t and esg_iter_t is written (but esg_iter_t.untangle,
   which is never set in a history), so esg_result_from_json gives back the
   same values, bit for bit. ESG_ENOMEM when an addition fails (obj is then
   partly filled: the caller deletes it). */
esg_status esg_result_to_json(cJSON *obj, const esg_solve_result_t *res, esg_error_t *err);

/* Decode the members that esg_result_to_json wrote into *res (zeroed
   first; res->hist is owned by the caller: esg_solve_result_free). Input
   from outside: every member is required, typed and range-checked, and a
   failure names it under `path` (ESG_EINVAL; *res is then freed). */
esg_status esg_result_from_json(const cJSON *obj, const char *path, esg_solve_result_t *res,
                                esg_error_t *err);

/* The quality object of one patch (esg_quality_compute): cells, folded,
   area_min, area_max, orth_max, orth_rms, skew_max, aspect_max,
   stretch_max. Caller owns it; NULL on OOM. */
cJSON *esg_quality_json(const esg_patch_t *p);

/* The report object of a solve: name, the result's members
   (esg_result_to_json), blocks[] (name, surface, I, J, xyz, uv, f, g,
   quality, control ranges) and shared_edges[] (both sides by patch name,
   reversed, weights, kind, nodes, kink_max, gap_max; shared[k] indexes
   `patches`, NULL when nshared is 0). res may be NULL (no solve: zeros).
   The patches and shared edges are borrowed; the caller owns the result
   (cJSON_Delete); NULL on OOM. */
cJSON *esg_report_json(const char *case_name, esg_patch_t *const *patches, size_t np,
                       const esg_shared_t *shared, size_t nshared,
                       const esg_solve_result_t *res);

#endif
