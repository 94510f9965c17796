/* esg_session.c: sessions and their named objects. */
#include "esg_session.h"

#include "esg_curveside.h"

#include "esg_rpc.h"

#include <fcntl.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

static int random_hex(char *out, size_t nbytes)
{
    unsigned char raw[32];
    if (nbytes > sizeof raw)
        return -1;
    int fd = open("/dev/urandom", O_RDONLY | O_CLOEXEC);
    if (fd < 0)
        return -1;
    ssize_t got = read(fd, raw, nbytes);
    close(fd);
    if (got != (ssize_t)nbytes)
        return -1;
    for (size_t k = 0; k < nbytes; k++)
        snprintf(out + 2 * k, 3, "%02x", raw[k]);
    return 0;
}

esg_session_t *esg_session_new(unsigned long serial)
{
    esg_session_t *self = calloc(1, sizeof *self);
    if (!self)
        return NULL;
    snprintf(self->id, sizeof self->id, "s%lu", serial);
    self->serial = serial;
    if (random_hex(self->token, 16)) {
        free(self);
        return NULL;
    }
    self->t_created = self->t_used = esg_rpc_now();
    return self;
}

esg_session_t *esg_session_restore(unsigned long serial, const char *token)
{
    size_t n = strlen(token);
    if (n != 32 || strspn(token, "0123456789abcdef") != n)
        return NULL;
    esg_session_t *self = calloc(1, sizeof *self);
    if (!self)
        return NULL;
    snprintf(self->id, sizeof self->id, "s%lu", serial);
    self->serial = serial;
    memcpy(self->token, token, n + 1);
    self->t_created = self->t_used = esg_rpc_now();
    return self;
}

static void surf_free(esg_surf_obj_t *o)
{
    esg_surface_destroy(&o->surf);
    esg_lattice_destroy(&o->lat);
    cJSON_Delete(o->def);
    o->def = NULL;
}

static void patch_free(esg_patch_obj_t *o)
{
    esg_patch_destroy(&o->patch);
    esg_patch_destroy(&o->prev);
    cJSON_Delete(o->def);
    o->def = NULL;
}

void esg_session_destroy(esg_session_t **self_p)
{
    if (!self_p || !*self_p)
        return;
    esg_session_t *self = *self_p;
    /* Patches borrow surfaces: free them first. */
    for (size_t k = 0; k < self->npatch; k++)
        patch_free(&self->patch[k]);
    for (size_t k = 0; k < self->nsurf; k++)
        surf_free(&self->surf[k]);
    for (size_t k = 0; k < self->ncurve; k++) {
        esg_curve_destroy(&self->curve[k].curve);
        cJSON_Delete(self->curve[k].def);
    }
    free(self->curve);
    free(self->patch);
    free(self->surf);
    free(self->edge);
    if (self->has_last)
        esg_solve_result_free(&self->last);
    free(self);
    *self_p = NULL;
}

long esg_session_find_surface(const esg_session_t *self, const char *name)
{
    for (size_t k = 0; k < self->nsurf; k++)
        if (strcmp(self->surf[k].name, name) == 0)
            return (long)k;
    return -1;
}

long esg_session_find_patch(const esg_session_t *self, const char *name)
{
    for (size_t k = 0; k < self->npatch; k++)
        if (strcmp(self->patch[k].name, name) == 0)
            return (long)k;
    return -1;
}

static int grow(void **arr, size_t *cap, size_t n, size_t elem)
{
    if (n < *cap)
        return 0;
    size_t c = *cap ? 2 * *cap : 8;
    void *p = realloc(*arr, c * elem);
    if (!p)
        return -1;
    *arr = p;
    *cap = c;
    return 0;
}

int esg_session_add_surface(esg_session_t *self, const esg_surf_obj_t *obj)
{
    if (grow((void **)&self->surf, &self->capsurf, self->nsurf, sizeof *obj))
        return -1;
    self->surf[self->nsurf++] = *obj;
    return 0;
}

int esg_session_add_patch(esg_session_t *self, const esg_patch_obj_t *obj)
{
    if (grow((void **)&self->patch, &self->cappatch, self->npatch, sizeof *obj))
        return -1;
    self->patch[self->npatch++] = *obj;
    return 0;
}

int esg_session_add_curve(esg_session_t *self, const esg_curve_obj_t *obj)
{
    if (grow((void **)&self->curve, &self->capcurve, self->ncurve, sizeof *obj))
        return -1;
    self->curve[self->ncurve++] = *obj;
    return 0;
}

