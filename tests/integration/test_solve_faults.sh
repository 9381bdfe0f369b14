#!/bin/sh
# test_solve_faults.sh: `swatch solve` under faults: a material folder on a full filesystem
# (a real 256 KiB tmpfs, when this runs as root), a corrupt frame, a truncated frame, a frame
# missing. Each fails with exit 1 and a message naming the file, never a crash, and the scan
# folder is left as it was.
set -u
B=$SWATCH_BUILD
T=$SWATCH_TMP/solve-faults
rm -rf "$T"; mkdir -p "$T"
fail=0
check() { # check NAME EXPECTED-EXIT PATTERN -- COMMAND...
	name=$1; want=$2; pat=$3; shift 4
	"$@" >"$T/$name.out" 2>&1
	rc=$?
	if [ $rc -ne "$want" ] || ! grep -q -- "$pat" "$T/$name.out"; then
		echo "FAIL $name: exit $rc (want $want), output:"; sed 's/^/    /' "$T/$name.out"; fail=1
	else
		echo "ok   $name: $(grep -m1 -- "$pat" "$T/$name.out")"
	fi
}

"$B/swatch" synth -o "$T/scan" --weave plain --lights 6 >/dev/null 2>&1 ||
	{ echo "swatch synth failed"; exit 1; }
sums() { (cd "$1" && find . -path ./material -prune -o -type f -print | sort | xargs md5sum); }
sums "$T/scan" >"$T/before"

if [ "$(id -u)" -eq 0 ] && mkdir -p "$T/full" && mount -t tmpfs -o size=256k tmpfs "$T/full" 2>/dev/null; then
	check enospc 1 "No space left on device" -- "$B/swatch" solve "$T/scan" -o "$T/full/material"
	leftovers=$(find "$T/full" -name '*.tmp.*' | wc -l)
	umount "$T/full"
	[ "$leftovers" -eq 0 ] || { echo "FAIL enospc: $leftovers temporary files left"; fail=1; }
else
	echo "skip enospc on a real tmpfs: needs root to mount one (the wrapped-write unit test test_fs_faults covers it)"
fi

cp -r "$T/scan" "$T/corrupt"
f=$(ls "$T/corrupt/frames"/light-2.* | head -n1)
head -c 300 "$f" >"$f.cut" && mv "$f.cut" "$f"
check truncated 1 "light-2" -- "$B/swatch" solve "$T/corrupt"
printf 'not an image\n' >"$f"
check textframe 1 "light-2" -- "$B/swatch" solve "$T/corrupt"
rm -f "$f"
check missing 1 "light-2" -- "$B/swatch" solve "$T/corrupt"
check nodir 1 "nosuch" -- "$B/swatch" solve "$T/nosuch"

sums "$T/scan" >"$T/after"
cmp -s "$T/before" "$T/after" || { echo "FAIL: the scan folder changed"; diff "$T/before" "$T/after"; fail=1; }
exit $fail
