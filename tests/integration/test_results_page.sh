#!/bin/sh
# The results page (material/index.html) in headless Chromium: written by the solve, written
# again by `swatch check` with each light's figure; self-contained (every src a data: URI, a
# Content-Security-Policy forbidding the network: a blocked load would be a console error);
# it loads with no console error, the WebGL viewer's canvas is not blank and changes when
# the light is dragged (the page reads its own pixels back and writes the figures into
# #selftest, which --dump-dom shows); on a twill with its tile and a perforated burlap
# (RGBA base colour). Writes a screenshot of each page into $SWATCH_BUILD/tests/ for a
# person to look at. Skips without chromium.
set -u
B="$SWATCH_BUILD/swatch"
T="$SWATCH_TMP/results-page"
SHOTS="$SWATCH_BUILD/tests"
rm -rf "$T"
mkdir -p "$T" "$SHOTS"
CHROMIUM=$(command -v chromium || command -v chromium-browser || true)
if [ -z "$CHROMIUM" ]; then
	echo "SKIP: chromium is not installed (scripts/deps.sh installs it)"
	exit 77
fi
fails=0
ok() { echo "ok - $*"; }
bad() { echo "FAIL - $*"; fails=$((fails + 1)); }
check() { d=$1; shift; if "$@"; then ok "$d"; else bad "$d"; fi; }
# chrome OUT ERR ARGS...: headless Chromium, its own profile, nothing from the network
chrome() {
	out=$1 err=$2
	shift 2
	timeout 120 "$CHROMIUM" --headless --no-sandbox --disable-gpu --enable-unsafe-swiftshader --disable-quic \
		--no-first-run --disable-background-networking --disable-component-update --disable-sync \
		--user-data-dir="$(mktemp -d "$T/profile.XXXXXX")" --enable-logging=stderr --v=0 \
		--virtual-time-budget=8000 "$@" >"$out" 2>"$err"
}

"$B" synth -o "$T/twill" --weave twill --size 384x256 >/dev/null || { echo "FAIL - synth"; exit 1; }
"$B" synth -o "$T/burlap" --weave burlap --size 384x256 >/dev/null || { echo "FAIL - synth burlap"; exit 1; }
"$B" solve "$T/twill" -q || { echo "FAIL - solve"; exit 1; }
"$B" solve "$T/burlap" -q || { echo "FAIL - solve burlap"; exit 1; }
P=$T/twill/material/index.html
check "the solve wrote material/index.html" [ -f "$P" ]
check "material.json lists it" sh -c "tr -d ' \n' <'$T/twill/material/material.json' | grep -q '\"page\":\"index.html\"'"
check "before a check: the page says how to make one" grep -q 'id="check-none"' "$P"
"$B" check "$T/twill" >"$T/check.out" 2>&1
check "swatch check writes the page again, says so" grep -qx "results page: $T/twill/material/index.html" "$T/check.out"
check "now with the check's figure for each of the 6 lights" sh -c "[ \$(grep -o '<tr[^>]*><td>[0-9]*</td><td>[0-9.]* dB</td>' '$P' | wc -l) -eq 6 ]"
# each light's PSNR on the page is check.json's
check "the figures are check.json's" python3 - "$P" "$T/twill/check/check.json" <<'PY'
import json, re, sys
page = open(sys.argv[1]).read()
rows = re.findall(r'<td>(\d+)</td><td>([0-9.]+) dB</td>', page)
c = json.load(open(sys.argv[2]))
assert len(rows) == len(c["lights"])
for (k, psnr), l in zip(rows, c["lights"]):
    assert int(k) == l["index"] and abs(float(psnr) - l["psnr"]) < 0.006, (k, psnr, l)
PY

for m in twill burlap; do
	P=$T/$m/material/index.html
	# self-contained: no src, href or url() but data: URIs, the network forbidden
	check "$m: every image a data: URI" sh -c "! grep -o 'src=\"[^\"]*' '$P' | grep -v '^src=\"data:image/png;base64,' | grep -q . && ! grep -q 'href=' '$P' && ! grep -o 'url([^)]*' '$P' | grep -v '^url(data:' | grep -q ."
	check "$m: the network forbidden (CSP)" grep -q "Content-Security-Policy\" content=\"default-src 'none'; img-src data:" "$P"
	for sec in figures maps preview tile viewer check; do
		check "$m: the $sec section" grep -q "<section id=\"$sec\">" "$P"
	done
	check "$m: the tile shown 3 x 3" sh -c "grep -o 'id=\"tile3\" style=\"[^\"]*' '$P' | sed 's/.*background-size:\([0-9]*\)px \([0-9]*\)px;width:\([0-9]*\)px;height:\([0-9]*\)px/\1 \2 \3 \4/' | awk '{ exit !(\$3 == 3 * \$1 && \$4 == 3 * \$2 && \$1 > 0) }'"
	chrome "$T/$m.dom" "$T/$m.err" --dump-dom "file://$P"
	sed -n 's/.*<pre id="selftest">\([^<]*\)<.*/\1/p' "$T/$m.dom" >"$T/$m.selftest"
	echo "  $m selftest: $(cat "$T/$m.selftest")"
	check "$m: the page ran its check" [ -s "$T/$m.selftest" ]
	check "$m: WebGL, not blank, changed when the light was dragged, no error" python3 - "$T/$m.selftest" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
assert s["webgl"] is True, s
assert s["errors"] == [], s["errors"]
# not blank: lit, and with the weave's contrast (a flat or black canvas has std ~0)
assert s["before"]["mean"] > 20 and s["before"]["std"] > 3, s
# dragged to a grazing light at the lower left: the image changes by more than noise
assert s["changed"] > 5, s
assert s["light"][0] < 0 and s["light"][1] < 0, s
PY
	# the console: nothing from the page (the GL driver's own performance notes aside)
	grep 'CONSOLE' "$T/$m.err" | grep -v 'GL Driver Message' >"$T/$m.console"
	check "$m: no console message" sh -c "! [ -s '$T/$m.console' ] || { cat '$T/$m.console'; false; }"
	check "$m: no uncaught error" sh -c "! grep -q 'Uncaught' '$T/$m.err'"
	chrome "$T/$m.shot.out" "$T/$m.shot.err" --hide-scrollbars --window-size=1280,2600 \
		--screenshot="$SHOTS/results-page-$m.png" "file://$P"
	check "$m: a screenshot for a person: $SHOTS/results-page-$m.png" sh -c "[ -s '$SHOTS/results-page-$m.png' ] && head -c 8 '$SHOTS/results-page-$m.png' | od -An -c | grep -q 'P   N   G'"
done
check "burlap: the viewer shows the RGBA base colour (alpha over a checker)" sh -c "grep -q 'basecolor' '$T/burlap/material/material.gltf'"
[ $fails -eq 0 ] || { echo "$fails check(s) failed"; exit 1; }
rm -rf "$T"
echo "all checks passed (screenshots: $SHOTS/results-page-twill.png, $SHOTS/results-page-burlap.png)"
