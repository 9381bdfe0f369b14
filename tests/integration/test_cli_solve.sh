#!/bin/sh
# test_cli_solve.sh: the offline tools end to end: swatch synth -> calibrate -> solve, their
# exit statuses (0 ok, 1 failure with a message, 2 usage) and the material folder.
set -u
B="$SWATCH_BUILD/swatch"
T="$SWATCH_TMP/cli-solve"
rm -rf "$T"
fail() { echo "FAIL: $*"; exit 1; }

"$B" synth -o "$T/scan" --weave knit --size 384x256 --lights 5 --sphere-corner >/dev/null || fail "synth"
for f in scan.json frames/light-0.png frames/light-4.png frames/dark.png truth/normal.exr truth/albedo.exr \
	 truth/height.exr truth/lights.json truth/truth.json swatch-mask.png; do
	[ -f "$T/scan/$f" ] || fail "synth did not write $f"
done
grep -q '"focal_px"' "$T/scan/scan.json" || fail "scan.json has no camera.focal_px"
grep -q '"mm_per_px"' "$T/scan/scan.json" || fail "scan.json has no mm_per_px"
grep -q '"lattice_px"' "$T/scan/truth/truth.json" || fail "truth.json has no lattice"

"$B" calibrate "$T/scan" -o "$T/calib.json" || fail "calibrate"
grep -q '"swatch-calib/1"' "$T/calib.json" || fail "calib.json format"
grep -q '"perspective"' "$T/calib.json" || fail "calib.json is not perspective"

"$B" solve "$T/scan" -o "$T/mat" --calib "$T/calib.json" --no-preview || fail "solve"
for f in albedo.png normal.png height.png confidence.png material.json; do
	[ -f "$T/mat/$f" ] || fail "solve did not write $f"
done
# one copy of each map by default (export.formats = png); --formats png,exr adds the EXRs,
# never under tile/ (glTF reads PNG); material.json lists each file and the folder's size
for f in albedo.exr normal.exr tile/normal.exr; do
	[ -e "$T/mat/$f" ] && fail "the default solve wrote $f"
done
grep -q '"folder_bytes"' "$T/mat/material.json" || fail "material.json has no folder_bytes"
grep -q '"compression"' "$T/mat/material.json" || fail "material.json does not say how the maps are compressed"
"$B" solve "$T/scan" -o "$T/mat2" --calib "$T/calib.json" --no-preview --formats png,exr -q || fail "solve --formats png,exr"
for f in albedo.exr normal.exr height.exr confidence.exr albedo.png normal.png; do
	[ -f "$T/mat2/$f" ] || fail "solve --formats png,exr did not write $f"
done
[ -e "$T/mat2/tile/normal.exr" ] && fail "solve --formats png,exr wrote an EXR tile"
grep -q '"half"' "$T/mat2/material.json" || fail "material.json does not say the EXRs are half floats"
msg=$("$B" solve "$T/scan" -o "$T/mat3" --formats tiff 2>&1); rc=$?
[ $rc -eq 2 ] || fail "--formats tiff must exit 2 (got $rc)"
echo "$msg" | grep -q "tiff" || fail "the message must name the bad format: $msg"
grep -q '"total"' "$T/mat/material.json" || fail "material.json has no timings"
grep -q "calib.json" "$T/mat/material.json" || fail "material.json does not say where the lights came from"

# usage errors exit 2, failures exit 1 with a message naming what was wrong
"$B" solve >/dev/null 2>&1; [ $? -eq 2 ] || fail "solve without SCANDIR must exit 2"
"$B" synth --weave satin -o "$T/x" >/dev/null 2>&1; [ $? -eq 2 ] || fail "unknown weave must exit 2"
"$B" solve --help | grep -q "usage" || fail "solve --help"
"$B" calibrate --help | grep -q "usage" || fail "calibrate --help"
"$B" synth --help | grep -q "usage" || fail "synth --help"
msg=$("$B" solve "$T/nonexistent" 2>&1); rc=$?
[ $rc -eq 1 ] || fail "solve of a missing folder must exit 1 (got $rc)"
echo "$msg" | grep -q "nonexistent" || fail "the message must name the folder: $msg"
"$B" synth -o "$T/two" --lights 2 --size 128x96 >/dev/null || fail "synth 2 lights"
msg=$("$B" solve "$T/two" 2>&1); rc=$?
[ $rc -eq 1 ] || fail "two lights must fail with 1"
echo "two lights: $msg"
echo "$msg" | grep -q "at least 3 lights" || fail "two lights message: $msg"
"$B" synth -o "$T/nosph" --no-sphere --size 128x96 >/dev/null || fail "synth no sphere"
msg=$("$B" calibrate "$T/nosph" 2>&1); rc=$?
[ $rc -eq 1 ] || fail "no sphere must fail with 1"
echo "no sphere: $msg"
echo "$msg" | grep -q "no sphere found" || fail "no sphere message: $msg"
echo "ok"
