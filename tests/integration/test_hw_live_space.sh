#!/bin/sh
# swatchd on camera.backend=gphoto2 against build/vcam through the real libgphoto2, for the
# operator's station: live view and the pre-flight's free-space check.
# Live view: the Sony personality answers libgphoto2's capture preview (its live-view object
# 0xffffc002, the scan's light frames in turn, as JPEGs); `swatchctl live -o FILE` through swatchd writes
# a frame at most 640 px a side with the swatch outlined in green and the bead in red, where
# synth's truth has it; a Nikon without StartLiveView and a bare PTP camera have no live view:
# a clear error naming the camera, exit 1, and the daemon keeps serving.
# Free space: a camera with PTP's ImageSize (the vcam and Nikon personalities; a Nikon's goes
# through libgphoto2's Nikon driver) tells its frames' size, so on each a scan whose frames
# would not fit (the camera set to 60000x40000) is refused before any shot, naming the
# numbers, and one that fits runs; a camera without it (sony) scans the first time with a
# warning that there was no free-space check and why, and after that capture uses its size
# (no warning on the second scan).
. "$(dirname "$0")/lib.sh"
. "$(dirname "$0")/vcam.sh"

last_id() { ls "$T/scans" 2>/dev/null | sort | tail -n 1; }
gp_daemon() {
	start_daemon -o camera.backend=gphoto2 -o camera.model="PTP/IP Camera" \
		-o camera.port="ptpip:127.0.0.1:$VPORT" -o camera.quiet_ms=150 "$@"
}
make_replay # lib.sh wants a replay folder; the gphoto2 backend does not read it

# ---- live view --------------------------------------------------------------------------
"$SWATCH" synth -o "$T/synth" --jpeg >"$T/synth.log" 2>&1 || { echo "FAIL - swatch synth"; cat "$T/synth.log"; exit 1; }
start_vcam 0 --personality sony
gp_daemon -o camera.focal_px=768
# the first frame before any capture: the camera (no imagesize) has not told its frames'
# width, so the bead's circle is found orthographic (said in live.h): a few pixels off
$CTL --json live -o "$T/live0.jpg" >"$T/live0.json" 2>"$T/live0.err"
rc=$?
cat "$T/live0.err"
check "sony: live -o exits 0" [ $rc -eq 0 ]
check "sony: vcam gave its live-view object" grep -q '^live view 0: .*/light-0.jpg$' "$T/vcam.out"
check "sony: a JPEG written" sh -c "head -c 3 '$T/live0.jpg' | od -An -tx1 | grep -q 'ff d8 ff'"
bead_near() { # JSON TOLERANCE_PX TOLERANCE_RADIUS
	python3 - "$1" "$T/synth/truth/lights.json" "$2" "$3" <<'PY'
import json, sys
r = json.loads(open(sys.argv[1]).read().splitlines()[0])
assert r["ok"] and r["size"] == [640, 427] and r["camera_size"] == [768, 512], r
x, y, w, h = r["swatch"]["box"]
assert r["swatch"]["found"] and w * h > 0.3 * 640 * 427, r["swatch"]
b = r["bead"]
assert b["found"], b
sp = json.load(open(sys.argv[2]))["sphere"]
s = 640 / 768
(tx, ty), tr = [c * s for c in sp["center"]], sp["radius"] * s
(bx, by), br = b["center"], b["radius"]
print("  bead (%.1f, %.1f) r %.1f; synth's, scaled: (%.1f, %.1f) r %.1f" % (bx, by, br, tx, ty, tr))
assert ((bx - tx) ** 2 + (by - ty) ** 2) ** 0.5 < float(sys.argv[3]) and abs(br / tr - 1) < float(sys.argv[4])
PY
}
check "sony: the frame's size, the swatch found, the bead (orthographic: within 6 px, 10%)" bead_near "$T/live0.json" 6 0.10
# a test shot tells the backend the frames' size (the last capture's): then perspective
$CTL test-shot >"$T/ts.out" 2>&1
$CTL --json live -o "$T/live.jpg" >"$T/live.json" 2>"$T/live.err"
rc=$?
cat "$T/live.err"
check "sony: the next live frame is the next light's" sh -c "[ $rc -eq 0 ] && grep -q '^live view 1: .*/light-1.jpg$' '$T/vcam.out'"
check "sony: after a capture, the bead where synth's truth has it (1.5 px, 6%)" bead_near "$T/live.json" 1.5 0.06
check "sony: the two frames differ" sh -c "! cmp -s '$T/live0.jpg' '$T/live.jpg'"
if command -v djpeg >/dev/null; then
	djpeg -pnm "$T/live.jpg" >"$T/live.ppm"
	check "sony: the outlines drawn: green along the swatch's box, red on the bead's circle" python3 - "$T/live.ppm" "$T/live.json" <<'PY'
