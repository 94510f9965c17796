/* esg_file.h: the whole-file reader, `mkdir -p` and the small text writer
   that the case loader, the state directory, the runners and the picture
   code share. */
#ifndef ESG_FILE_H
#define ESG_FILE_H

#include "esg_error.h"

#include <stddef.h>

/* The whole of the file at path, at most max bytes, into *out (malloc'ed,
   NUL-terminated, owned by the caller: free) and its length into *len (the
   NUL not counted; len may be NULL). ESG_EIO when it cannot be opened or
   read, ESG_ELIMIT when it is larger than max (read no further than that),
   ESG_ENOMEM; *out is then NULL. The message gives the reason; the caller
   names the file. */
esg_status esg_file_read(const char *path, size_t max, char **out, size_t *len,
                         esg_error_t *err);

/* mkdir -p: every missing directory of dir, mode 0777 (less the umask);
   ESG_OK when dir is (now) a directory, else ESG_EIO naming the component
   and errno. */
esg_status esg_file_mkdirs(const char *dir, esg_error_t *err);

/* text and a newline into the file at path (created or truncated);
   ESG_EIO naming the path when any write or the close fails. */
esg_status esg_file_write_text(const char *path, const char *text, esg_error_t *err);

#endif
