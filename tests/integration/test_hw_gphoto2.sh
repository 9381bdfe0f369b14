#!/bin/sh
# swatchd with camera.backend=gphoto2 against build/vcam, a PTP/IP camera on loopback that the
# real libgphoto2 talks to, serving a scan made by `swatch synth`: a scan to a material (RAW+
# JPEG style pairs: the linear file is the frame, the other kept as "also"; color and focal
# length recorded), the connection dropped at shot 3 (clean failure, camera absent, the next
# scan reconnects), Device Busy retried, a stalled capture timing out while the daemon keeps
# answering, a camera missing at start (non-fatal, picked up by the next scan), and JPEG frames
# sent at 40 MB/s read into the solve as they download.
. "$(dirname "$0")/lib.sh"
. "$(dirname "$0")/vcam.sh"

# gp_daemon [swatchd options]: the daemon on the vcam at $VPORT (mock lights, trace on).
gp_daemon() {
	start_daemon -o camera.backend=gphoto2 -o camera.model="PTP/IP Camera" \
		-o camera.port="ptpip:127.0.0.1:$VPORT" -o camera.quiet_ms=150 -o scan.dark_frame=true "$@"
}

last_id() { ls "$T/scans" | sort | tail -n 1; }
frames_of() { grep -c '"role"' "$T/scans/$1/scan.json"; }

"$SWATCH" synth -o "$T/synth" >"$T/synth.log" 2>&1 || { echo "FAIL - swatch synth"; cat "$T/synth.log"; exit 1; }
make_replay # lib.sh wants a replay folder; the gphoto2 backend does not read it

# vcam serves frames in the sequencer's canonical order (dark, light 0..n-1): check the
# synth scan has what scan.dark_frame=true shoots.
check "the synth scan has a dark frame and 6 lights (the sequencer's plan with dark_frame)" \
	sh -c "grep -q '\"role\": \"dark\"' '$T/synth/scan.json' && [ \$(grep -c '\"role\": \"light\"' '$T/synth/scan.json') -eq 6 ]"

# ---- 1. a scan to a material; a JPEG beside each PNG; color and focal length -------------
start_vcam 0 --pair jpeg
gp_daemon -o scan.solve=true -o camera.sensor_width_mm=36
t0=$(date +%s)
out=$($CTL scan --label gp --wait 2>&1)
rc=$?
echo "$out" | tail -n 3 | sed 's/^/  | /'
check "scan --wait exits 0 (took $(( $(date +%s) - t0 )) s)" [ $rc -eq 0 ]
id=$(last_id)
check "scan.json says done" status_is "$id" done
check "a material was solved" [ -f "$T/scans/$id/material/normal.png" ] && [ -f "$T/scans/$id/material/material.json" ]
check "7 frames recorded" [ "$(frames_of "$id")" -eq 7 ]
check "the frame is the linear PNG, the JPEG kept beside it" \
	sh -c "[ -f '$T/scans/$id/frames/light-0.png' ] && [ -f '$T/scans/$id/frames/light-0-2.jpg' ]"
check "scan.json records the JPEG as also" grep -q '"frames/light-0-2.jpg"' "$T/scans/$id/scan.json"
check "scan.json: color linear (the camera said so)" grep -q '"color": "linear"' "$T/scans/$id/scan.json"
# EXIF 35 mm on a 36 mm sensor, 768 px wide: 746.7 px
check "scan.json: camera.focal_px from EXIF and camera.sensor_width_mm" \
	grep -Eq '"focal_px": 746\.6' "$T/scans/$id/scan.json"
check "the trace: the right light for every frame, all off at the end" trace_ok "$T/trace"
# vcam's order = the sequencer's: the n-th frame vcam served is the n-th capture traced
grep '^capture [0-9]*:' "$T/vcam.out" | sed 's/.*frames\///; s/\.png$//' >"$T/served"
grep '^capture' "$T/trace" | sed 's/^capture light /light-/; s/^capture dark/dark/' >"$T/shot"
check "vcam served the frame the sequencer shot, every time" cmp -s "$T/served" "$T/shot"
stop_daemon
stop_vcam

