#!/bin/sh
# test_render_scan_dir.sh: `swatch render` given a scan folder instead of its material folder:
# before the solve it fails (1) saying DIR is a scan folder, where its material will be and
# what to run; after `swatch solve DIR` it renders DIR/material and says so.
set -u
B="$SWATCH_BUILD/swatch"
T="$SWATCH_TMP/render-scan-dir"
rm -rf "$T"; mkdir -p "$T"
fail() { echo "FAIL: $*"; exit 1; }

"$B" synth -o "$T/scan" --size 256x192 --lights 5 >/dev/null || fail "synth"
msg=$("$B" render "$T/scan" -o "$T/a.png" --size 64x36 2>&1); rc=$?
echo "before the solve: $msg"
[ $rc -eq 1 ] || fail "render of an unsolved scan folder must exit 1 (got $rc)"
echo "$msg" | grep -qF "$T/scan is a scan folder; its material is in $T/scan/material (run swatch solve $T/scan first)" ||
	fail "the message must say what DIR is and what to run: $msg"
[ ! -e "$T/a.png" ] || fail "nothing must be written"
"$B" solve "$T/scan" -q --no-preview || fail "solve"
msg=$("$B" render "$T/scan" -o "$T/b.png" --size 64x36 2>&1) || fail "render of a solved scan folder: $msg"
echo "after the solve: $msg"
echo "$msg" | grep -qF "rendering its material $T/scan/material" || fail "render must say it took DIR/material: $msg"
[ -s "$T/b.png" ] || fail "no PNG written"
"$B" render "$T/scan/material" -o "$T/c.png" --size 64x36 -q || fail "render of the material folder"
cmp -s "$T/b.png" "$T/c.png" || fail "the scan folder's render differs from its material folder's"
echo ok
