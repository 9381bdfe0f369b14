#!/bin/sh
# demo.sh BUILD: a synthetic swatch (twill, plaid, sphere in the corner, perspective camera),
# its lights calibrated from the chrome sphere, solved into a material folder under out/demo/.
set -eu
BUILD=${1:-build}
OUT=${DEMO_OUT:-out/demo}
rm -rf "$OUT"
mkdir -p "$OUT"
"$BUILD/swatch" synth -o "$OUT/scan" --weave twill --plaid --twill-angle 60 --sphere-corner
"$BUILD/swatch" calibrate "$OUT/scan" -o "$OUT/scan/calib.json"
"$BUILD/swatch" solve "$OUT/scan" -o "$OUT/material" --calib "$OUT/scan/calib.json"
echo "demo: scan in $OUT/scan (truth in $OUT/scan/truth), material in $OUT/material:"
ls "$OUT/material"
