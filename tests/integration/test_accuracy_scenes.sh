#!/bin/sh
# test_accuracy_scenes.sh: swatch on the committed Blender Cycles renders (tests/scenes/, made
# by tests/scenes/rig.py): calibrate from the chrome bead, solve and check, measured against
# the renderer's truth by tests/tools/accuracy.py with the "ci" bounds of
# tests/scenes/bounds.json (bounds swatch meets today, so an accuracy regression fails here;
# `make accuracy` holds the physical bounds). docs/ACCURACY.md.
set -u
PY=""
for p in python3 /usr/bin/python3; do
	if "$p" -c 'import numpy' 2>/dev/null; then PY=$p; break; fi
done
[ -n "$PY" ] || { echo "skip: no python3 with numpy (python3-numpy)"; exit 77; }
T="$SWATCH_TMP/accuracy-scenes"
rm -rf "$T"
"$PY" "$SWATCH_SRC/tests/tools/accuracy.py" --swatch "$SWATCH_BUILD/swatch" --scenes "$SWATCH_SRC/tests/scenes" \
	--set ci --only "${ACCURACY_CI_SCENES:-plain-plaid}" --work "$T"
