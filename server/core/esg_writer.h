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

/* VTK XML StructuredGrid arrays: text, appended raw binary (the default),
   or appended binary with zlib-compressed blocks (proto/GRIDFILES.md). */
typedef enum { ESG_VTK_BINARY = 0, ESG_VTK_ASCII = 1, ESG_VTK_ZLIB = 2 } esg_vtk_format;

/* VTK: writes DIR/BASE.vtm and DIR/BASE_<patch>.vts with point data u, v,
   f, g. */
esg_status esg_write_vtk(const char *dir, const char *base, const esg_patch_t *const *patches,
                         size_t np, esg_vtk_format fmt, esg_error_t *err);

/* The --format of esgd run and esg solve: "ascii" (Plot3D and VTK text),
   "binary" (Plot3D binary, VTK appended raw) or "zlib" (VTK arrays
   compressed). 0, or -1 for anything else. */
int esg_grid_format_parse(const char *s, esg_p3d_format *p3d, esg_vtk_format *vtk);

/* A Plot3D meta file (JSON, ParaView's and VTK's vtkPlot3DMetaReader) at
   `path` describing the grid file `xyz_name` (relative to it) as written
   by esg_write_plot3d in `fmt`, so that no reader has to guess. */
esg_status esg_write_plot3d_meta(const char *path, const char *xyz_name, esg_p3d_format fmt,
                                 esg_error_t *err);

/* Read a .vts written by esg_write_vtk (any of the three formats): I, J
   (checked against WholeExtent) and, each when not NULL, xyz [3 I J]
   interleaved, uv [2 I J] interleaved, f, g [I J]. Allocation is bounded
   by the file. ESG_EIO: cannot read; ESG_EINVAL: not such a file. */
esg_status esg_read_vts(const char *path, int I, int J, double *xyz, double *uv, double *f,
                        double *g, esg_error_t *err);

#endif
