/* esg_export.h: files written into --export-dir that stay inside it. The
   writers (Plot3D, VTK with its .vts sidecars, CGNS through its library,
   cairo's PNG and SVG) write by path into a private staging directory
   (mkdtemp, mode 0700, under TMPDIR or /tmp), never into the export
   directory; each file they made is then published into the export
   directory relative to its fd: the directories of the export path are
   opened one by one with O_NOFOLLOW (a symlinked directory is refused),
   each file is copied into a fresh temporary name there (openat with
   O_CREAT | O_EXCL | O_NOFOLLOW) and renamed over its name (renameat,
   which replaces a directory entry and never writes through one). A name
   that exists as a symlink, a non-regular file or a file with other hard
   links is refused before anything is renamed. No check-then-open:
   whatever is swapped in meanwhile, nothing outside is written. */
#ifndef ESG_EXPORT_H
#define ESG_EXPORT_H

#include "esg_error.h"

#include <stddef.h>

/* The export root, opened once (O_DIRECTORY); -1 with err filled. */
int esg_export_open_root(const char *dir, esg_error_t *err);

/* The directory of the relative path rel under root (every component
   opened with O_NOFOLLOW | O_DIRECTORY), as an fd the caller closes; *base
   is rel's last component. rel is already checked to be made of
   [A-Za-z0-9_.-] components, none dot-led. -1 with err filled (ESG_EIO
   when it does not exist, ESG_EINVAL for a symlink). */
int esg_export_dir(int root, const char *rel, const char **base, esg_error_t *err);

/* A new private staging directory; its path in out[n]. */
esg_status esg_export_stage(char *out, size_t n, esg_error_t *err);

/* Publish every regular file of the staging directory `stage` into `into`
   (see above) and remove the staging directory, whatever the outcome.
   ESG_EINVAL (with the name) when a target may not be replaced, ESG_EIO
   when writing fails. */
esg_status esg_export_publish(const char *stage, int into, esg_error_t *err);

/* Remove a staging directory and what is in it. */
void esg_export_unstage(const char *stage);

#endif
