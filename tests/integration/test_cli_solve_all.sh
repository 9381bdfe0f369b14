#!/bin/sh
# swatch solve --all DIR [--failed] [--jobs N]: every scan folder of DIR solved (hidden
# folders and folders without scan.json skipped), N at a time; the summary names each scan
# that failed and why (exit 1); --failed solves only the scans without a whole material; on
# a terminal (script(1)) a progress bar; a material replaced keeps its old one on failure.
set -u
B="$SWATCH_BUILD/swatch"
T="$SWATCH_TMP/cli-solve-all"
rm -rf "$T"
fails=0
ok() { echo "ok - $*"; }
bad() { echo "FAIL - $*"; fails=$((fails + 1)); }
check() { d=$1; shift; if "$@"; then ok "$d"; else bad "$d"; fi; }

"$B" synth -o "$T/lib/a-linen" --weave twill --size 256x192 --lights 5 >/dev/null || { echo "FAIL - synth"; exit 1; }
cp -r "$T/lib/a-linen" "$T/lib/b-twill"
cp -r "$T/lib/a-linen" "$T/lib/c-broken"
printf 'not a png' >"$T/lib/c-broken/frames/light-3.png"
mkdir -p "$T/lib/not-a-scan" "$T/lib/.trash/old"
cp "$T/lib/a-linen/scan.json" "$T/lib/.trash/old/"

"$B" solve --all "$T/lib" --jobs 2 --no-preview >"$T/all.out" 2>"$T/all.err"
rc=$?
cat "$T/all.out"
check "one scan failed: exit 1" [ $rc -eq 1 ]
check "the summary counts them (the hidden and scan.json-less folders skipped)" grep -qx "3 scans in $T/lib: 2 solved, 1 failed" "$T/all.out"
check "the failed one named with why (its frame)" grep -q "^  FAILED c-broken: .*light-3.png: not a decodable image" "$T/all.out"
check "the solved ones listed with their residual" sh -c "grep -q '^  ok     a-linen: relative residual median 0\.[0-9]*' '$T/all.out' && grep -q '^  ok     b-twill: ' '$T/all.out'"
check "their materials are whole" sh -c "[ -f '$T/lib/a-linen/material/material.json' ] && [ -f '$T/lib/b-twill/material/material.json' ]"
check "the failed one has no material, no leftover" sh -c "[ ! -e '$T/lib/c-broken/material' ] && [ ! -e '$T/lib/c-broken/.material.new' ]"
check "the trash was not solved" [ ! -e "$T/lib/.trash/old/material" ]
check "off a terminal, a line per scan on stderr" sh -c "grep -c '^[0-9]/3 ' '$T/all.err' | grep -qx 3"
# the same material as one `swatch solve` of that scan
"$B" solve "$T/lib/a-linen" -o "$T/one" --no-preview -q || bad "solve one"
check "a-linen's albedo is the single solve's" cmp -s "$T/one/albedo.png" "$T/lib/a-linen/material/albedo.png"

# --failed: only c-broken, once fixed
cp "$T/lib/a-linen/frames/light-3.png" "$T/lib/c-broken/frames/light-3.png"
a_before=$(md5sum <"$T/lib/a-linen/material/material.json")
"$B" solve --all "$T/lib" --failed --no-preview >"$T/failed.out" 2>&1
rc=$?
cat "$T/failed.out"
check "--failed: exit 0" [ $rc -eq 0 ]
check "--failed: c-broken alone, the others skipped" grep -qx "1 scan in $T/lib: 1 solved, 0 failed (2 with a whole material skipped: --failed)" "$T/failed.out"
check "a-linen untouched" [ "$(md5sum <"$T/lib/a-linen/material/material.json")" = "$a_before" ]
check "--failed again: nothing to do, exit 0" sh -c "'$B' solve --all '$T/lib' --failed | grep -q '^no scan to solve in .*every scan has a whole material'"

# a re-solve that fails keeps the old material
printf 'not a png' >"$T/lib/b-twill/frames/light-0.png"
b_before=$(md5sum <"$T/lib/b-twill/material/material.json")
"$B" solve --all "$T/lib" --no-preview >"$T/re.out" 2>&1
check "a failing re-solve is named" grep -q "^  FAILED b-twill: " "$T/re.out"
check "and its old material stays whole" sh -c "[ \"\$(md5sum <'$T/lib/b-twill/material/material.json')\" = '$b_before' ] && [ -f '$T/lib/b-twill/material/albedo.png' ]"

# on a terminal: the progress bar, redrawn
if command -v script >/dev/null; then
	script -qfec "'$B' solve --all '$T/lib' --jobs 2 --no-preview" /dev/null >"$T/tty.out" 2>&1
	check "on a terminal: a bar redrawn in place" sh -c "grep -q \"\$(printf '\r')\" '$T/tty.out' && grep -q '\[##########.*\] 3/3 solved, 1 failed' '$T/tty.out'"
else
	echo "note: script(1) absent: the terminal's progress bar is not checked"
fi

# usage
"$B" solve --failed "$T/lib/a-linen" >/dev/null 2>&1
check "--failed without --all: usage, exit 2" [ $? -eq 2 ]
"$B" solve --all "$T/lib" --jobs 0 >/dev/null 2>&1
check "--jobs 0: usage, exit 2" [ $? -eq 2 ]
"$B" solve --all "$T/nope" >/dev/null 2>"$T/nope.err"
check "--all of a missing folder: exit 1, named" sh -c "[ $? -eq 1 ] && grep -q 'nope: cannot read the folder' '$T/nope.err'"
check "--help shows --all" sh -c "'$B' solve --help | grep -q -- '--all'"
[ $fails -eq 0 ] || { echo "$fails check(s) failed"; exit 1; }
rm -rf "$T"
echo "all checks passed"
