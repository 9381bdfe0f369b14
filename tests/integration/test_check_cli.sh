#!/bin/sh
# test_check_cli.sh: `swatch check` on a synthetic 6-light Lambertian scan (every light high PSNR,
# none flagged) and on the same scan with light 2's frame swapped for light 4's (light 2
# flagged, alone); check.json and check.png written; usage errors exit 2.
set -eu
SW="$SWATCH_BUILD/swatch"
T="$SWATCH_TMP/check"
FIX="$SWATCH_SRC/tests/integration/render_fixtures.py"
# the first python3 with numpy (a pyenv shim may hide Debian's python3-numpy)
PY=""
for p in python3 /usr/bin/python3; do
	if "$p" -c 'import numpy' 2>/dev/null; then PY=$p; break; fi
done
[ -n "$PY" ] || { echo "skip: no python3 with numpy (python3-numpy)"; exit 77; }
rm -rf "$T"; mkdir -p "$T"

"$SW" check --help >/dev/null
set +e
"$SW" check >/dev/null 2>&1; [ $? -eq 2 ] || { echo "no SCANDIR should exit 2"; exit 1; }
"$SW" check --bogus x >/dev/null 2>&1; [ $? -eq 2 ] || { echo "bad option should exit 2"; exit 1; }
"$SW" check "$T/none" 2>"$T/err"; [ $? -eq 1 ] || { echo "missing scan should exit 1"; exit 1; }
set -e
grep -q "scan.json" "$T/err"

"$PY" "$FIX" scan "$T/good"
"$SW" check "$T/good" -o "$T/good-out"
test -s "$T/good-out/check.png"
"$PY" - "$T/good-out/check.json" <<'PY'
import json, sys
j = json.load(open(sys.argv[1]))
ls = j["lights"]
assert [l["index"] for l in ls] == list(range(6)), ls
for l in ls:
    assert l["psnr"] > 40, l
    assert not l["flagged"], l
assert j["ok"] is True and j["flagged"] == []
print("good scan: psnr", ", ".join("%.1f" % l["psnr"] for l in ls))
PY

"$PY" "$FIX" scan "$T/swapped" --swap 2:4
"$SW" check "$T/swapped"        # default output: SCANDIR/check
"$PY" - "$T/swapped/check/check.json" <<'PY'
import json, sys
j = json.load(open(sys.argv[1]))
ls = j["lights"]
flagged = [l["index"] for l in ls if l["flagged"]]
assert flagged == [2], ls
assert j["ok"] is False and j["flagged"] == [2]
print("swapped scan: psnr", ", ".join("%.1f" % l["psnr"] for l in ls), "flagged", flagged)
PY
set +e
"$SW" check "$T/swapped" --strict -q 2>/dev/null; [ $? -eq 1 ] || { echo "--strict with a flag should exit 1"; exit 1; }
set -e
echo ok
