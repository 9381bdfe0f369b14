#!/bin/sh
# Finding scans over the real socket on the mock rig: `swatchctl scans` as a table under a
# header (id, label, date, tile size in mm from the solved material, status, frames), its
# filters (--label, --since, --status, --tag) and --json; `note` and `tag` kept in scan.json;
# `rm` moving a scan to scan.dir/.trash (nothing deleted), refused while the scan runs.
. "$(dirname "$0")/lib.sh"

"$B/swatch" synth -o "$T/replay" >"$T/synth.log" 2>&1 || { echo "FAIL - swatch synth"; cat "$T/synth.log"; exit 1; }
start_daemon -o scan.solve=true -o solve.threads=2 -o camera.latency_ms=100

check "no scans yet: says so" sh -c "$CTL scans | grep -q '^no scans in $T/scans'"
linen=$($CTL scan --label linen --wait | sed -n 's/^done: //p')
check "a solved scan labelled linen" [ -n "$linen" ]
check "its material has the results page, and show lists it" sh -c "[ -f '$T/scans/$linen/material/index.html' ] && $CTL show $linen | grep -q '^  index.html *$T/scans/$linen/material/index.html'"
# a second scan, cancelled at once: a status to filter on, no material
twill=$($CTL scan --label twill)
# its first frame on disk before the cancel, so that rm below has frames to keep (a cancel
# that wins the race with the first capture leaves none)
wait_for 20 sh -c "ls '$T/scans/$twill/frames' | grep -q ."
$CTL cancel >/dev/null
wait_for 10 state_is idle
check "the second scan ended cancelled" status_is "$twill" cancelled

$CTL scans >"$T/scans.out"
cat "$T/scans.out"
check "scans: a header first" sh -c "head -n 1 '$T/scans.out' | grep -q '^ID  *LABEL  *DATE (UTC)  *TILE MM  *STATUS  *FRAMES\$'"
check "then one row a scan" [ "$(wc -l <"$T/scans.out")" -eq 3 ]
today=$(date -u +%Y-%m-%d)
check "linen's row: label, date, tile W x H mm, done, 7 frames" \
	sh -c "grep '^$linen ' '$T/scans.out' | grep -q ' linen  *$today [0-9][0-9]:[0-9][0-9]  *[0-9.]* x [0-9.]*  *done  *7 frames\$'"
check "twill's row: no tile (-), cancelled" sh -c "grep '^$twill ' '$T/scans.out' | grep -q ' twill  *$today [0-9:]*  *-  *cancelled '"
# the tile column is material.json's tile.size_mm, read back independently
want=$(python3 -c "import json,sys; t=json.load(open(sys.argv[1]))['tile']['size_mm']; print('%.1f x %.1f' % tuple(t))" \
	"$T/scans/$linen/material/material.json")
check "the tile size is material.json's ($want)" sh -c "grep '^$linen ' '$T/scans.out' | grep -q ' $want '"

check "--label lin*: linen alone" sh -c "[ \"\$($CTL scans --label 'lin*' | tail -n +2 | cut -d' ' -f1)\" = '$linen' ]"
check "--label nope: none" sh -c "$CTL scans --label nope | grep -q '^no scans'"
check "--status cancelled: twill alone" sh -c "[ \"\$($CTL scans --status cancelled | tail -n +2 | cut -d' ' -f1)\" = '$twill' ]"
check "--since today: both" [ "$($CTL scans --since "$today" | tail -n +2 | wc -l)" -eq 2 ]
check "--since 1h: both" [ "$($CTL scans --since 1h | tail -n +2 | wc -l)" -eq 2 ]
check "--since a year ahead: none" sh -c "$CTL scans --since $(( $(date -u +%Y) + 1 )) | grep -q '^no scans'"
$CTL scans --since yesterday >/dev/null 2>"$T/since.err"
check "--since yesterday: refused (exit 1), naming the value" sh -c "[ $? -eq 1 ] && grep -q \"bad_argument: scans: since 'yesterday' is not a UTC time\" '$T/since.err'"
check "--status bogus: refused, naming it" sh -c "$CTL scans --status bogus 2>&1 | grep -q \"status 'bogus' is none of\""
$CTL --json scans --status done >"$T/scans.json"
check "--json: the reply as it is, with tile_mm" python3 -c "
import json, sys
r = json.load(open(sys.argv[1]))
s = r['scans']
assert r['ok'] and len(s) == 1 and s[0]['scan'] == sys.argv[2] and s[0]['label'] == 'linen', s
t = json.load(open(sys.argv[3]))['tile']['size_mm']
assert all(abs(a - b) < 1e-6 for a, b in zip(s[0]['tile_mm'], t)) and s[0]['frames'] == 7, s" "$T/scans.json" "$linen" "$T/scans/$linen/material/material.json"

