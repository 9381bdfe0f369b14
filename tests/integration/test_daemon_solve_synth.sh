#!/bin/sh
# Full scans through swatchd with the solve and the frame checks on, on synthetic rigs (swatch
# synth: a woven fabric, a chrome sphere, lights at finite distance, sensor noise) replayed by
# the mock camera: plain, twill and knit, and perforated burlap (its backdrops swapped by the
# operator, continue between them). Each must complete, and its maps must be the offline
# solve's of the same scan folder byte for byte: the solver's sums run in a fixed order
# whatever the thread count, so the daemon's solve (streamed as the frames arrive) and
# `swatch solve` (from the files) agree exactly unless they were given different frames.
# A camera knocked between the backdrops is still refused, its shift named. The perforated
# case is run on a physically rendered burlap too (tests/scenes/burlap-holes), and point lights
# on a rendered fold (tests/scenes/nonflat-unequal).
. "$(dirname "$0")/lib.sh"

SWATCH=$B/swatch
for p in "$SWATCH" "$B/tests/tools/shiftframe"; do
	[ -x "$p" ] || { echo "SKIP: $p is not built"; exit 77; }
done

# same_maps SCANDIR: the material the daemon wrote and the offline solve's, file for file.
same_maps() {
	"$SWATCH" solve "$1" -o "$T/offline" -q || return 1
	n=0
	for f in "$1"/material/*.png "$1"/material/*.exr "$1"/material/tile/*; do
		[ "$(basename "$f")" = preview.png ] && continue # a render of the maps, not a map
		[ -e "$f" ] || continue # no EXR unless export.formats asks for it
		o=$T/offline/${f#"$1"/material/}
		if ! cmp -s "$f" "$o"; then
			echo "  $f differs from $o"
			return 1
		fi
		n=$((n + 1))
	done
	rm -rf "$T/offline"
	echo "  $n map files identical"
	[ $n -ge 8 ]
}

# daemon: a daemon with the solve and the checks on (the mock camera reads its replay once).
daemon() { start_daemon -o scan.solve=true -o scan.check_frames=true; }

# scan_synth WEAVE [synth options]: the scan replayed, shot with the solve and checks on.
scan_synth() {
	weave=$1
	shift
	rm -rf "$T/replay"
	"$SWATCH" synth -o "$T/replay" --weave "$weave" --size 384x256 "$@" >/dev/null || return 1
	daemon
	out=$($CTL scan --label "$weave" --wait 2>&1)
	rc=$?
	echo "$out" | grep -v '^capture\|^load\|^calibrate\|^solve\|^flatten\|^finish\|^export\|^preview\|^matte\|^height\|^tile' | sed 's/^/  | /'
	id=$(echo "$out" | sed -n 's/^done: //p')
	stop_daemon || return 1
	[ $rc -eq 0 ] && [ -n "$id" ]
}

for weave in plain twill knit; do
	check "$weave: the scan completes, checks and solve on" scan_synth $weave
	check "$weave: scan.json says done" status_is "$id" done
	check "$weave: the daemon's maps are the offline solve's" same_maps "$T/scans/$id"
done

# Perforated burlap: black backdrop, continue, white backdrop, continue. The camera-moved
# check once took a backdrop frame for a relit light frame and the weave's repeat for a shift
# ("the backdrop white frame: the camera moved 20.2 px (-19.9, +3.8) since light 5").
rm -rf "$T/replay"
check "burlap: synth" sh -c "'$SWATCH' synth -o '$T/replay' --weave burlap --size 384x256 >/dev/null"
daemon
($CTL scan --perforated --label burlap --wait >"$T/wait.out" 2>&1; echo $? >"$T/wait.rc") &
check "burlap: the scan waits for the black backdrop" wait_for 20 sh -c "$CTL status | grep -q 'waiting: put the black backdrop'"
check "continue" $CTL continue
check "burlap: it waits for the white backdrop" wait_for 20 sh -c "$CTL status | grep -q 'waiting: put the white backdrop'"
check "continue" $CTL continue
check "burlap: the scan ends" wait_for 60 sh -c "[ -s '$T/wait.rc' ]"
grep -v '^capture\|^load\|^calibrate\|^solve\|^flatten\|^finish\|^export\|^preview\|^matte\|^height\|^tile' "$T/wait.out" | sed 's/^/  | /'
check "burlap: scan --wait exits 0" [ "$(cat "$T/wait.rc")" = 0 ]
id=$(sed -n 's/^done: //p' "$T/wait.out")
check "burlap: scan.json says done" status_is "$id" done
check "burlap: both backdrop frames kept" sh -c "[ -f '$T/scans/$id/frames/backdrop-black.png' ] && [ -f '$T/scans/$id/frames/backdrop-white.png' ]"
check "burlap: an alpha map" [ -f "$T/scans/$id/material/alpha.png" ]
check "burlap: the daemon's maps, alpha too, are the offline solve's" same_maps "$T/scans/$id"
stop_daemon

# perforated KIND: a perforated scan shot with the operator's two continues; id set.
perforated() {
	rm -f "$T/wait.out" "$T/wait.rc"
	daemon
	($CTL scan --perforated --label "$1" --wait >"$T/wait.out" 2>&1; echo $? >"$T/wait.rc") &
	wait_for 20 sh -c "$CTL status | grep -q 'waiting: put the black backdrop'" && $CTL continue >/dev/null &&
		wait_for 20 sh -c "$CTL status | grep -q 'waiting: put the white backdrop'" && $CTL continue >/dev/null &&
		wait_for 60 sh -c "[ -s '$T/wait.rc' ]"
	rc=$?
	grep -v '^capture\|^load\|^calibrate\|^solve\|^flatten\|^finish\|^export\|^preview\|^matte\|^height\|^tile' "$T/wait.out" | sed 's/^/  | /'
	id=$(sed -n 's/^done: //p' "$T/wait.out")
	stop_daemon || return 1
	[ $rc -eq 0 ] && [ "$(cat "$T/wait.rc")" = 0 ] && [ -n "$id" ]
}

# The same through a physically rendered burlap (tests/scenes/burlap-holes: Blender Cycles,
# the swatch 10 mm above its cards, casting its shadow on them, a real bead): nothing our own
# synth shaped. The camera-moved check must not take the cards for a move here either.
rm -rf "$T/replay"
cp -r "$S/tests/scenes/burlap-holes" "$T/replay"
check "rendered burlap: the scan completes, checks and solve on" perforated rendered-burlap
check "rendered burlap: scan.json says done" status_is "$id" done
check "rendered burlap: an alpha map" [ -f "$T/scans/$id/material/alpha.png" ]
check "rendered burlap: the daemon's maps, alpha too, are the offline solve's" same_maps "$T/scans/$id"
check "exit 0" [ $? -eq 0 ]

# The same scan with the camera knocked (5, 3) px while the white backdrop went in: refused,
# the shift and the frame it was measured against named; the daemon serves on.
check "burlap: the white backdrop frame moved" "$B/tests/tools/shiftframe" "$T/replay/frames/backdrop-white.png" 5 3
daemon
rm -f "$T/wait.rc"
($CTL scan --perforated --label knocked --wait >"$T/wait.out" 2>&1; echo $? >"$T/wait.rc") &
for swap in black white; do
	check "knocked: waits for the $swap backdrop" wait_for 20 sh -c "$CTL status | grep -q 'waiting: put the $swap backdrop'"
	check "continue" $CTL continue
done
check "knocked: the scan ends" wait_for 60 sh -c "[ -s '$T/wait.rc' ]"
sed 's/^/  | /' "$T/wait.out"
check "knocked: scan --wait fails" [ "$(cat "$T/wait.rc")" != 0 ]
check "knocked: the shift is named" grep -Eq 'failed \(check: the backdrop white frame: the camera moved 5\.[789] px \(\+5\.0, \+(2\.9|3\.0|3\.1)\) since the backdrop black frame \(at most 4\.0\)' "$T/wait.out"
id=$(ls "$T/scans" | grep -- '-knocked$')
check "knocked: scan.json says failed, code check" sh -c "grep -q '\"status\": \"failed\"' '$T/scans/$id/scan.json' && grep -q '\"code\": \"check\"' '$T/scans/$id/scan.json'"
check "knocked: the daemon serves on" state_is idle
stop_daemon
check "exit 0" [ $? -eq 0 ]

# Point lights through the daemon: a rendered scene (tests/scenes/nonflat-unequal: a fold under
# unequal lamps 150 mm away, a real bead; the mock camera replays its mm_per_px and focal
# length, not its mask or white card) shot with the solve on. The streamed solve places the
# lamps on their rays from the bead and models them per pixel (falloff, light vectors) as
# `swatch solve` of the same folder does: the maps identical, both saying "point". The frame
# checks stay off here: their camera-moved test reads the fold's shading under light 2 as a
# 23.7 px move since light 1 (not the lights' concern).
rm -rf "$T/replay"
cp -r "$S/tests/scenes/nonflat-unequal" "$T/replay"
scan_replay() {
	start_daemon -o scan.solve=true -o scan.check_frames=false
	out=$($CTL scan --label "$1" --wait 2>&1)
	rc=$?
	id=$(echo "$out" | sed -n 's/^done: //p')
	stop_daemon || return 1
	[ $rc -eq 0 ] && [ -n "$id" ]
}
point_model() { tr -d ' \n' <"$1" | grep -q '"light_model":"point"'; }
check "rendered fold: the scan completes, solve on" scan_replay rendered-fold
check "rendered fold: the daemon solved with point lights" point_model "$T/scans/$id/material/material.json"
check "rendered fold: from the streamed frames" sh -c "tr -d ' \n' <'$T/scans/$id/material/material.json' | grep -q '\"streamed\":true'"
check "rendered fold: the daemon's maps are the offline solve's" same_maps "$T/scans/$id"
"$SWATCH" solve "$T/scans/$id" -o "$T/offline-fold" -q
check "rendered fold: the offline solve used point lights too" point_model "$T/offline-fold/material.json"
rm -rf "$T/offline-fold"

finish
