#!/bin/sh
# Build the libFuzzer target tests/fuzz/fuzz_rpc.c with clang under ASan and
# UBSan and run it from the seed corpus tests/fuzz/corpus for a bounded
# number of runs (default 200000; FUZZ_RUNS overrides). New inputs go to
# build/fuzz/corpus, never into the committed seeds. Fails on any crash,
# leak, sanitizer report, malformed reply or hang (-timeout per input).
set -eu
RUNS=${FUZZ_RUNS:-200000}
OUT=build/fuzz
CC=${FUZZ_CC:-clang}
mkdir -p "$OUT/obj" "$OUT/corpus"
# The Makefile's own flags and source lists (the optional back ends as a
# default build has them: HYPRE if installed, never PETSc), so that this
# builds wherever `make` does.
VARS=$(make -s --no-print-directory -f Makefile -f - esg-print-vars <<'MK'
esg-print-vars: ; @echo "$(CPPFLAGS) $(HYPRE_CPPFLAGS) $(PKG_CFLAGS)|$(or $(LDLIBS_ALL),$(PROTO_NEEDS) $(PLOT_NEEDS) $(CORE_NEEDS))|$(CORE_SRC) $(PROTO_SRC) $(SERVER_SRC) $(CLIENT_SRC) $(PLOT_SRC)"
MK
)
CPP=${VARS%%|*}
REST=${VARS#*|}
LIBS=${REST%%|*}
SRCS=${REST#*|}
CFLAGS="-std=c11 -O1 -g -fno-omit-frame-pointer -fsanitize=fuzzer-no-link,address,undefined \
  -fno-sanitize-recover=all -pthread $CPP $(pkg-config --cflags libzmq libcjson)"
OBJS=""
# An object is rebuilt when its source or any header is newer (a struct that
# changed size under stale objects reads as a stack overflow).
NEWEST_H=$(ls -t $(find server proto client tests -name '*.h') | head -1)
for s in $SRCS tests/fuzz/fuzz_rpc.c; do
    o="$OUT/obj/$(echo "$s" | tr / _).o"
    if [ ! -f "$o" ] || [ "$s" -nt "$o" ] || [ "$NEWEST_H" -nt "$o" ]; then
        $CC $CFLAGS -c "$s" -o "$o"
    fi
    OBJS="$OBJS $o"
done
$CC -fsanitize=fuzzer,address,undefined -o "$OUT/fuzz_rpc" $OBJS $LIBS -lm -pthread
ASAN_OPTIONS=detect_leaks=1 "$OUT/fuzz_rpc" -runs="$RUNS" -timeout=10 -max_len=65536 \
    -print_final_stats=1 -artifact_prefix="$OUT/" "$OUT/corpus" tests/fuzz/corpus
