/* esg_run.h: `esgd run CASE.json --out DIR`, the in-process runner. */
#ifndef ESG_RUN_H
#define ESG_RUN_H

/* argv[0] is "run". Returns the process exit status: 0 converged, 1 failed
   to converge or bad case file (message on stderr naming the field), 2 usage. */
int esg_run_main(int argc, char **argv);

#endif
