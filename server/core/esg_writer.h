/* esg_writer.h: grid files: Plot3D multi-block (ASCII and binary) and VTK
   XML StructuredGrid (.vts per block + .vtm for the set). */
#ifndef ESG_WRITER_H
#define ESG_WRITER_H

#include "esg_patch.h"

typedef enum { ESG_P3D_ASCII = 0, ESG_P3D_BINARY = 1 } esg_p3d_format;

/* Plot3D whole multi-block grid, 3-D form with K = 1 (byte layout in
   proto/PROTOCOL.md, "Grid files"). */
esg_status esg_write_plot3d(const char *path, const esg_patch_t *const *patches, size_t np,
                            esg_p3d_format fmt, esg_error_t *err);

/* Read a Plot3D file written by esg_write_plot3d: *nb blocks, dims[2*b] =
   (I,J), xyz (x..., y..., z... per block in file order, converted to
   interleaved xyz per node, i fastest). Caller frees *dims and *xyz. */
esg_status esg_read_plot3d(const char *path, esg_p3d_format fmt, size_t *nb, int **dims,
                           double **xyz, esg_error_t *err);

/* VTK: writes DIR/BASE.vtm and DIR/BASE_<patch>.vts with point data u, v,
   f, g. */
esg_status esg_write_vtk(const char *dir, const char *base, const esg_patch_t *const *patches,
                         size_t np, esg_error_t *err);

#endif