# ---- 2. the connection drops at shot 3; the next scan reconnects ------------------------
rm -f "$T/trace"
start_vcam 0 --drop-at 3
gp_daemon -o camera.timeout_ms=5000
out=$($CTL --json scan --wait)
rc=$?
check "scan --wait exits 1 when the camera drops" [ $rc -eq 1 ]
ev=$(echo "$out" | grep '"event":"error"')
echo "$ev" | sed 's/^/  | /'
check "an error event with code camera" sh -c "echo '$ev' | grep -q '\"code\":\"camera\"'"
check "the error names the shot (capture 3 = light 2)" sh -c "echo '$ev' | grep -q 'light 2'"
id=$(last_id)
check "scan.json says failed, code camera" sh -c "grep -q '\"status\": \"failed\"' '$T/scans/$id/scan.json' && grep -q '\"code\": \"camera\"' '$T/scans/$id/scan.json'"
check "frames 0-2 kept (dark, light-0, light-1)" sh -c "[ $(frames_of "$id") -eq 3 ] && cd '$T/scans/$id/frames' && [ -f dark.png ] && [ -f light-0.png ] && [ -f light-1.png ]"
check "all lights off at the end" trace_ok "$T/trace"
check "status shows the camera absent" sh -c "$CTL status | grep -q 'camera  gphoto2  NOT OK (absent)'"
check "status --json: camera ok false, state absent" sh -c "$CTL --json status | grep -q '\"camera\":{[^}]*\"ok\":false,\"state\":\"absent\"'"
out=$($CTL scan --wait 2>&1)
rc=$?
check "the next scan reconnects and succeeds without a restart" [ $rc -eq 0 ]
[ $rc -eq 0 ] || echo "$out" | tail -n 3 | sed 's/^/  | /'
check "its 7 frames" [ "$(frames_of "$(last_id)")" -eq 7 ]
check "the camera is ready again" sh -c "$CTL status | grep -q 'camera  gphoto2  ok (ready)'"
check "the daemon logged the reconnect" grep -q 'camera: connected to PTP/IP Camera' "$T/log"
check "all lights off" trace_ok "$T/trace"
stop_daemon
stop_vcam

# ---- 3. Device Busy twice: retried ------------------------------------------------------
rm -f "$T/trace"
start_vcam 0 --busy 2
gp_daemon
$CTL scan --wait >"$T/out" 2>&1
check "Device Busy twice: the scan still succeeds" [ $? -eq 0 ]
check "the backend retried twice" sh -c "[ \$(grep -c 'camera: busy; retry' '$T/log') -eq 2 ]"
check "7 frames" [ "$(frames_of "$(last_id)")" -eq 7 ]
stop_daemon
stop_vcam

# ---- 4. a stalled capture times out; the loop keeps answering ---------------------------
rm -f "$T/trace"
start_vcam 0 --stall-at 2
gp_daemon -o camera.timeout_ms=1500
t0=$(date +%s.%N)
$CTL scan --wait >"$T/out" 2>&1 &
spid=$!
wait_for 5 grep -q '^stall at capture 2' "$T/vcam.out"
# while the worker waits on libgphoto2, status answers at once
s0=$(date +%s%N)
st=$($CTL status)
s1=$(date +%s%N)
check "status answers during the stall in $(( (s1 - s0) / 1000000 )) ms" [ $(( (s1 - s0) / 1000000 )) -lt 500 ]
check "and says capturing" sh -c "echo '$st' | grep -q '^state: capturing'"
wait $spid
rc=$?
t1=$(date +%s.%N)
el=$(echo "$t1 - $t0" | bc 2>/dev/null || echo 0)
sed 's/^/  | /' "$T/out" | tail -n 2
check "the stalled scan fails" [ $rc -eq 1 ]
check "with a clear timeout naming camera.timeout_ms" grep -q 'no picture from the camera within 1500 ms (camera.timeout_ms)' "$T/out"
# (the setup, opening the camera through libgphoto2, stretches SWATCH_TIME_SCALE times under
# memcheck)
check "within camera.timeout_ms plus the setup (${el} s)" sh -c "echo '$el < 4.5 * $TSCALE' | bc | grep -q 1"
check "lights off" trace_ok "$T/trace"
check "the daemon is serving" sh -c "$CTL status | grep -q '^state: idle'"
stop_daemon
stop_vcam

