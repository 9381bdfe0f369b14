#!/bin/sh
# Perforated scans of the physically rendered burlap (tests/scenes/burlap-holes: Blender
# Cycles, the swatch 10 mm over its backdrop, docs/ACCURACY.md) through swatchd on the mock
# rig, checks and solve on, in both backdrop modes:
# - backlight (scan.backdrop=backlight, lights.backlight=6): the backdrop pair is shot with
#   the front lights off, panel off (a dark frame) then the panel alone; the replay gives the
#   rendered panel frame and the scene's dark frame. The matte is the plain triangulation.
# - operator (lit cards, two continues): every light on over the black card, then the white
#   one; the swatch shadows its card, so the matte is the shadow model.
# Each must complete; its alpha (and every other map) must be the offline solve's of the same
# scan folder byte for byte, material.json must name the mode and the model, and the alpha
# must be within 0.03 MAE of the renderer's coverage over the mask.
. "$(dirname "$0")/lib.sh"

SWATCH=$B/swatch
[ -x "$SWATCH" ] || { echo "SKIP: $SWATCH is not built"; exit 77; }
PY=python3
$PY -c 'import json' 2>/dev/null || { echo "SKIP: no python3 to read material.json"; exit 77; }
SCENE=$S/tests/scenes/burlap-holes

# same_alpha SCANDIR: the daemon's maps and the offline solve's, file for file, alpha among them.
same_alpha() {
	"$SWATCH" solve "$1" -o "$T/offline" -q || return 1
	[ -f "$1/material/alpha.png" ] || { echo "  no alpha.png"; return 1; }
	for f in "$1"/material/*.png "$1"/material/*.exr; do
		[ -e "$f" ] || continue # no EXR unless export.formats asks for it
		[ "$(basename "$f")" = preview.png ] && continue
		cmp -s "$f" "$T/offline/$(basename "$f")" || { echo "  $f differs from the offline solve's"; return 1; }
	done
	rm -rf "$T/offline"
}

# matte_is SCANDIR MODE MODEL: material.json's alpha record.
matte_is() {
	$PY - "$1/material/material.json" "$2" "$3" <<'EOF'
import json, sys
a = json.load(open(sys.argv[1]))["alpha"]
print("  alpha: %s" % json.dumps(a, sort_keys=True))
sys.exit(0 if a.get("backdrop_mode") == sys.argv[2] and a.get("model") == sys.argv[3] else 1)
EOF
}

# alpha_mae SCANDIR: the alpha against truth/alpha.png over the mask, at most 0.03 (16-bit
# grey PNGs read with the accuracy tool's reader).
alpha_mae() {
	npy=""
	for p in python3 /usr/bin/python3; do
		if "$p" -c 'import numpy' 2>/dev/null; then npy=$p; break; fi
	done
	[ -n "$npy" ] || { echo "  (no python3 with numpy: not measured)"; return 0; }
	"$npy" - "$S/tests/tools" "$1/material/alpha.png" "$SCENE" <<'EOF'
import sys
sys.path.insert(0, sys.argv[1])
import numpy as np
import accuracy as A
a = A.read_png(sys.argv[2])[..., 0]
t = A.read_png(sys.argv[3] + "/truth/alpha.png")[..., 0]
m = A.read_png(sys.argv[3] + "/swatch-mask.png")[..., 0] > 0.5
e = float(np.mean(np.abs(a - t)[m]))
print("  alpha MAE %.4f, open %.1f%% (truth %.1f%%)" % (e, 100 * np.mean(a[m] < 0.5), 100 * np.mean(t[m] < 0.5)))
sys.exit(0 if e <= 0.03 else 1)
EOF
}

# Backlight: the replay's backdrop frames are the panel alone and the dark frame.
rm -rf "$T/replay"
cp -r "$SCENE" "$T/replay"
check "backlight replay" $PY - "$T/replay/scan.json" <<'EOF'
import json, sys
s = json.load(open(sys.argv[1]))
for f in s["frames"]:
    if f["role"] == "backdrop":
        f["file"] = "frames/backlight.png" if f["backdrop"] == "white" else "frames/dark.png"
        f.pop("also", None)
json.dump(s, open(sys.argv[1], "w"), indent=2)
EOF
start_daemon -o scan.solve=true -o scan.check_frames=true -o scan.backdrop=backlight -o lights.backlight=6
out=$($CTL scan --perforated --label backlit --wait 2>&1)
rc=$?
echo "$out" | grep -v '^capture\|^load\|^calibrate\|^solve\|^flatten\|^finish\|^export\|^preview\|^matte\|^height\|^tile' | sed 's/^/  | /'
id=$(echo "$out" | sed -n 's/^done: //p')
check "backlight: the scan completes, checks and solve on, no prompt" sh -c "[ $rc -eq 0 ] && [ -n '$id' ]"
check "backlight: scan.json says done" status_is "$id" done
check "backlight: scan.json records the mode" grep -q '"backdrop": "backlight"' "$T/scans/$id/scan.json"
check "backlight: the backdrop pair with the front lights off: panel off, then the panel alone" sh -c "
	awk '/^lights /{m=\$2} /^capture backdrop/{print \$3, m}' '$T/trace' | tr '\n' ' ' | grep -qx 'black 0 white 64 '"
check "backlight: the daemon's alpha is the offline solve's" same_alpha "$T/scans/$id"
check "backlight: material.json: backlight, triangulation" matte_is "$T/scans/$id" backlight triangulation
check "backlight: alpha within 0.03 of the renderer's coverage" alpha_mae "$T/scans/$id"
stop_daemon
check "exit 0" [ $? -eq 0 ]

# Operator: lit cards, a continue at each.
rm -rf "$T/replay" "$T/trace"
cp -r "$SCENE" "$T/replay"
start_daemon -o scan.solve=true -o scan.check_frames=true
rm -f "$T/wait.rc"
($CTL scan --perforated --label lit --wait >"$T/wait.out" 2>&1; echo $? >"$T/wait.rc") &
for swap in black white; do
	check "operator: waits for the $swap backdrop" wait_for 20 sh -c "$CTL status | grep -q 'waiting: put the $swap backdrop'"
	check "continue" $CTL continue
done
check "operator: the scan ends" wait_for 60 sh -c "[ -s '$T/wait.rc' ]"
check "operator: scan --wait exits 0" [ "$(cat "$T/wait.rc")" = 0 ]
id=$(sed -n 's/^done: //p' "$T/wait.out")
check "operator: scan.json records the mode" grep -q '"backdrop": "operator"' "$T/scans/$id/scan.json"
check "operator: both cards lit by every front light" sh -c "
	awk '/^lights /{m=\$2} /^capture backdrop/{print \$3, m}' '$T/trace' | tr '\n' ' ' | grep -qx 'black 63 white 63 '"
check "operator: the daemon's alpha is the offline solve's" same_alpha "$T/scans/$id"
check "operator: material.json: operator, shadow" matte_is "$T/scans/$id" operator shadow
check "operator: alpha within 0.03 of the renderer's coverage" alpha_mae "$T/scans/$id"
stop_daemon
check "exit 0" [ $? -eq 0 ]
finish
