/* esg_accept.c: the descriptor budget and the accept() interposer of esgd
   (esg_accept.h). */
#include "esg_accept.h"

#include <errno.h>
#include <fcntl.h>
#include <stdatomic.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <sys/syscall.h>
#include <unistd.h>

int accept4(int fd, struct sockaddr *addr, socklen_t *len, int flags);

static atomic_int armed_cap;
static atomic_ulong refused;

long esg_fd_raise_limit(void)
{
    struct rlimit rl;
    if (getrlimit(RLIMIT_NOFILE, &rl))
        return -1;
    if (rl.rlim_cur < rl.rlim_max) {
        rl.rlim_cur = rl.rlim_max;
        setrlimit(RLIMIT_NOFILE, &rl);
        getrlimit(RLIMIT_NOFILE, &rl);
    }
    return rl.rlim_cur == RLIM_INFINITY || rl.rlim_cur > (rlim_t)1 << 30 ? 1L << 30
                                                                          : (long)rl.rlim_cur;
}

int esg_fd_lowest_free(void)
{
    int fd = open("/dev/null", O_RDONLY | O_CLOEXEC);
    if (fd >= 0)
        close(fd);
    return fd;
}

void esg_accept_set_cap(int fd_cap)
{
    atomic_store(&armed_cap, fd_cap > 0 ? fd_cap : 0);
}

int esg_accept_cap(void)
{
    int cap = atomic_load(&armed_cap);
    if (cap <= 0)
        return 0;
    struct rlimit rl;
    if (getrlimit(RLIMIT_NOFILE, &rl) == 0 && rl.rlim_cur != RLIM_INFINITY &&
        rl.rlim_cur < (rlim_t)cap + ESG_FD_RESERVE)
        cap = rl.rlim_cur > ESG_FD_RESERVE ? (int)rl.rlim_cur - ESG_FD_RESERVE : 1;
    return cap;
}

unsigned long esg_accept_refused(void)
{
    return atomic_load(&refused);
}

/* Descriptors are handed out lowest first, so s >= cap means at least cap
   are in use. */
static int admit(int s)
{
    if (s < 0) {
        if (errno == EMFILE)
            errno = ENFILE;   /* tolerated by every libzmq listener */
        return s;
    }
    int cap = esg_accept_cap();
    if (cap > 0 && s >= cap) {
        close(s);
        atomic_fetch_add(&refused, 1);
        errno = ECONNABORTED;
        return -1;
    }
    return s;
}

int accept4(int fd, struct sockaddr *addr, socklen_t *len, int flags)
{
    return admit((int)syscall(SYS_accept4, fd, addr, len, flags));
}

int accept(int fd, struct sockaddr *restrict addr, socklen_t *restrict len)
{
    return admit((int)syscall(SYS_accept4, fd, addr, len, 0));
}
