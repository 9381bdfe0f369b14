#!/bin/sh
# swatchctl live over the real socket on the mock rig (its preview: the replay's light
# frames in turn): -o FILE writes one JPEG at most 640 px a side with the swatch outlined in
# green (its box inside the frame, the outline's pixels green in the file, read back by
# djpeg when installed) and the bead in red where synth's truth has it; on a terminal
# (script(1)) a file is refreshed frame after frame, the place said; not on a terminal
# without -o, the frames go to the file too, said on stderr; refused (busy) while a scan runs; the mock's frames change from call to call.
. "$(dirname "$0")/lib.sh"

"$B/swatch" synth -o "$T/replay" --size 768x512 >"$T/synth.log" 2>&1 || { echo "FAIL - swatch synth"; exit 1; }
start_daemon -o camera.latency_ms=300 -o camera.focal_px=768   # synth's lens: its width
$CTL live -o "$T/one.jpg" >"$T/one.out"
rc=$?
cat "$T/one.out"
check "live -o: exit 0" [ $rc -eq 0 ]
check "a JPEG written" sh -c "head -c 3 '$T/one.jpg' | od -An -tx1 | grep -q 'ff d8 ff'"
check "it says the size (640 a side at most), the swatch's box and the bead" grep -q "^$T/one.jpg: 640x427, swatch at [0-9]*,[0-9]* [0-9]*x[0-9]*, bead " "$T/one.out"
$CTL --json live -o "$T/two.jpg" >"$T/two.json"
check "--json: the reply, the box inside the frame and most of it" python3 - "$T/two.json" <<'PY'
import json, sys
r = json.loads(open(sys.argv[1]).read().splitlines()[0])
assert r["ok"] and r["size"] == [640, 427] and r["camera_size"] == [768, 512], r["size"]
x, y, w, h = r["swatch"]["box"]
assert r["swatch"]["found"] and x >= 0 and y >= 0 and x + w <= 640 and y + h <= 427, r["swatch"]
# synth's swatch covers most of the frame, the sphere in a corner aside
assert w * h > 0.3 * 640 * 427, r["swatch"]
PY
check "the bead found in the frame where synth's truth says (scaled to 640: centre 1.5 px, radius 6%)" python3 - "$T/two.json" "$T/replay/truth/lights.json" <<'PY'
import json, sys
r = json.loads(open(sys.argv[1]).read().splitlines()[0])
b = r["bead"]
assert b["found"], b
sp = json.load(open(sys.argv[2]))["sphere"]
s = 640 / 768
(tx, ty), tr = [c * s for c in sp["center"]], sp["radius"] * s
(x, y), rr = b["center"], b["radius"]
print("bead (%.1f, %.1f) r %.1f; synth's, scaled: (%.1f, %.1f) r %.1f" % (x, y, rr, tx, ty, tr))
assert ((x - tx) ** 2 + (y - ty) ** 2) ** 0.5 < 1.5 and abs(rr / tr - 1) < 0.06
PY
if command -v djpeg >/dev/null; then
	djpeg -pnm "$T/two.jpg" >"$T/two.ppm"
	check "the outline is drawn: green pixels along the box's top edge" python3 - "$T/two.ppm" "$T/two.json" <<'PY'
import json, sys
data = open(sys.argv[1], "rb").read()
parts = data.split(b"\n", 3)
w, h = map(int, parts[1].split())
px = parts[3]
r = json.loads(open(sys.argv[2]).read().splitlines()[0])
x, y, bw, bh = r["swatch"]["box"]
green = 0
for xx in range(x + 2, x + bw - 2):
    i = 3 * (y * w + xx)
    R, G, B = px[i], px[i + 1], px[i + 2]
    green += G > 180 and R < 110 and B < 110
assert green > 0.8 * (bw - 4), (green, bw)
PY
	check "the bead's outline is drawn: red pixels on its circle" python3 - "$T/two.ppm" "$T/two.json" <<'PY'
