#!/bin/sh
# Run every test binary given; print a summary; fail if any failed.
set -u
failed=""
n=0
for t in "$@"; do
    n=$((n + 1))
    echo "== $t"
    if ! "$t"; then
        failed="$failed $t"
    fi
done
if [ -n "$failed" ]; then
    echo "FAILED:$failed" >&2
    exit 1
fi
echo "all $n test programs passed"
