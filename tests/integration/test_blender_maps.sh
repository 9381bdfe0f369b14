#!/bin/sh
# test_blender_maps.sh: Blender (not in CI: skipped without it) reads the maps export_maps
# writes, PNG and EXR, equal to the arrays written within each format's precision
# (tests/tools/mapdump.c writes them, tests/tools/blender_maps.py reads them with bpy).
set -u
command -v blender >/dev/null 2>&1 || { echo "SKIP: blender is not installed"; exit 77; }
DUMP="$SWATCH_BUILD/tests/tools/mapdump"
[ -x "$DUMP" ] || { echo "SKIP: $DUMP is not built"; exit 77; }
T="$SWATCH_TMP/blender-maps"
rm -rf "$T"
mkdir -p "$T"
"$DUMP" "$T" || { echo "FAIL: mapdump"; exit 1; }
out=$(HOME="$T" blender -b --factory-startup --python "$SWATCH_SRC/tests/tools/blender_maps.py" -- "$T" 2>&1)
rc=$?
echo "$out" | grep "^blender "
[ $rc -eq 0 ] || { echo "FAIL: Blender read a map off (exit $rc)"; echo "$out" | tail -20; exit 1; }
echo "$out" | grep -q "^blender: 0 of 10 files off" || { echo "FAIL: Blender did not read every map"; exit 1; }
echo ok
