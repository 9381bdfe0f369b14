#!/bin/sh
# test_layers.sh: no #include in src/ runs against the parts' order (scripts/layers.sh), and
# the check itself catches one that does (a copy of the tree with a backwards include, and
# one with a peer include).
set -u
[ -n "${SWATCH_SRC:-}" ] || SWATCH_SRC=$(cd "$(dirname "$0")/../.." && pwd)
SWATCH_TMP=${SWATCH_TMP:-/tmp}
pass=0; fail=0
ok() { pass=$((pass + 1)); echo "ok   $1"; }
no() { fail=$((fail + 1)); echo "FAIL $1"; }

if out=$(sh "$SWATCH_SRC/scripts/layers.sh" "$SWATCH_SRC" 2>&1); then
	ok "the tree's includes follow the order"
else
	no "the tree's includes follow the order:"; printf '%s\n' "$out"
fi

t="$SWATCH_TMP/layers"
rm -rf "$t"; mkdir -p "$t"
(cd "$SWATCH_SRC" && cp -r src daemon client scripts "$t/")
printf '#include "capture/sequencer.h"\n' >>"$t/src/base/fs.h"
out=$(sh "$t/scripts/layers.sh" "$t" 2>&1)
rc=$?
if [ $rc -ne 0 ] && printf '%s\n' "$out" | grep -q 'src/base/fs.h:[0-9]*: base includes capture/sequencer.h'; then
	ok "a backwards include (base to capture) is caught and named"
else
	no "a backwards include (base to capture) is caught and named (exit $rc): $out"
fi
sed -i '$d' "$t/src/base/fs.h"
printf '#include "render/render.h"\n' >>"$t/src/solve/tile.h"
if sh "$t/scripts/layers.sh" "$t" >/dev/null 2>&1; then no "a peer include (solve -> render) is caught"; else ok "a peer include (solve -> render) is caught"; fi
sed -i '$d' "$t/src/solve/tile.h"
mkdir -p "$t/src/newpart"
if sh "$t/scripts/layers.sh" "$t" >/dev/null 2>&1; then no "a part outside the order is caught"; else ok "a part outside the order is caught"; fi
rmdir "$t/src/newpart"
printf '#include "daemon/server.h"\n' >>"$t/client/swatchctl.c"
if sh "$t/scripts/layers.sh" "$t" >/dev/null 2>&1; then no "client -> daemon is caught"; else ok "client -> daemon is caught"; fi
rm -rf "$t"
echo "$pass passed, $fail failed"
[ "$fail" -eq 0 ]