# note and tags, kept in scan.json
check "note: kept" sh -c "$CTL note $linen 'pilot batch, left edge frayed' | grep -q 'note kept'"
check "scan.json has the note" python3 -c "
import json, sys; assert json.load(open(sys.argv[1]))['note'] == 'pilot batch, left edge frayed'" "$T/scans/$linen/scan.json"
check "show prints it" sh -c "$CTL show $linen | grep -qx 'note: pilot batch, left edge frayed'"
check "tag: added" sh -c "$CTL tag $linen client-a | grep -qx '$linen: tags: client-a'"
check "tag again: kept once, a second added" sh -c "$CTL tag $linen client-a >/dev/null && $CTL tag $linen linen-2026 | grep -qx '$linen: tags: client-a linen-2026'"
check "scan.json has both tags" python3 -c "
import json, sys; assert json.load(open(sys.argv[1]))['tags'] == ['client-a', 'linen-2026']" "$T/scans/$linen/scan.json"
check "scans --tag client-a: linen alone" sh -c "[ \"\$($CTL scans --tag client-a | tail -n +2 | cut -d' ' -f1)\" = '$linen' ]"
check "tag --remove" sh -c "$CTL tag $linen client-a --remove | grep -qx '$linen: tags: linen-2026'"
check "a bad tag: refused, naming it" sh -c "$CTL tag $linen 'a b' 2>&1 | grep -q \"tag 'a b' refused\""
check "note of no such scan: not_found" sh -c "$CTL note 2026-01-01T00-00-00-x hi 2>&1 | grep -q '^swatchctl: not_found: '"
check "note with one argument: usage, exit 2" sh -c "$CTL note $linen 2>/dev/null; [ \$? -eq 2 ]"
check "the material is still the solved one (scan.json rewritten, keys kept)" sh -c "grep -q '\"material\": \"material\"' '$T/scans/$linen/scan.json' && grep -q '\"status\": \"done\"' '$T/scans/$linen/scan.json'"
check "note '': removed" sh -c "$CTL note $linen '' | grep -q 'note removed' && ! grep -q '\"note\"' '$T/scans/$linen/scan.json'"

# rm: refused while the scan runs; moved to the trash, never deleted
running=$($CTL scan --label running)
check "rm of the running scan: busy" sh -c "$CTL rm $running 2>&1 | grep -q '^swatchctl: busy: scan $running is '"
check "note of the running scan: busy" sh -c "$CTL note $running x 2>&1 | grep -q '^swatchctl: busy: '"
check "the running scan ends (its solve done)" wait_for 120 state_is idle
check "rm: moved, the reply says where" sh -c "$CTL rm $twill | grep -qx '$twill moved to $T/scans/.trash/$twill'"
check "the folder is in the trash, whole" sh -c "[ -f '$T/scans/.trash/$twill/scan.json' ] && [ ! -e '$T/scans/$twill' ] && [ \$(ls '$T/scans/.trash/$twill/frames' | wc -l) -ge 1 ]"
check "scans no longer lists it" sh -c "! $CTL scans | grep -q '$twill'"
check "show: not_found" sh -c "$CTL show $twill 2>&1 | grep -q not_found"
check "rm ../x: refused as not a scan id" sh -c "$CTL rm ../x 2>&1 | grep -q \"bad_argument: rm: '../x' is not a scan id\""
check "rm .trash: refused" sh -c "$CTL rm .trash 2>&1 | grep -q 'bad_argument'"
# an id removed twice (the folder made again) keeps both in the trash
mkdir -p "$T/scans/$twill" && cp "$T/scans/.trash/$twill/scan.json" "$T/scans/$twill/"
check "the same id again: kept beside the first" sh -c "$CTL rm $twill | grep -qx '$twill moved to $T/scans/.trash/$twill.2' && [ -f '$T/scans/.trash/$twill/scan.json' ]"
check "the daemon still serves" sh -c "$CTL status | grep -q '^state: '"

# --help and completion for the new commands
for cmd in scans note tag rm; do
	check "$cmd --help" sh -c "$CTL $cmd --help | grep -q '^usage: swatchctl .* $cmd'"
	if command -v bash >/dev/null; then
		want=$($CTL $cmd --help | awk '/^  -/ { sub(/^  /, ""); sub(/  .*/, ""); n = split($0, o, ", ");
			for (i = 1; i <= n; i++) { split(o[i], w, " "); print w[1] } }' | sort | tr '\n' ' ')
		got=$(bash -c '. "$1"; COMP_WORDS=(swatchctl "$2" -); COMP_CWORD=2; _swatchctl; printf "%s\n" "${COMPREPLY[@]}"' \
			sh "$S/completion/swatchctl.bash" "$cmd" | sort | tr '\n' ' ')
		check "completion of '$cmd -': $want" [ "$got" = "$want" ]
	fi
done
stop_daemon
finish
