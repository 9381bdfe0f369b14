#!/bin/sh
# A print that does not repeat, scanned through swatchd (issue 22): the daemon's scans carry no
# mask, so the solver finds the swatch from the relief (material.json "swatch_region"), and the
# tile's print rule works there as on an offline scan with its mask. The print: a scan's light
# frames multiplied inside the swatch by a smooth random colour field (tests/tools/mkprint),
# which neither the tile code nor the fabric shaped: a synthetic plain weave (swatch synth),
# shot with the solve and the frame checks on, and a rendered knit (tests/scenes/jersey-knit,
# Blender Cycles), shot with the frame checks off (their camera-moved test reads the rendered
# knit's and twill's shading under the next light as a move of 8 to 30 px, printed or not: not
# the tile's concern). Each must end with the tile's warning in material.json, in the done
# event as `swatchctl scan --wait` prints it and in the daemon's log, the largest tile
# ("chosen": "none"), and maps the offline solve of the same folder makes byte for byte; the
# synthetic weave unprinted and the rendered plain-plaid (checks on) get no such warning and
# their common tile.
. "$(dirname "$0")/lib.sh"

SWATCH=$B/swatch
MKPRINT=$B/tests/tools/mkprint
for p in "$SWATCH" "$MKPRINT"; do
	[ -x "$p" ] || { echo "SKIP: $p is not built"; exit 77; }
done

# same_maps SCANDIR: the daemon's maps and the offline solve's, file for file.
same_maps() {
	"$SWATCH" solve "$1" -o "$T/offline" -q || return 1
	n=0
	for f in "$1"/material/*.png "$1"/material/tile/*; do
		[ "$(basename "$f")" = preview.png ] && continue
		if ! cmp -s "$f" "$T/offline/${f#"$1"/material/}"; then
			echo "  $f differs from the offline solve's"
			return 1
		fi
		n=$((n + 1))
	done
	rm -rf "$T/offline"
	echo "  $n map files identical"
	[ $n -ge 8 ]
}

# scan LABEL [CHECKS]: a scan of $T/replay through the daemon, the solve on, the frame checks
# on unless CHECKS is false; id and out set.
scan() {
	start_daemon -o scan.solve=true -o scan.check_frames="${2:-true}"
	out=$($CTL scan --label "$1" --wait 2>&1)
	rc=$?
	echo "$out" | grep -v '^capture\|^load\|^calibrate\|^solve\|^flatten\|^finish\|^export\|^preview\|^matte\|^height\|^tile' | sed 's/^/  | /'
	id=$(echo "$out" | sed -n 's/^done: //p')
	stop_daemon || return 1
	[ $rc -eq 0 ] && [ -n "$id" ]
}

# mj KEYPATH...: a value of the last scan's material.json (python3: json).
mj() {
	python3 -c 'import json, sys
d = json.load(open(sys.argv[1]))
for k in sys.argv[2:]:
    d = d[int(k)] if isinstance(d, list) else d.get(k)
    if d is None:
        break
print(json.dumps(d) if not isinstance(d, str) else d)' "$T/scans/$id/material/material.json" "$@"
}
command -v python3 >/dev/null || { echo "SKIP: no python3"; exit 77; }

print_warned() { mj warnings | grep -q 'tile: the albedo has a pattern that does not repeat'; }
no_print_warning() { [ -s "$T/scans/$id/material/material.json" ] && ! mj warnings | grep -q 'does not repeat'; }
region_from_relief() { [ "$(mj swatch_region from)" = relief ]; }
# region_on_swatch X0 Y0 X1 Y1: the region found lies within the swatch's cloth (x0 <= x < x1,
# y0 <= y < y1) and holds at least 80% of its width and height
region_on_swatch() {
	mj swatch_region box_px | python3 -c 'import json, sys
x, y, w, h = json.load(sys.stdin)
x0, y0, x1, y1 = map(int, sys.argv[1:])
print("  region", x, y, w, h, "in", x0, y0, x1, y1)
sys.exit(0 if x >= x0 and y >= y0 and x + w <= x1 and y + h <= y1 and w >= 0.8 * (x1 - x0) and h >= 0.8 * (y1 - y0) else 1)' "$@"
}
# printed LABEL: the checks on a printed scan just made
printed() {
	check "$1: the swatch found from the relief" region_from_relief
	check "$1: material.json warns of the print" print_warned
	check "$1: the tile holds no repeat (chosen none)" [ "$(mj tile chosen)" = none ]
	check "$1: the largest tile, not the weave's (at least 120 px a side)" python3 -c 'import sys, json
w, h = json.loads(sys.argv[1]); sys.exit(0 if min(w, h) >= 120 else 1)' "$(mj tile size_px)"
	check "$1: swatchctl scan --wait prints the warning" sh -c 'echo "$1" | grep -q "warning: *tile: the albedo has a pattern that does not repeat"' _ "$out"
	check "$1: the daemon logged it" grep -q "warning: tile: the albedo has a pattern that does not repeat" "$T/log"
	check "$1: the daemon's maps are the offline solve's" same_maps "$T/scans/$id"
}
: >"$T/log"

# a synthetic plain weave, printed; the swatch's cloth spans about x 5..320, y 4..252 (the bead
# and the table to its right)
rm -rf "$T/replay"
check "synth print: synth" sh -c "'$SWATCH' synth -o '$T/replay' --weave plain --size 384x256 >/dev/null"
check "synth print: mkprint" "$MKPRINT" "$T/replay" 7
check "synth print: the scan completes, checks and solve on" scan synth-printed
check "synth print: scan.json says done" status_is "$id" done
check "synth print: the region on the swatch" region_on_swatch 0 0 325 256
printed "synth print"

# the same weave unprinted: it repeats
rm -rf "$T/replay"
check "synth plain: synth" sh -c "'$SWATCH' synth -o '$T/replay' --weave plain --size 384x256 >/dev/null"
: >"$T/log"
check "synth plain: the scan completes, checks and solve on" scan synth-plain
check "synth plain: the swatch found from the relief" region_from_relief
check "synth plain: no print warning" no_print_warning
check "synth plain: the common tile" [ "$(mj tile chosen)" = common ]

# the rendered knit, printed (the scene's mask, x 19..268, y 19..364, lies 3 px inside the
# swatch's outline; the cloth reaches about 12 px past it)
rm -rf "$T/replay"
cp -r "$S/tests/scenes/jersey-knit" "$T/replay"
check "rendered print: mkprint" "$MKPRINT" "$T/replay" 7
: >"$T/log"
check "rendered print: the scan completes, solve on" scan rendered-printed false
check "rendered print: scan.json says done" status_is "$id" done
check "rendered print: the region on the swatch" region_on_swatch 7 7 282 377
printed "rendered print"

# the rendered plain-plaid: the plaid repeats
rm -rf "$T/replay"
cp -r "$S/tests/scenes/plain-plaid" "$T/replay"
check "plain-plaid: the scan completes, checks and solve on" scan plain-plaid
check "plain-plaid: the swatch found from the relief" region_from_relief
check "plain-plaid: the region on the swatch" region_on_swatch 7 7 282 377
check "plain-plaid: no print warning" no_print_warning
check "plain-plaid: the common tile" [ "$(mj tile chosen)" = common ]
check "plain-plaid: the daemon's maps are the offline solve's" same_maps "$T/scans/$id"

finish
