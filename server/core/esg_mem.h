/* esg_mem.h: large working arrays (the sparse factors, the Jacobian's
   triplets) on transparent huge pages.

   Why: a Newton solve touches tens of megabytes of fresh memory, and on the
   virtual machines this runs on a first touch of a 4 KiB page costs about
   10 us. On T2 129x65 that was half the run: the first numeric
   factorization of each grid level took 90 ms where the same factorization
   on reused memory took 40 ms (4963 page faults). Blocks of at least
   ESG_MEM_BIG bytes are therefore mapped directly, 2 MiB-aligned, with
   madvise(MADV_HUGEPAGE), and returned to the system when freed; smaller
   blocks go to malloc. Every block carries a header, so esg_mem_free and
   esg_mem_realloc take only blocks from this allocator.

   The functions are thread-safe and have the C library's contracts
   (esg_mem_calloc zero-fills and checks count * size for overflow; NULL on
   failure; esg_mem_free(NULL) does nothing). */
#ifndef ESG_MEM_H
#define ESG_MEM_H

#include <stddef.h>

#define ESG_MEM_BIG ((size_t)1 << 20) /* mapped directly from this size */

void *esg_mem_alloc(size_t n);
void *esg_mem_calloc(size_t count, size_t size);
void *esg_mem_realloc(void *p, size_t n);
void esg_mem_free(void *p);

/* Route SuiteSparse's (UMFPACK's) allocations through the functions above.
   Idempotent and thread-safe; call it before the first UMFPACK call. */
void esg_mem_use_for_suitesparse(void);

#endif
