#!/bin/sh
# test_render_cli.sh: `swatch render` over a material folder with PNG maps only (no tile/):
# each shape writes a PNG of the asked size; bad arguments exit 2, a missing folder 1.
set -eu
SW="$SWATCH_BUILD/swatch"
T="$SWATCH_TMP/render-cli"
FIX="$SWATCH_SRC/tests/integration/render_fixtures.py"
# the first python3 with numpy (a pyenv shim may hide Debian's python3-numpy)
PY=""
for p in python3 /usr/bin/python3; do
	if "$p" -c 'import numpy' 2>/dev/null; then PY=$p; break; fi
done
[ -n "$PY" ] || { echo "skip: no python3 with numpy (python3-numpy)"; exit 77; }
rm -rf "$T"; mkdir -p "$T"
"$PY" "$FIX" material "$T/mat"

"$SW" render --help | grep -q -- "--shape"
for shape in drape sphere plane; do
	"$SW" render "$T/mat" -o "$T/$shape.png" --shape $shape --size 320x180 \
		--light 40,50 --light 150,20,0.3 --model ward --ward 0.3,0.1 --aniso-deg 45
	"$PY" - "$T/$shape.png" <<'PY'
import struct, sys
d = open(sys.argv[1], "rb").read()
assert d[:8] == b"\x89PNG\r\n\x1a\n"
w, h = struct.unpack(">II", d[16:24])
assert (w, h) == (320, 180), (w, h)
PY
done
cd "$T" && "$SW" render "$T/mat" -q --spp 1 && test -s "$T/preview.png"
set +e
"$SW" render "$T/mat" --shape cube >/dev/null 2>&1; [ $? -eq 2 ] || { echo "bad shape should exit 2"; exit 1; }
"$SW" render "$T/mat" --size 12 >/dev/null 2>&1; [ $? -eq 2 ] || { echo "bad size should exit 2"; exit 1; }
"$SW" render "$T/mat" --light 10 >/dev/null 2>&1; [ $? -eq 2 ] || { echo "bad light should exit 2"; exit 1; }
"$SW" render >/dev/null 2>&1; [ $? -eq 2 ] || { echo "no MATERIAL should exit 2"; exit 1; }
"$SW" render "$T/none" 2>"$T/err"; [ $? -eq 1 ] || { echo "missing folder should exit 1"; exit 1; }
set -e
grep -q "albedo" "$T/err"
echo ok
