# vcam.sh: the virtual PTP/IP camera for the gphoto2 integration tests (sourced after lib.sh,
# not run): VCAM and SWATCH checked (the test skips without them), libgphoto2's own leaks
# suppressed under SANITIZE=1, start_vcam and stop_vcam, and the traps that stop it.

VCAM=$B/vcam
SWATCH=$B/swatch
for p in "$VCAM" "$SWATCH"; do
	if [ ! -x "$p" ]; then
		echo "SKIP: $p is not built (make all build/vcam)"
		exit 77
	fi
done

# Under SANITIZE=1: libgphoto2 leaks in a failed or dropped gp_camera_init (ptp2's iconv and
# params, in a camlib unloaded at exit) and libusb in its device list, as test_camera_gphoto2
# notes; the slow unwinder names them.
printf 'leak:libgphoto2.so\nleak:libgphoto2_port.so\nleak:libusb-1.0.so\nleak:/libgphoto2/\n' >"$T/lsan.supp"
LSAN_OPTIONS="suppressions=$T/lsan.supp:fast_unwind_on_malloc=0:malloc_context_size=40${LSAN_OPTIONS:+:$LSAN_OPTIONS}"
export LSAN_OPTIONS

VPID=
stop_vcam() {
	if [ -n "$VPID" ]; then
		kill "$VPID" 2>/dev/null
		wait "$VPID" 2>/dev/null
	fi
	VPID=
}
trap 'stop_vcam; cleanup' EXIT
trap 'stop_vcam; cleanup; exit 1' INT TERM

# start_vcam PORT [vcam options]: serves $T/synth; PORT 0 picks one; sets VPORT.
start_vcam() {
	p=$1
	shift
	: >"$T/vcam.out"
	"$VCAM" --scan "$T/synth" --port "$p" --latency-ms 5 "$@" >"$T/vcam.out" 2>>"$T/vcam.err" &
	VPID=$!
	wait_for 5 grep -q '^listening on' "$T/vcam.out" || { echo "FAIL - vcam did not start"; cat "$T/vcam.err"; exit 1; }
	VPORT=$(sed -n 's/^listening on //p' "$T/vcam.out")
}
