/* fuzz_rpc.c: a libFuzzer target on the daemon's entry point: an input is
   one message, its frames separated by "\0FRAME\0" (tests/fuzz_harness.h),
   fed to esg_server_handle of an in-process daemon (one worker, small
   limits) that lives across inputs; every reply must be a proper JSON-RPC
   reply, and a status request must be answered after each input.
   Built and run by scripts/fuzz-rpc.sh (clang, -fsanitize=fuzzer,address,
   undefined); the seeds are tests/fuzz/corpus, replayed by test_fuzz. */
#include "../fuzz_harness.h"

#include <stdint.h>

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static fh_t h;
static int ready;

static void done(void)
{
    fh_close(&h);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    if (!ready) {
        if (fh_open(&h, 1) || !fh_probe(&h, "hello", "{\"protocol\":\"esg/1.0\"}", 0))
            abort();
        atexit(done);
        ready = 1;
    }
    fh_feed_blob(&h, data, size);
    if (h.bad) {
        fprintf(stderr, "malformed reply: %s\n", h.last_bad);
        abort();
    }
    if (!fh_probe(&h, "status", NULL, 0)) {
        fprintf(stderr, "no status reply after the input\n");
        abort();
    }
    return 0;
}