import json, math, sys
parts = open(sys.argv[1], "rb").read().split(b"\n", 3)
w, h = map(int, parts[1].split())
px = parts[3]
r = json.loads(open(sys.argv[2]).read().splitlines()[0])
def rgb(x, y):
    i = 3 * (y * w + x)
    return px[i], px[i + 1], px[i + 2]
is_green = lambda c: c[1] > 180 and c[0] < 110 and c[2] < 110
is_red = lambda c: c[0] > 180 and c[1] < 110 and c[2] < 110
x, y, bw, bh = r["swatch"]["box"]
green = sum(1 for xx in range(x + 2, x + bw - 2) if is_green(rgb(xx, y)))
assert green > 0.8 * (bw - 4), (green, bw)
(cx, cy), rr = r["bead"]["center"], r["bead"]["radius"]
red = n = 0
for a in range(0, 360, 5):
    pts = [(round(cx + (rr + d) * math.cos(math.radians(a))), round(cy + (rr + d) * math.sin(math.radians(a)))) for d in (0, 0.5, 1, 1.5)]
    pts = [p for p in pts if 0 <= p[0] < w and 0 <= p[1] < h]
    if pts:
        n += 1
        red += any(is_red(rgb(*p)) for p in pts)
assert n > 36 and red > 0.9 * n, (red, n)
PY
else
	echo "note: djpeg absent: the outlines' pixels are not checked"
fi
stop_daemon
stop_vcam

for pers in nikon bare; do
	start_vcam 0 --personality "$pers"
	gp_daemon
	out=$($CTL live -o "$T/$pers.jpg" 2>&1)
	rc=$?
	echo "  | $out"
	check "$pers: live refused, exit 1" [ $rc -eq 1 ]
	check "$pers: the error says the camera has no live view through libgphoto2" \
		sh -c "echo '$out' | grep -q '^swatchctl: rig: live view: PTP/IP Camera on .* has none through libgphoto2 (its capture preview is not supported'"
	[ "$pers" = nikon ] && check "nikon: libgphoto2's own reason given" \
		sh -c "echo '$out' | grep -q 'Sorry, your Nikon camera does not support LiveView mode)\$'"
	check "$pers: no file written" [ ! -e "$T/$pers.jpg" ]
	check "$pers: the daemon still serves" $CTL status
	stop_daemon
	stop_vcam
done

# ---- the pre-flight's free space ---------------------------------------------------------
rm -rf "$T/synth"
"$SWATCH" synth -o "$T/synth" --size 384x256 >"$T/synth.log" 2>&1 || { echo "FAIL - swatch synth"; exit 1; }
for pers in vcam nikon; do
	start_vcam 0 --personality "$pers" --image-size 60000x40000
	gp_daemon
	n=$(ls "$T/scans" 2>/dev/null | wc -l)
	out=$($CTL --json scan --wait 2>&1)
	rc=$?
	echo "  | $out" | cut -c1-400
	check "$pers: imagesize 60000x40000: the scan refused (exit 1), code io" sh -c "[ $rc -eq 1 ] && echo '$out' | grep -q '\"code\":\"io\"'"
	check "$pers: imagesize 60000x40000: the free and needed MB named, the frames' count and size" \
		sh -c "echo '$out' | grep -q 'MB free; this scan needs about [0-9.]* MB: [0-9]* frames of 60000x40000'"
	check "$pers: imagesize 60000x40000: nothing created, no shutter fired" \
		sh -c "[ \$(ls '$T/scans' 2>/dev/null | wc -l) -eq $n ] && ! grep -q '^capture' '$T/vcam.out'"
	stop_daemon
	stop_vcam
done

for pers in vcam nikon; do
	start_vcam 0 --personality "$pers"
	: >"$T/log"
	gp_daemon
	$CTL scan --wait >"$T/scan.out" 2>&1
	rc=$?
	check "$pers: its imagesize is the frames' (384x256): the scan fits and runs" [ $rc -eq 0 ]
	check "$pers: no warning of a missing free-space check" sh -c "! grep -q 'no free-space check' '$T/log'"
	stop_daemon
	stop_vcam
done

start_vcam 0 --personality sony
: >"$T/log"
gp_daemon
$CTL scan --wait >"$T/scan.out" 2>&1
rc=$?
check "sony (no imagesize): the first scan runs" [ $rc -eq 0 ]
check "sony: it warned there was no free-space check, and why" \
	grep -q 'pre-flight: no free-space check for this scan: the camera has no imagesize setting, and nothing was captured since it connected' "$T/log"
: >"$T/log"
$CTL scan --wait >"$T/scan.out" 2>&1
rc=$?
check "sony: the second scan runs, checked with the last capture's size (no warning)" \
	sh -c "[ $rc -eq 0 ] && ! grep -q 'no free-space check' '$T/log' && grep -q 'the frames. size from the last capture, 384x256' '$T/log'"
stop_daemon
stop_vcam
finish
