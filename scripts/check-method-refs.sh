#!/bin/sh
# Every `METHOD §N` cited in the code and the protocol must name a section
# `## N.` of doc/METHOD.md; fails, listing the dangling citations.
set -u
cd "$(dirname "$0")/.." || exit 1
bad=0
for n in $(grep -rhoE 'METHOD §[0-9]+(–§[0-9]+)?' server proto client tests bench |
           grep -oE '[0-9]+' | sort -un); do
    if ! grep -q "^## $n\. " doc/METHOD.md; then
        echo "METHOD §$n is cited but doc/METHOD.md has no section $n:" >&2
        grep -rn "METHOD §$n\b" server proto client tests bench >&2
        bad=1
    fi
done
[ "$bad" = 0 ] && echo "every METHOD § citation names a section of doc/METHOD.md"
exit "$bad"
