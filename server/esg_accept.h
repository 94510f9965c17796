/* esg_accept.h: the daemon's file-descriptor budget. libzmq accepts
   connections on its own I/O thread and aborts the process when accept()
   fails with EMFILE on an ipc:// endpoint (libzmq 4.3: an errno_assert in
   ipc_listener.cpp), so a flood of connections must never bring the process
   to its file limit. esgd therefore raises RLIMIT_NOFILE to the hard limit
   and defines accept() and accept4() itself (the executable's definitions
   come first in the symbol lookup, so libzmq's listeners call them): a
   connection whose descriptor would reach the cap is closed at once and
   reported to libzmq as ECONNABORTED, which it ignores. The cap stays a
   reserve below the soft limit (re-read at every accept), so the daemon's
   own files (state, exports, ZAP) always have descriptors. Thread-safe. */
#ifndef ESG_ACCEPT_H
#define ESG_ACCEPT_H

#include <stddef.h>

/* Descriptors kept free below the soft limit for the daemon's own files. */
#define ESG_FD_RESERVE 64

/* Raise the soft RLIMIT_NOFILE to the hard limit; returns the soft limit
   now in force (or -1). */
long esg_fd_raise_limit(void);

/* The lowest descriptor number not in use now (the connections' base). */
int esg_fd_lowest_free(void);

/* Arm the cap: accepted descriptors >= fd_cap (or >= the soft limit minus
   ESG_FD_RESERVE, whichever is lower) are closed at once. 0 disarms. */
void esg_accept_set_cap(int fd_cap);

/* The cap in force now (the lower of the armed one and the limit's). */
int esg_accept_cap(void);

/* Connections refused at the cap since start. */
unsigned long esg_accept_refused(void);

#endif
