/* esgd_main.c: the esgd program: `esgd run CASE.json --out DIR` solves in
   process; any other invocation runs the daemon. */
#include "esg_daemon.h"
#include "esg_run.h"

#include <string.h>

/* Under LeakSanitizer: fontconfig (loaded by cairo's text, for pictures)
   keeps a process-lifetime cache by design; it is not a leak of ours. */
const char *__lsan_default_suppressions(void);
const char *__lsan_default_suppressions(void) { return "leak:libfontconfig.so\n"; }

int main(int argc, char **argv)
{
    if (argc >= 2 && strcmp(argv[1], "run") == 0)
        return esg_run_main(argc - 1, argv + 1);
    return esg_daemon_main(argc, argv);
}
