#!/bin/sh
# test_accuracy_scenes.sh: swatch on the committed Blender Cycles renders (tests/scenes/, made
# by tests/scenes/rig.py): calibrate from the chrome bead, solve and check, measured against
# the renderer's truth by tests/tools/accuracy.py with the "ci" bounds of
# tests/scenes/bounds.json (bounds swatch meets today, so an accuracy regression fails here;
# `make accuracy` holds the physical bounds). docs/ACCURACY.md.
#
# The scenes: plain-plaid, twill-stripe, burlap-holes, white-card, jersey-knit, two-beads (the lamps
# where the rays from two beads meet) and plain-plaid's JPEG variant (ACCURACY_CI_SCENES overrides the list). Then the same measure on plain-plaid with
# light 2's frame replaced by light 4's must fail: the bounds catch a regression; a malformed
# bound must be named (exit 2).
set -u
PY=""
for p in python3 /usr/bin/python3; do
	if "$p" -c 'import numpy' 2>/dev/null; then PY=$p; break; fi
done
[ -n "$PY" ] || { echo "skip: no python3 with numpy (python3-numpy)"; exit 77; }
command -v djpeg >/dev/null 2>&1 || { echo "skip: no djpeg (libjpeg-turbo-progs) for the scenes' JPEG frames"; exit 77; }
T="$SWATCH_TMP/accuracy-scenes"
rm -rf "$T"
mkdir -p "$T"
ACC="$SWATCH_SRC/tests/tools/accuracy.py"
SCENES=$SWATCH_SRC/tests/scenes
fail=0

"$PY" "$ACC" --swatch "$SWATCH_BUILD/swatch" --scenes "$SCENES" --set ci \
	--only "${ACCURACY_CI_SCENES:-plain-plaid,twill-stripe,burlap-holes,white-card,jersey-knit,two-beads,plain-plaid.jpeg}" \
	--work "$T/run" >"$T/table" 2>&1
rc=$?
cat "$T/table"
if [ $rc -ne 0 ]; then
	echo "FAIL: accuracy.py exited $rc on the committed scenes (ci bounds)"
	fail=1
fi

# the regression: light 2's frame is light 4's (a frame swapped in the scan)
mkdir -p "$T/regress"
cp -r "$SCENES/plain-plaid" "$T/regress/plain-plaid"
cp "$SCENES/plain-plaid/frames/light-4.png" "$T/regress/plain-plaid/frames/light-2.png"
"$PY" "$ACC" --swatch "$SWATCH_BUILD/swatch" --scenes "$T/regress" --bounds "$SCENES/bounds.json" --set ci \
	--only plain-plaid --work "$T/regress-run" >"$T/regress-table" 2>&1
rc=$?
nfail=$(grep -c ' FAIL$' "$T/regress-table")
echo "plain-plaid with light 2's frame replaced by light 4's: exit $rc, $nfail rows fail:"
grep ' FAIL$' "$T/regress-table"
if [ $rc -ne 1 ] || [ "$nfail" -lt 1 ]; then
	echo "FAIL: the swapped frame was not caught (expected exit 1 and failing rows)"
	cat "$T/regress-table"
	fail=1
fi
# a malformed bound is named, not measured against
"$PY" -c 'import json, sys; b = json.load(open(sys.argv[1])); b["ci"]["plain-plaid"]["normal_mean_deg"] = {"bound": "x"}; json.dump(b, open(sys.argv[2], "w"))' \
	"$SCENES/bounds.json" "$T/bad-bounds.json"
"$PY" "$ACC" --swatch "$SWATCH_BUILD/swatch" --scenes "$SCENES" --bounds "$T/bad-bounds.json" --set ci \
	--only plain-plaid --work "$T/bad-run" >"$T/bad-out" 2>&1
rc=$?
if [ $rc -ne 2 ] || ! grep -q "scene plain-plaid, normal_mean_deg: must be a number" "$T/bad-out"; then
	echo "FAIL: a malformed bound must exit 2 naming the scene and figure (exit $rc)"
	cat "$T/bad-out"
	fail=1
fi
exit $fail