# ---- 5. no camera at start: non-fatal, picked up by the next scan -----------------------
rm -f "$T/trace"
start_vcam 0
port=$VPORT
stop_vcam # the port is free now: nothing answers there
gp_daemon
check "the daemon starts without its camera" kill -0 "$DPID"
check "status: camera absent, with the reason" wait_for 5 sh -c "$CTL status | grep -q 'camera  gphoto2  NOT OK (absent): .*127.0.0.1'"
$CTL scan >"$T/out" 2>&1
check "a scan is refused with rig while it is missing" sh -c "[ $? -eq 1 ] && grep -q '^swatchctl: rig' '$T/out'"
start_vcam "$port"
$CTL scan --wait >"$T/out" 2>&1
check "once the camera is there the next scan opens it and succeeds" [ $? -eq 0 ]
check "status: camera ready" sh -c "$CTL status | grep -q 'camera  gphoto2  ok (ready)'"
check "all lights off" trace_ok "$T/trace"
stop_daemon
check "exit 0" [ $? -eq 0 ]
stop_vcam

# ---- 6. a camera that accepts the connection and never answers: opened on a worker ------
if ! command -v python3 >/dev/null 2>&1; then
	echo "note: python3 missing: the mute-camera check is left out"
	finish
fi
python3 -c '
import socket, sys
s = socket.socket(); s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
s.bind(("127.0.0.1", 0)); s.listen(8)
print(s.getsockname()[1], flush=True)
held = []
while True:
    held.append(s.accept()[0])
' >"$T/mute.out" &
VPID=$!
wait_for 10 grep -q '^[0-9]' "$T/mute.out"
VPORT=$(cat "$T/mute.out")
gp_daemon
s0=$(date +%s%N)
st=$($CTL status)
s1=$(date +%s%N)
echo "$st" | grep camera | sed 's/^/  | /'
check "status answers in $(( (s1 - s0) / 1000000 )) ms while libgphoto2 waits on the mute camera" \
	[ $(( (s1 - s0) / 1000000 )) -lt 500 ]
check "and says the camera is opening" sh -c "echo '$st' | grep -q 'camera  gphoto2  NOT OK (opening)'"
$CTL scan >"$T/out" 2>&1
rc=$?
check "a scan asked meanwhile waits for that open, then is refused with rig" sh -c "[ $rc -eq 1 ] && grep -q '^swatchctl: rig: .*Timeout' '$T/out'"
check "the daemon is serving" sh -c "$CTL status | grep -q '^state: idle'"
stop_daemon
check "exit 0" [ $? -eq 0 ]
stop_vcam

# ---- 7. JPEG frames at 40 MB/s: read into the solve as they download ----------------------
"$SWATCH" synth --jpeg -o "$T/synth-jpeg" >"$T/synth.log" 2>&1 || { echo "FAIL - swatch synth --jpeg"; cat "$T/synth.log"; exit 1; }
mv "$T/synth" "$T/synth-png" && mv "$T/synth-jpeg" "$T/synth"
rm -f "$T/trace"
start_vcam 0 --object-rate-mb-s 40
gp_daemon -o scan.solve=true -o solve.preview=false
$CTL scan --label jpeg --wait >"$T/out" 2>&1
rc=$?
tail -n 2 "$T/out" | sed 's/^/  | /'
check "a scan of JPEG frames sent at 40 MB/s is done" [ $rc -eq 0 ]
id=$(last_id)
check "its frames are the camera's JPEGs" [ -f "$T/scans/$id/frames/light-0.jpg" ]
check "scan.json: color srgb" grep -q '"color": "srgb"' "$T/scans/$id/scan.json"
check "the solve started from the stack filled during the capture" \
	grep -Eq '"streamed": *true' "$T/scans/$id/material/material.json"
check "all lights off" trace_ok "$T/trace"
stop_daemon
stop_vcam
mv "$T/synth" "$T/synth-jpeg" && mv "$T/synth-png" "$T/synth"
finish
