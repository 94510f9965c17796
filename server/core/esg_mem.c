/* esg_mem.c: large working arrays on transparent huge pages (esg_mem.h). */
#define _GNU_SOURCE /* MADV_HUGEPAGE */
#include "esg_mem.h"

#include <assert.h>
#include <pthread.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <SuiteSparse_config.h>

#define HUGE_PAGE ((size_t)2 << 20)
#define MAGIC_SMALL ((size_t)0x65736d616c6c0001u)
#define MAGIC_MAPPED ((size_t)0x65736d6d61700002u)

/* In front of every block; 64 bytes keep the caller's data 64-byte aligned
   in mapped blocks (and malloc's alignment in small ones). */
typedef union {
    struct {
        size_t magic;  /* MAGIC_SMALL or MAGIC_MAPPED                    */
        size_t size;   /* bytes asked for                                */
        void *base;    /* start of the mapping or of the malloc block    */
        size_t maplen; /* length of the mapping (mapped blocks)          */
    } h;
    unsigned char pad[64];
} header_t;

static header_t *header_of(void *p)
{
    header_t *h = (header_t *)p - 1;
    assert(h->h.magic == MAGIC_SMALL || h->h.magic == MAGIC_MAPPED);
    return h;
}

/* A mapping of at least `len` bytes starting on a huge-page boundary: map
   one huge page more than needed and unmap the unaligned head and tail. */
static void *map_aligned(size_t len, size_t *maplen)
{
    size_t want = (len + HUGE_PAGE - 1) & ~(HUGE_PAGE - 1);
    if (want < len || want + HUGE_PAGE < want)
        return NULL;
    unsigned char *raw = mmap(NULL, want + HUGE_PAGE, PROT_READ | PROT_WRITE,
                              MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
    if (raw == MAP_FAILED)
        return NULL;
    uintptr_t a = ((uintptr_t)raw + HUGE_PAGE - 1) & ~(uintptr_t)(HUGE_PAGE - 1);
    unsigned char *start = (unsigned char *)a;
    size_t head = (size_t)(start - raw), tail = HUGE_PAGE - head;
    if (head)
        munmap(raw, head);
    if (tail)
        munmap(start + want, tail);
    /* advice only: without transparent huge pages the block still works */
    (void)madvise(start, want, MADV_HUGEPAGE);
    *maplen = want;
    return start;
}

static void *alloc(size_t n, int zero)
{
    if (n > SIZE_MAX - sizeof(header_t) - HUGE_PAGE)
        return NULL;
    header_t *h;
    if (n >= ESG_MEM_BIG) {
        size_t maplen;
        void *base = map_aligned(n + sizeof *h, &maplen);
        if (!base)
            return NULL;
        h = base; /* fresh anonymous pages are already zero */
        h->h.magic = MAGIC_MAPPED;
        h->h.maplen = maplen;
        h->h.base = base;
    } else {
        void *base = zero ? calloc(1, n + sizeof *h) : malloc(n + sizeof *h);
        if (!base)
            return NULL;
        h = base;
        h->h.magic = MAGIC_SMALL;
        h->h.maplen = 0;
        h->h.base = base;
    }
    h->h.size = n;
    return h + 1;
}

void *esg_mem_alloc(size_t n) { return alloc(n, 0); }

void *esg_mem_calloc(size_t count, size_t size)
{
    if (size && count > SIZE_MAX / size)
        return NULL;
    return alloc(count * size, 1);
}

void esg_mem_free(void *p)
{
    if (!p)
        return;
    header_t *h = header_of(p);
    if (h->h.magic == MAGIC_MAPPED) {
        size_t len = h->h.maplen;
        h->h.magic = 0;
        munmap(h->h.base, len);
    } else {
        h->h.magic = 0;
        free(h->h.base);
    }
}

void *esg_mem_realloc(void *p, size_t n)
{
    if (!p)
        return esg_mem_alloc(n);
    header_t *h = header_of(p);
    size_t old = h->h.size;
    if (h->h.magic == MAGIC_SMALL && n < ESG_MEM_BIG) {
        if (n > SIZE_MAX - sizeof *h)
            return NULL;
        header_t *g = realloc(h->h.base, n + sizeof *h);
        if (!g)
            return NULL;
        g->h.base = g;
        g->h.size = n;
        return g + 1;
    }
    if (h->h.magic == MAGIC_MAPPED && n <= h->h.maplen - sizeof *h && n >= old / 2) {
        h->h.size = n; /* fits in the mapping, and not worth shrinking */
        return p;
    }
    void *q = esg_mem_alloc(n);
    if (!q)
        return NULL;
    memcpy(q, p, old < n ? old : n);
    esg_mem_free(p);
    return q;
}

static pthread_once_t ss_once = PTHREAD_ONCE_INIT;

static void ss_install(void)
{
    SuiteSparse_config.malloc_func = esg_mem_alloc;
    SuiteSparse_config.calloc_func = esg_mem_calloc;
    SuiteSparse_config.realloc_func = esg_mem_realloc;
    SuiteSparse_config.free_func = esg_mem_free;
}

void esg_mem_use_for_suitesparse(void) { pthread_once(&ss_once, ss_install); }
