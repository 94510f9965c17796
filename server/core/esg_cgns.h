/* esg_cgns.h: CGNS output of a multi-block surface grid (one structured zone
   per patch, 1-to-1 connectivity for shared edges) and a reader for it. */
#ifndef ESG_CGNS_H
#define ESG_CGNS_H

#include "esg_patch.h"
#include "esg_solve.h"

/* One shared edge: side `sa` of patch `pa` is side `sb` of patch `pb`,
   node by node. Nodes along a side are counted in increasing index order
   (j for imin/imax, i for jmin/jmax); `reversed` = 0: node k of a is node k
   of b, 1: node k of a is node n-1-k of b. pa == pb (a periodic seam) is
   allowed when sa != sb. The fields match esg_shared_t's first five. */
typedef struct {
    int pa, sa;   /* first patch (index into the patch array) and side      */
    int pb, sb;   /* second patch and side                                  */
    int reversed; /* 0 or 1, as above                                       */
} esg_cgns_conn_t;

/* Write `path` (HDF5-based CGNS, the library's default): base "Base" with
   CellDimension 2, PhysicalDimension 3; zone b = patches[b], Structured,
   I x J vertices, GridCoordinates CoordinateX/Y/Z in RealDouble (i fastest),
   a FlowSolution "FlowSolution" at Vertex with f, g, u, v in RealDouble
   (when the patch has uv, f and g), and a FamilyName naming the Family_t
   "F_<zone name>" of the base (one per zone; "F<b>_<cut name>" when the
   zone name is longer than 30 bytes, "Family.<b+1>" if that is a zone's
   name);
   for each conn[c], a GridConnectivity1to1 in zone pa (donor pb) and its
   mirror in zone pb (donor pa), named "edge<c>_<side>" after the receiving
   side. Zone names are the patch names with bytes outside [A-Za-z0-9_.-]
   made '_', cut to 32 bytes and made unique ("<name>_<b>"); each zone has a
   Descriptor "ESGPatchName" holding the real name (none if it is empty) and
   an Ordinal b + 1 (HDF5 lists zones in name order; the reader restores
   patch order from it). The patches and conns
   are borrowed. Validates every argument first (ESG_EINVAL names the patch
   or conn: out-of-range index or side, edges of different lengths, a side
   joined to itself, non-finite coordinates); ESG_EIO when the library
   cannot create or write the file (message: path and the library's text),
   and then no file is left. Thread-safe (the CGNS library is not: calls
   are serialized inside). */
esg_status esg_cgns_write(const char *path, const esg_patch_t *const *patches, size_t np,
                          const esg_cgns_conn_t *conn, size_t nconn, esg_error_t *err);

/* The connectivity of shared edges sh[nsh] (esg_shared_t, as the solver
   takes them): the one place that turns a kind of shared edge into 1-to-1
   records (fixed and floating edges, and periodic seams, give one record
   each; a new kind of edge adds its records here). *out is malloc'ed (at
   least one record, caller frees), *nconn its records; ESG_ENOMEM. */
esg_status esg_cgns_conn_from_shared(const esg_shared_t *sh, size_t nsh, esg_cgns_conn_t **out,
                                     size_t *nconn, esg_error_t *err);

/* esg_cgns_write with the connectivity of the shared edges sh[nsh]. */
esg_status esg_cgns_write_shared(const char *path, const esg_patch_t *const *patches, size_t np,
                                 const esg_shared_t *sh, size_t nsh, esg_error_t *err);

/* One zone as read back. */
typedef struct {
    char zone[33];  /* CGNS zone name                                         */
    char name[64];  /* ESGPatchName descriptor if present, else the zone name  */
                    /* (zones are in Ordinal order when every zone has a    */
                    /* distinct one in 1..nzone, else in file order)         */
    int I, J;       /* vertex counts                                          */
    double *xyz;    /* [3*I*J] interleaved x,y,z, node (i,j) at i + I*j         */
} esg_cgns_zone_t;

/* One GridConnectivity1to1 record as stored. Ranges are 1-based CGNS
   PointRange / PointRangeDonor: {i_begin, j_begin, i_end, j_end}; donor
   index = T (index - begin) + donor_begin, T given by `transform`. */
typedef struct {
    int zone;              /* 0-based zone holding the record               */
    int donor;             /* 0-based donor zone                            */
    char name[33];         /* connection name                               */
    long range[4];         /* PointRange in `zone`                          */
    long donor_range[4];   /* PointRangeDonor in `donor`                    */
    int transform[2];      /* CGNS Transform shorthand, entries +-1, +-2     */
} esg_cgns_1to1_t;

/* A whole file as read back; owned by the caller, freed by
   esg_cgns_grid_free. */
typedef struct {
    size_t nzone;            /* zones of base 1, in file order              */
    esg_cgns_zone_t *zone;   /* [nzone]                                     */
    size_t n1to1;            /* 1-to-1 records of every zone, zone order     */
    esg_cgns_1to1_t *c;      /* [n1to1]                                     */
} esg_cgns_grid_t;

/* Read base 1 of `path`: it must have CellDimension 2 and PhysicalDimension
   3, and only Structured zones with CoordinateX/Y/Z. Coordinates are read
   as RealDouble. Allocation is bounded by the file size. ESG_EIO: cannot
   open; ESG_EINVAL: not such a file (names zone / record). On failure *out
   is zeroed. */
esg_status esg_cgns_read(const char *path, esg_cgns_grid_t *out, esg_error_t *err);

/* Frees what esg_cgns_read allocated and zeroes *g; safe twice. */
void esg_cgns_grid_free(esg_cgns_grid_t *g);

/* The record esg_cgns_write stores in zone c->pa for `c`, with patch dims
   (Ia,Ja) and (Ib,Jb): range, donor range and transform (name left empty).
   ESG_EINVAL if the sides or lengths do not fit. */
esg_status esg_cgns_1to1_encode(const esg_cgns_conn_t *c, int Ia, int Ja, int Ib, int Jb,
                                esg_cgns_1to1_t *r, esg_error_t *err);

/* The inverse: the whole-edge connection record r of grid g describes,
   seen from r->zone (so c->pa = r->zone, c->pb = r->donor). ESG_EINVAL if r
   is not a whole-edge to whole-edge abutting record with a consistent
   transform. */
esg_status esg_cgns_1to1_decode(const esg_cgns_1to1_t *r, const esg_cgns_grid_t *g,
                                esg_cgns_conn_t *c, esg_error_t *err);

#endif
