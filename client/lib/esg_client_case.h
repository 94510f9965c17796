/* esg_client_case.h: case files on the client side: send the objects of
   one (read by esg_case_read) to the daemon
   session the client is bound to, so that a case is "simply a sequence of
   requests" (proto/PROTOCOL.md, "Case files over RPC"). */
#ifndef ESG_CLIENT_CASE_H
#define ESG_CLIENT_CASE_H

#include "esg_case.h"
#include "esg_client.h"

/* Reading a case file (the raw JSON and its decoded form) is
   esg_case_read, in esg_case.h. */

/* Send the case's objects to the bound session: each surface the session
   does not hold yet is defined (kind builtin; a surface an engine already
   defined under that name, remote or lattice, is used as it is), each patch
   is defined, or updated when the session holds one of that name (the warm
   start of a design loop), and each shared edge is shared.
   Returns 0, or the first failing call's code with f naming the object
   ("surfaces[0]: params.surface.builtin: ..."). */
int esg_client_send_case(esg_client_t *cl, const cJSON *root, double timeout,
                         esg_rpc_fault_t *f);

#endif