import json, math, sys
data = open(sys.argv[1], "rb").read()
parts = data.split(b"\n", 3)
w, h = map(int, parts[1].split())
px = parts[3]
b = json.loads(open(sys.argv[2]).read().splitlines()[0])["bead"]
(cx, cy), r = b["center"], b["radius"]
red = n = 0
for a in range(0, 360, 5):
    x, y = round(cx + (r + 0.5) * math.cos(math.radians(a))), round(cy + (r + 0.5) * math.sin(math.radians(a)))
    if 0 <= x < w and 0 <= y < h:
        i = 3 * (y * w + x)
        n += 1
        red += px[i] > 180 and px[i + 1] < 110 and px[i + 2] < 110
assert n > 36 and red > 0.8 * n, (red, n)
PY
else
	echo "note: djpeg absent: the outline's pixels are not checked"
fi
# every light's frame: the swatch found, most of the frame (not a thread of the weave)
for k in 1 2 3 4 5 6; do
	$CTL --json live -o "$T/k$k.jpg" >"$T/k$k.json"
done
check "six frames in turn (each light's): the swatch's box most of the frame in each" python3 - "$T"/k?.json <<'PY'
import json, sys
for f in sys.argv[1:]:
    r = json.loads(open(f).read().splitlines()[0])
    x, y, w, h = r["swatch"]["box"]
    assert r["swatch"]["found"] and w * h > 0.3 * 640 * 427, (f, r["swatch"])
PY
check "the mock's preview changes from frame to frame (the replay's lights in turn)" sh -c "! cmp -s '$T/one.jpg' '$T/two.jpg'"

# on a terminal: a file refreshed, the place said, a line per frame redrawn
if command -v script >/dev/null; then
	script -qfec "$CTL live --file '$T/tty.jpg' --frames 4" /dev/null >"$T/tty.out" 2>&1
	tr '\r' '\n' <"$T/tty.out" | sed 's/\x1b\[K//g' >"$T/tty.txt"
	check "on a terminal: it says where the image is" grep -q "^live view in $T/tty.jpg (open it in an image viewer that reloads; Ctrl-C stops)" "$T/tty.txt"
	check "4 frames, the line redrawn" sh -c "grep -q '^frame 4: 640x427, swatch at ' '$T/tty.txt' && grep -q \"\$(printf '\r')\" '$T/tty.out'"
	check "the file is the last frame" sh -c "head -c 3 '$T/tty.jpg' | od -An -tx1 | grep -q 'ff d8 ff' && [ ! -e '$T/tty.jpg.tmp' ]"
else
	echo "note: script(1) absent: the terminal mode is not checked"
fi
$CTL live --file "$T/pipe.jpg" --frames 2 >"$T/pipe.out" 2>"$T/pipe.err"
check "off a terminal: the frames to the file, said on stderr" sh -c "grep -q 'not on a terminal: writing 2 frames to $T/pipe.jpg' '$T/pipe.err' && [ \$(grep -c '^frame [12]: ' '$T/pipe.out') -eq 2 ] && [ -s '$T/pipe.jpg' ]"
check "live --frames 0: usage, exit 2" sh -c "$CTL live --frames 0 2>/dev/null; [ \$? -eq 2 ]"
check "live -o into a missing folder: exit 1, named" sh -c "$CTL live -o '$T/nope/x.jpg' 2>&1 | grep -q 'live: writing $T/nope/x.jpg'"
id=$($CTL scan)
check "live while a scan runs: busy" sh -c "$CTL live -o '$T/busy.jpg' 2>&1 | grep -q '^swatchctl: busy: '"
wait_for 20 state_is idle
check "live --help" sh -c "$CTL live --help | grep -q -- '^  --frames'"
if command -v bash >/dev/null; then
	got=$(bash -c '. "$1"; COMP_WORDS=(swatchctl live -); COMP_CWORD=2; _swatchctl; printf "%s\n" "${COMPREPLY[@]}"' \
		sh "$S/completion/swatchctl.bash" | sort | tr '\n' ' ')
	check "completion of 'live -'" [ "$got" = "$(printf '%s\n' -o --file --frames -h --help | sort | tr '\n' ' ')" ]
fi
stop_daemon
finish
