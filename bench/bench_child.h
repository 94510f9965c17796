/* bench_child.h: one benchmark sample in its own child process, so that
   its peak RSS (getrusage in the child) is its own. */
#ifndef BENCH_CHILD_H
#define BENCH_CHILD_H

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>

/* Fills *sample (plain bytes) from arg. */
typedef void (*bench_sample_fn)(const void *arg, void *sample);

/* Runs fn(arg, sample) in a forked child; its `size` bytes come back
   through a pipe into sample. Returns 1 when they did, 0 (sample zeroed)
   when anything failed. */
static inline int bench_in_child(bench_sample_fn fn, const void *arg, void *sample,
                                 size_t size)
{
    memset(sample, 0, size);
    int fd[2];
    if (pipe(fd) != 0)
        return 0;
    fflush(stdout);
    const pid_t pid = fork();
    if (pid == 0) {
        close(fd[0]);
        void *buf = calloc(1, size);
        if (buf)
            fn(arg, buf);
        _exit(buf && write(fd[1], buf, size) == (ssize_t)size ? 0 : 1);
    }
    close(fd[1]);
    const int ok = pid > 0 && read(fd[0], sample, size) == (ssize_t)size;
    close(fd[0]);
    if (pid > 0)
        waitpid(pid, NULL, 0);
    if (!ok)
        memset(sample, 0, size);
    return ok;
}

#endif
