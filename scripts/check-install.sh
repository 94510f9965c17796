#!/bin/sh
# Check `make install`: install into a temporary PREFIX, run the installed
# programs, build a program with `pkg-config --cflags --libs esgclient` and
# connect it to the installed daemon; then a DESTDIR staging install.
# Run by `make test` (after the programs are built); fails loudly.
set -u

MAKE=${MAKE:-make}
tmp=$(mktemp -d /tmp/esg-check-install.XXXXXX) || exit 1
daemon=""
cleanup() {
    [ -n "$daemon" ] && kill "$daemon" 2>/dev/null && wait "$daemon" 2>/dev/null
    rm -rf "$tmp"
}
trap cleanup EXIT
trap 'exit 1' INT TERM

passed=0
failed=0
ok() { passed=$((passed + 1)); echo "check-install: ok: $1"; }
fail() {
    failed=$((failed + 1))
    echo "check-install: FAIL: $1" >&2
    [ $# -gt 1 ] && [ -s "$2" ] && sed 's/^/    /' "$2" >&2
    return 0
}
finish() {
    echo "check-install: $passed passed, $failed failed"
    [ "$failed" -eq 0 ] && [ "$passed" -gt 0 ]
    exit $?
}

prefix="$tmp/prefix"
log="$tmp/log"

# 1. make install PREFIX=...
if $MAKE --no-print-directory install PREFIX="$prefix" > "$log" 2>&1; then
    ok "make install PREFIX=$prefix"
else
    fail "make install PREFIX=$prefix" "$log"
    finish
fi

missing=""
for f in bin/esgd bin/esg bin/esg-engine bin/esg-occt lib/libesgclient.a lib/libesgproto.a \
         lib/libesgcore.a lib/libesgplot.a lib/libesgclient.so lib/libesgproto.so lib/libesgcore.so \
         lib/libesgplot.so \
         include/esg/esg_client.h include/esg/esg_plot.h include/esg/esg_error.h \
         include/esg/esg_rpc.h lib/pkgconfig/esgclient.pc share/man/man1/esgd.1 \
         share/man/man1/esg.1 share/man/man1/esg-engine.1 share/doc/esg/esgd.service \
         share/doc/esg/PROTOCOL.md share/doc/esg/GRIDFILES.md share/doc/esg/examples/t2-p1.json \
         share/doc/esg/examples/t9.json; do
    [ -e "$prefix/$f" ] || missing="$missing $f"
done
if [ -z "$missing" ]; then ok "every file installed"; else fail "not installed:$missing"; fi

# shared libraries: a soname libesgX.so.MAJOR, the file it names, and the link
version=$("$prefix/bin/esgd" --version 2>/dev/null | sed -n 's/^esgd \([0-9.]*\).*/\1/p')
major=${version%%.*}
for n in esgcore esgproto esgclient; do
    lib="$prefix/lib/lib$n.so.$version"
    so=$(readelf -d "$lib" 2>/dev/null | sed -n 's/.*(SONAME).*\[\(.*\)\]/\1/p')
    if [ -n "$version" ] && [ "$so" = "lib$n.so.$major" ] && [ -e "$prefix/lib/$so" ] &&
       [ "$(readlink "$prefix/lib/lib$n.so")" = "lib$n.so.$version" ]; then
        ok "lib$n.so.$version: soname $so"
    else
        fail "shared library lib$n: file lib$n.so.$version, soname '$so', links"
    fi
done
# the client library names the protocol and core libraries it needs
if readelf -d "$prefix/lib/libesgclient.so.$version" 2>/dev/null |
       grep -q "NEEDED.*libesgproto.so.$major"; then
    ok "libesgclient.so needs libesgproto.so.$major"
else
    fail "libesgclient.so does not name libesgproto"
fi

# every program answers --version
for p in esgd esg esg-engine esg-occt; do
    if "$prefix/bin/$p" --version > "$log" 2>&1 && grep -q "^$p $version (protocol esg/" "$log"
    then
        ok "$p --version: $(cat "$log")"
    else
        fail "$p --version" "$log"
    fi
done

# the systemd unit is hardened: systemd-analyze's exposure at most 3.0
unit="$prefix/share/doc/esg/esgd.service"
if ! command -v systemd-analyze > /dev/null 2>&1; then
    echo "check-install: NOTE: systemd-analyze is not installed: the unit's exposure is not checked"
elif systemd-analyze security --offline=true --threshold=30 "$unit" > "$log" 2>&1; then
    ok "systemd unit: $(grep -o 'Overall exposure level.*' "$log")"
else
    fail "systemd-analyze security rates the unit above 3.0" "$log"
fi

[ -x "$prefix/bin/esgd" ] && [ -x "$prefix/bin/esg" ] && ok "programs are executable" ||
    fail "programs not executable"
grep -q "ExecStart=$prefix/bin/esgd " "$prefix/share/doc/esg/esgd.service" 2>/dev/null &&
    ok "systemd unit names the installed esgd" || fail "systemd unit ExecStart"

# 2. the installed programs run
if "$prefix/bin/esgd" --version > "$log" 2>&1 && grep -q '^esgd [0-9]' "$log"; then
    ok "esgd --version: $(cat "$log")"
else
    fail "installed esgd --version" "$log"
fi
if "$prefix/bin/esg" --help > "$log" 2>&1 && grep -q '^usage: esg ' "$log"; then
    ok "esg --help"
else
    fail "installed esg --help" "$log"
fi
if "$prefix/bin/esg-engine" --help > "$log" 2>&1 && grep -q '^usage: esg-engine ' "$log"; then
    ok "esg-engine --help"
else
    fail "installed esg-engine --help" "$log"
fi

# 3. man pages format without warnings
for m in esgd esg esg-engine; do
    page="$prefix/share/man/man1/$m.1"
    if ! command -v groff > /dev/null 2>&1; then
        fail "groff not installed (man-db's dependency): cannot check $m.1"
    elif groff -man -Tutf8 -ww -z "$page" > "$log" 2>&1 && [ ! -s "$log" ] &&
         ! grep -q '@PREFIX@' "$page"; then
        ok "man page $m.1 formats cleanly"
    else
        fail "man page $m.1" "$log"
    fi
done

# 4. pkg-config resolves, a program links and connects to the daemon; the
#    .pc is relative to its own place, so a moved install works as it is
if grep -q '^prefix=${pcfiledir}/../..$' "$prefix/lib/pkgconfig/esgclient.pc"; then
    ok "esgclient.pc: prefix=\${pcfiledir}/../.."
else
    fail "esgclient.pc prefix is not \${pcfiledir}-relative"
fi
mv "$prefix" "$tmp/moved"
prefix="$tmp/moved"
export PKG_CONFIG_PATH="$prefix/lib/pkgconfig"
export LD_LIBRARY_PATH="$prefix/lib"
if flags=$(pkg-config --cflags --libs esgclient 2> "$log"); then
    ok "pkg-config --cflags --libs esgclient: $flags"
else
    fail "pkg-config esgclient" "$log"
    finish
fi
cat > "$tmp/hello.c" <<'EOF'
/* connects to the daemon named in argv[1] and prints its protocol */
#include <esg_client.h>
#include <esg_plot.h>
#include <stdio.h>

int main(int argc, char **argv)
{
    if (argc != 2)
        return 2;
    esg_rpc_fault_t f = {0};
    esg_client_t *cl = esg_client_connect(argv[1], "check-install", 5.0, &f);
    if (!cl) {
        fprintf(stderr, "connect %s: %s\n", argv[1], f.msg);
        return 1;
    }
    const cJSON *p = cJSON_GetObjectItemCaseSensitive(esg_client_hello(cl), "protocol");
    int good = cJSON_IsString(p);
    printf("protocol %s\n", good ? p->valuestring : "(none)");
    esg_plot_opts_t o; /* links the picture module too */
    esg_plot_opts_default(&o);
    esg_client_destroy(&cl);
    return good && o.width > 0 ? 0 : 1;
}
EOF
# shellcheck disable=SC2086
if ${CC:-cc} -std=c11 -Wall -Werror -o "$tmp/hello" "$tmp/hello.c" $flags > "$log" 2>&1; then
    ok "a program builds with pkg-config esgclient (the install moved to $prefix)"
else
    fail "building against the installed esgclient" "$log"
    finish
fi
if readelf -d "$tmp/hello" | grep -q "NEEDED.*libesgclient.so.$major"; then
    ok "it links the shared libesgclient.so.$major"
else
    fail "the program did not link the shared library"
fi
# shellcheck disable=SC2046
if ${CC:-cc} -std=c11 -Wall -Werror -o "$tmp/hello-static" "$tmp/hello.c" \
       $(pkg-config --cflags esgclient) "$prefix/lib/libesgclient.a" "$prefix/lib/libesgplot.a" \
       "$prefix/lib/libesgproto.a" "$prefix/lib/libesgcore.a" $(sed -n 's/^Libs.private: //p' "$prefix/lib/pkgconfig/esgclient.pc") \
       $(pkg-config --libs libzmq libcjson cairo) > "$log" 2>&1; then
    ok "and statically with the archives and Libs.private"
else
    fail "static link with Libs.private" "$log"
fi
ep="ipc://$tmp/esgd.sock"
"$prefix/bin/esgd" --bind "$ep" --ready-file "$tmp/ready" --threads 1 -q > "$tmp/esgd.log" 2>&1 &
daemon=$!
n=0
while [ ! -s "$tmp/ready" ] && [ $n -lt 100 ] && kill -0 "$daemon" 2>/dev/null; do
    sleep 0.1
    n=$((n + 1))
done
if [ ! -s "$tmp/ready" ]; then
    fail "installed esgd did not become ready in 10 s" "$tmp/esgd.log"
elif "$tmp/hello" "$ep" > "$log" 2>&1 && grep -q '^protocol esg/' "$log"; then
    ok "it connects to the installed esgd: $(cat "$log")"
else
    fail "the program did not connect to esgd" "$log"
fi
kill "$daemon" 2>/dev/null
wait "$daemon" 2>/dev/null
daemon=""
if [ -e "$tmp/esgd.sock" ]; then
    fail "esgd left its ipc socket file $tmp/esgd.sock after SIGTERM"
else
    ok "esgd removed its ipc socket file on SIGTERM"
fi

# 5. DESTDIR stages under DESTDIR/PREFIX and keeps PREFIX in the files
stage="$tmp/stage"
if ! $MAKE --no-print-directory install PREFIX=/opt/esg DESTDIR="$stage" > "$log" 2>&1; then
    fail "make install DESTDIR=$stage PREFIX=/opt/esg" "$log"
elif [ -x "$stage/opt/esg/bin/esgd" ] && [ "$(ls "$stage")" = opt ] &&
     [ "$(PKG_CONFIG_PATH="$stage/opt/esg/lib/pkgconfig" pkg-config --variable=libdir esgclient)" \
       = "$stage/opt/esg/pkgconfig/../../lib" ] ||
     PKG_CONFIG_PATH="$stage/opt/esg/lib/pkgconfig" pkg-config --variable=libdir esgclient |
       grep -q "^$stage/opt/esg/lib/pkgconfig/../../lib$"; then
    ok "make install DESTDIR=... PREFIX=/opt/esg stages under DESTDIR; its .pc resolves there"
else
    fail "DESTDIR install: files not under DESTDIR/opt/esg, or esgclient.pc does not resolve there"
fi
grep -q "ExecStart=/opt/esg/bin/esgd " "$stage/opt/esg/share/doc/esg/esgd.service" &&
    ok "the staged unit names /opt/esg/bin/esgd" || fail "staged unit ExecStart"

finish
