#!/bin/sh
# demo.sh BUILD: swatchd on the mock rig (config/rigs/mock.conf) with a synthetic scan from
# `BUILD/swatch synth`, one `swatchctl scan --wait`, then where the scan, its maps and its
# preview are; stops the daemon. Exit 0 only when all of that worked.
set -u
BUILD=${1:-build}
cd "$(dirname "$0")/.." || exit 1
DEMO=$BUILD/demo
rm -rf "$DEMO"
mkdir -p "$DEMO"
DEMO=$(cd "$DEMO" && pwd)
SOCK=$DEMO/swatchd.sock
CTL="$BUILD/swatchctl -s $SOCK"

echo "demo: synthesising a sample scan into $DEMO/sample-scan"
if ! "$BUILD/swatch" synth -o "$DEMO/sample-scan" >"$DEMO/synth.log" 2>&1; then
	echo "demo: 'swatch synth' failed: $(tail -n 1 "$DEMO/synth.log")" >&2
	echo "demo: the synthetic scan generator (issue 3) is needed for the demo; nothing to replay" >&2
	exit 1
fi

"$BUILD/swatchd" --foreground -c config/rigs/mock.conf -o camera.replay="$DEMO/sample-scan" \
	-o scan.dir="$DEMO/scans" -o socket.path="$SOCK" -o daemon.state_dir="$DEMO/state" \
	-o button.fifo="$DEMO/button" 2>"$DEMO/swatchd.log" &
DPID=$!
trap 'kill -TERM $DPID 2>/dev/null; wait $DPID 2>/dev/null' EXIT INT TERM
i=0
until $CTL version >/dev/null 2>&1; do
	i=$((i + 1))
	if [ $i -gt 100 ] || ! kill -0 $DPID 2>/dev/null; then
		echo "demo: swatchd did not start; its log:" >&2
		cat "$DEMO/swatchd.log" >&2
		exit 1
	fi
	sleep 0.05
done
echo "demo: swatchd listening on $SOCK"

$CTL scan --label demo --wait
rc=$?
kill -TERM $DPID
wait $DPID
drc=$?
trap - EXIT INT TERM
if [ $rc -ne 0 ]; then
	echo "demo: the scan failed (swatchctl exit $rc); swatchd's log is $DEMO/swatchd.log" >&2
	exit 1
fi
if [ $drc -ne 0 ]; then
	echo "demo: swatchd exited with $drc" >&2
	exit 1
fi
SCAN=$(ls -d "$DEMO"/scans/*-demo | tail -n 1)
echo
echo "demo: scan     $SCAN"
echo "demo: maps     $SCAN/material/{albedo,normal,height}.png"
echo "demo: preview  $SCAN/material/preview.png"
for f in albedo.png normal.png preview.png; do
	[ -f "$SCAN/material/$f" ] || { echo "demo: $SCAN/material/$f is missing" >&2; exit 1; }
done
exit 0