long esg_session_find_curve(const esg_session_t *self, const char *name)
{
    for (size_t k = 0; k < self->ncurve; k++)
        if (strcmp(self->curve[k].name, name) == 0)
            return (long)k;
    return -1;
}

const esg_curve_t *esg_session_lookup_curve(void *ctx, const char *name)
{
    const esg_session_t *s = ctx;
    long k = esg_session_find_curve(s, name);
    return k < 0 ? NULL : s->curve[k].curve;
}

int esg_session_add_edge(esg_session_t *self, const esg_edge_obj_t *obj)
{
    if (grow((void **)&self->edge, &self->capedge, self->nedge, sizeof *obj))
        return -1;
    self->edge[self->nedge++] = *obj;
    return 0;
}

void esg_session_remove_surface(esg_session_t *self, size_t k)
{
    surf_free(&self->surf[k]);
    memmove(&self->surf[k], &self->surf[k + 1], (self->nsurf - k - 1) * sizeof *self->surf);
    self->nsurf--;
}

void esg_session_remove_patch(esg_session_t *self, size_t k)
{
    const char *name = self->patch[k].name;
    /* Shared edges that name the patch go with it. */
    size_t w = 0;
    for (size_t e = 0; e < self->nedge; e++)
        if (strcmp(self->edge[e].a, name) && strcmp(self->edge[e].b, name))
            self->edge[w++] = self->edge[e];
    self->nedge = w;
    patch_free(&self->patch[k]);
    memmove(&self->patch[k], &self->patch[k + 1],
            (self->npatch - k - 1) * sizeof *self->patch);
    self->npatch--;
}

const char *esg_session_surface_user(const esg_session_t *self, const esg_surface_t *s)
{
    for (size_t k = 0; k < self->npatch; k++) {
        const esg_patch_t *p = self->patch[k].patch;
        if (p->surf == s)
            return self->patch[k].name;
        for (int e = 0; e < 4; e++)
            if (p->edge[e].kind == ESG_EDGE_INTERSECT && p->edge[e].other == s)
                return self->patch[k].name;
    }
    return NULL;
}

size_t esg_session_nodes(const esg_session_t *self)
{
    size_t n = 0;
    for (size_t k = 0; k < self->npatch; k++)
        n += (size_t)self->patch[k].patch->I * (size_t)self->patch[k].patch->J;
    return n;
}

int esg_session_token_ok(const esg_session_t *self, const char *token)
{
    size_t n = strlen(self->token);
    if (strlen(token) != n)
        return 0;
    unsigned char diff = 0;
    for (size_t k = 0; k < n; k++)
        diff |= (unsigned char)(self->token[k] ^ token[k]);
    return diff == 0;
}

esg_patch_t *esg_patch_clone(const esg_patch_t *p)
{
    esg_error_t e = {0};
    esg_patch_t *c = esg_patch_new(p->name, p->surf, p->I, p->J, &e);
    if (!c)
        return NULL;
    const size_t n = (size_t)p->I * (size_t)p->J;
    memcpy(c->edge, p->edge, sizeof c->edge);
    c->autoctl = p->autoctl;
    memcpy(c->corner_guess, p->corner_guess, sizeof c->corner_guess);
    c->elliptic_edges = p->elliptic_edges;
    memcpy(c->fman, p->fman, n * sizeof *c->fman);
    memcpy(c->gman, p->gman, n * sizeof *c->gman);
    memcpy(c->f, p->f, n * sizeof *c->f);
    memcpy(c->g, p->g, n * sizeof *c->g);
    memcpy(c->uv, p->uv, 2 * n * sizeof *c->uv);
    memcpy(c->xyz, p->xyz, 3 * n * sizeof *c->xyz);
    memcpy(c->d18, p->d18, 18 * n * sizeof *c->d18);
    for (int s = 0; s < 4; s++) {
        if (!p->uv2[s])
            continue;
        size_t m = (size_t)esg_patch_side_nodes(p, s);
        c->uv2[s] = malloc(2 * m * sizeof *c->uv2[s]);
        c->d2[s] = malloc(18 * m * sizeof *c->d2[s]);
        if (!c->uv2[s] || !c->d2[s]) {
            esg_patch_destroy(&c);
            return NULL;
        }
        memcpy(c->uv2[s], p->uv2[s], 2 * m * sizeof *c->uv2[s]);
        if (p->d2[s])
            memcpy(c->d2[s], p->d2[s], 18 * m * sizeof *c->d2[s]);
    }
    if (esg_curveside_copy(c, p, &e) != ESG_OK)
        esg_patch_destroy(&c);
    return c;
}
