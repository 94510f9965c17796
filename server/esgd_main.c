/* esgd_main.c: the esgd program: `esgd run CASE.json --out DIR` solves in
   process; any other invocation runs the daemon. */
#include "esg_daemon.h"
#include "esg_run.h"

#include <string.h>

int main(int argc, char **argv)
{
    if (argc >= 2 && strcmp(argv[1], "run") == 0)
        return esg_run_main(argc - 1, argv + 1);
    return esg_daemon_main(argc, argv);
}
