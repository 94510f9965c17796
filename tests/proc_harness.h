/* proc_harness.h: child processes for the integration tests that start
   the real binaries ($ESG_BIN): spawn with the output in a log file of the
   test's temporary directory, bounded waits, kills, and clean-up. The state
   below (bin_dir, tmpdir, the children to kill) belongs to the program that
   includes it. */
#ifndef PROC_HARNESS_H
#define PROC_HARNESS_H

#include "esg_rpc.h"

#include <check.h>
#include <dirent.h>
#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <stdio.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

extern char **environ;

#define MAX_CHILDREN 16

static char bin_dir[2048];
static char tmpdir[256];
static pid_t children[MAX_CHILDREN];
static int nchildren;

/* ---- processes ---- */

/* Start the program at `path` with args, stdout and stderr appended to
   tmpdir/log; remembered for the clean-up. */
static pid_t spawn_path(const char *path, const char *const *args, const char *log)
{
    const char *argv[64];
    int n = 0;
    argv[n++] = path;
    for (int k = 0; args[k] && n < 63; k++)
        argv[n++] = args[k];
    argv[n] = NULL;
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    char logpath[512];
    snprintf(logpath, sizeof logpath, "%s/%s", tmpdir, log);
    posix_spawn_file_actions_addopen(&fa, 1, logpath, O_WRONLY | O_CREAT | O_APPEND, 0644);
    posix_spawn_file_actions_addopen(&fa, 2, logpath, O_WRONLY | O_CREAT | O_APPEND, 0644);
    pid_t pid = -1;
    int rc = posix_spawn(&pid, path, &fa, NULL, (char *const *)argv, environ);
    posix_spawn_file_actions_destroy(&fa);
    ck_assert_msg(rc == 0, "cannot start %s: %s", path, strerror(rc));
    if (nchildren < MAX_CHILDREN)
        children[nchildren++] = pid;
    return pid;
}

/* The same for program `prog` of $ESG_BIN (bin_dir). */
static pid_t spawn(const char *prog, const char *const *args, const char *log)
{
    char path[4096];
    snprintf(path, sizeof path, "%s/%s", bin_dir, prog);
    return spawn_path(path, args, log);
}

/* Wait up to `timeout` s for pid to exit; its wait status, or -1. */
static int wait_exit(pid_t pid, double timeout)
{
    double end = esg_rpc_now() + timeout;
    for (;;) {
        int st;
        pid_t r = waitpid(pid, &st, WNOHANG);
        if (r == pid) {
            for (int k = 0; k < nchildren; k++)
                if (children[k] == pid)
                    children[k] = 0;
            return st;
        }
        if (r < 0 || esg_rpc_now() > end)
            return -1;
        usleep(10000);
    }
}

static void kill_child(pid_t pid)
{
    if (pid <= 0)
        return;
    kill(pid, SIGCONT);
    kill(pid, SIGKILL);
    wait_exit(pid, 5);
}

static int wait_file(const char *path, double timeout)
{
    double end = esg_rpc_now() + timeout;
    while (esg_rpc_now() < end) {
        if (access(path, R_OK) == 0)
            return 0;
        usleep(10000);
    }
    return -1;
}

static void tmp_path(char *buf, size_t n, const char *name)
{
    snprintf(buf, n, "%s/%s", tmpdir, name);
}

static void rm_rf(const char *path)
{
    struct stat sb;
    if (lstat(path, &sb) != 0)
        return;
    if (S_ISDIR(sb.st_mode)) {
        DIR *d = opendir(path);
        struct dirent *e;
        while (d && (e = readdir(d))) {
            if (!strcmp(e->d_name, ".") || !strcmp(e->d_name, ".."))
                continue;
            char sub[4096];
            snprintf(sub, sizeof sub, "%s/%s", path, e->d_name);
            rm_rf(sub);
        }
        if (d)
            closedir(d);
        rmdir(path);
    } else {
        unlink(path);
    }
}

#endif
