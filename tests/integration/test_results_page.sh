#!/bin/sh
# The results page (material/index.html) in headless Chromium: written by the solve, written
# again by `swatch check` with each light's figure; self-contained (every src a data: URI, a
# Content-Security-Policy forbidding the network: a blocked load would be a console error);
# it loads with no console error, the WebGL viewer's canvas is not blank and changes when
# the light is dragged (the page reads its own pixels back and writes the figures into
# #selftest, which --dump-dom shows); on a twill with its tile and a perforated burlap
# (RGBA base colour); the map images the solve makes from its maps in memory the same as
# those `swatch check` makes from the files, within one 8-bit code. Writes a screenshot of
# each page into $SWATCH_BUILD/tests/ for a person to look at. Skips without chromium.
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
"$B" synth -o "$T/plain" --weave plain --size 1000x700 >/dev/null || { echo "FAIL - synth plain"; exit 1; }
"$B" solve "$T/twill" -q || { echo "FAIL - solve"; exit 1; }
"$B" solve "$T/burlap" -q || { echo "FAIL - solve burlap"; exit 1; }
"$B" solve "$T/plain" -q --no-tile || { echo "FAIL - solve plain"; exit 1; }
P=$T/twill/material/index.html
check "the solve wrote material/index.html" [ -f "$P" ]
# The solve makes the page's map images from the maps it holds; `swatch check` writes the page
# again from the files. The solve's images come from the files' own codes (the export's row
# encoder, mapio_png_row), so each map's image is the same, sample for sample, but where the
# area average's sums, taken in another order than OpenCV's resize of the decoded file, round
# across an 8-bit code: one code apart, on at most 1 sample in 10000 (before the shared
# encoder, up to 4% of them, 255/4095 allowed). At the maps' size (twill, burlap's alpha) and
# shrunk (plain: 1000 px maps shown at 480, the viewer's textures from the frame).
for m in twill burlap plain; do
	cp "$T/$m/material/index.html" "$T/$m.solve.html"
	"$B" check "$T/$m" >"$T/$m.check.out" 2>&1 || { echo "FAIL - check $m"; cat "$T/$m.check.out"; exit 1; }
	check "$m: the solve's page shows the maps as the files do" python3 - "$T/$m.solve.html" "$T/$m/material/index.html" <<'PY'
import base64, re, struct, sys, zlib
def png(b):
    i, idat = 8, b''
    while i < len(b):
        n, t = struct.unpack('>I4s', b[i:i + 8])
        d = b[i + 8:i + 8 + n]
        i += 12 + n
        if t == b'IHDR':
            w, h, bd, ct = struct.unpack('>IIBB', d[:10])
        elif t == b'IDAT':
            idat += d
    bpp = {0: 1, 2: 3, 4: 2, 6: 4}[ct] * bd // 8
    raw, stride, out, prev = zlib.decompress(idat), w * bpp, [], bytearray(w * bpp)
    for y in range(h):
        f, r = raw[y * (stride + 1)], raw[y * (stride + 1) + 1:(y + 1) * (stride + 1)]
        cur = bytearray(stride)
        for x in range(stride):
            a = cur[x - bpp] if x >= bpp else 0
            c = prev[x - bpp] if x >= bpp else 0
            u = prev[x]
            if f == 0: p = 0
            elif f == 1: p = a
            elif f == 2: p = u
            elif f == 3: p = (a + u) // 2
            else:
                pa, pb, pc = abs(u - c), abs(a - c), abs(a + u - 2 * c)
                p = a if pa <= pb and pa <= pc else (u if pb <= pc else c)
            cur[x] = (r[x] + p) & 255
        out.append(bytes(cur))
        prev = cur
    return (w, h, bpp), b''.join(out)
def maps(path):
    s = open(path).read()
    return {k: png(base64.b64decode(v)) for k, v in
            re.findall(r'id="(map-[a-z]+|tex-[a-z]+)" alt="[^"]*" src="data:image/png;base64,([^"]+)"', s)}
a, b = maps(sys.argv[1]), maps(sys.argv[2])
assert a.keys() == b.keys() and 'map-albedo' in a and 'map-normal' in a and 'map-height' in a, (a.keys(), b.keys())
for k in a:
    (sa, da), (sb, db) = a[k], b[k]
    assert sa == sb, (k, sa, sb)
    diff = [abs(x - y) for x, y in zip(da, db) if x != y]
    assert not diff or max(diff) <= 1, (k, max(diff))
    assert len(diff) <= len(da) * 1e-4, (k, len(diff), len(da))
    print('  %s: %dx%d, %d of %d samples one code apart' % (k, sa[0], sa[1], len(diff), len(da)))
PY
done
check "material.json lists it" sh -c "tr -d ' \n' <'$T/twill/material/material.json' | grep -q '\"page\":\"index.html\"'"
check "before a check: the page says how to make one" grep -q 'id="check-none"' "$T/twill.solve.html"
check "swatch check writes the page again, says so" grep -qx "results page: $T/twill/material/index.html" "$T/twill.check.out"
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
