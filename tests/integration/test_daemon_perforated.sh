#!/bin/sh
# Perforated fabric with an operator: the scan waits for the black backdrop (continue from
# swatchctl), then for the white one (the mock button); the backdrop frames are shot with
# every light on; the button starts a scan when idle.
. "$(dirname "$0")/lib.sh"

make_replay --perforated
start_daemon -o button.backend=mock -o button.fifo="$T/button"
($CTL scan --perforated --label burlap --wait >"$T/wait.out" 2>&1; echo $? >"$T/wait.rc") &
check "the scan waits for the operator" wait_for 5 state_is waiting
check "status shows the prompt" sh -c "$CTL status | grep -q 'waiting: put the black backdrop'"
check "lights are off while waiting" [ "$(tail -n 1 "$T/trace")" = "lights 0" ]
check "continue resumes it" $CTL continue
check "it waits again for the white backdrop" wait_for 5 sh -c "$CTL status | grep -q 'waiting: put the white backdrop'"
printf x >"$T/button"
check "the button resumes it" wait_for 5 sh -c "[ -s '$T/wait.rc' ]"
check "scan --wait exits 0" [ "$(cat "$T/wait.rc")" = 0 ]
check "scan --wait showed both prompts" [ "$(grep -c '^waiting:' "$T/wait.out")" -eq 2 ]
id=$(sed -n 's/^done: //p' "$T/wait.out")
check "scan.json says done" status_is "$id" done
check "9 frames: dark, 6 lights, 2 backdrops" [ "$(grep -c '"role"' "$T/scans/$id/scan.json")" -eq 9 ]
check "backdrop frames on disk" sh -c "[ -f '$T/scans/$id/frames/backdrop-black.png' ] && [ -f '$T/scans/$id/frames/backdrop-white.png' ]"
check "scan.json: perforated" grep -q '"perforated": true' "$T/scans/$id/scan.json"
check "the trace: right lights for every frame, all off at the end" trace_ok "$T/trace" 63
check "the trace: backdrop black then white" sh -c "grep '^capture backdrop' '$T/trace' | tr '\n' ' ' | grep -q 'capture backdrop black capture backdrop white'"

n=$($CTL scans | wc -l)
sleep 0.1 # past the button's 50 ms debounce: a press sooner after the last one is a bounce
printf x >"$T/button"
check "the button starts a scan when idle" wait_for 5 sh -c "[ \$($CTL scans | wc -l) -gt $n ]"
check "which completes" wait_for 10 sh -c "$CTL status | grep -q '^state: idle' && $CTL scans | tail -n 1 | grep -q done"
check "all lights off" trace_ok "$T/trace"
stop_daemon
check "exit 0" [ $? -eq 0 ]
finish
