#!/bin/sh
# test_gltf.sh: exported materials load in real tools. test_export writes a plain, a
# perforated, an untiled and a shiny material (a measured lobe: KHR_materials_specular,
# _anisotropy and _sheen) and one with a specular weight map (specularTexture); Khronos glTF-Validator (npm gltf-validator, installed by
# `make deps` into tools/node_modules) must report no error in any of them, and must report one
# in a copy that names a missing texture (so the check itself is alive). The MaterialX files
# must be well-formed and name textures that exist. Skips (77) when node or the validator is
# absent, except under CI, where that is a failure.
set -u
ROOT=${SWATCH_SRC:-$(cd "$(dirname "$0")/../.." && pwd)}
BUILD=${SWATCH_BUILD:-$ROOT/build}
TMP=${SWATCH_TMP:-$(mktemp -d)}
missing() {
	if [ -n "${CI:-}" ]; then
		echo "FAIL: $1 (CI must run the glTF check; make deps installs it)"
		exit 1
	fi
	echo "skip: $1 (make deps installs it)"
	exit 77
}
command -v node >/dev/null 2>&1 || missing "node is not installed"
[ -f "$ROOT/tools/node_modules/gltf-validator/package.json" ] || missing "gltf-validator is not installed in tools/node_modules"
[ -x "$BUILD/tests/test_export" ] || { echo "FAIL: $BUILD/tests/test_export is not built"; exit 1; }

OUT="$TMP/gltf"
rm -rf "$OUT"
SWATCH_KEEP_DIR="$OUT" "$BUILD/tests/test_export" >"$TMP/gltf-export.log" 2>&1 || {
	cat "$TMP/gltf-export.log"; echo "FAIL: test_export"; exit 1; }
V="$ROOT/tests/gltf/validate.mjs"
node "$V" "$OUT/plain/material.gltf" "$OUT/perforated/material.gltf" "$OUT/no-tile/material.gltf" \
	"$OUT/shiny/material.gltf" "$OUT/shiny-map/material.gltf" || {
	echo "FAIL: glTF-Validator reported errors"; exit 1; }

sed 's|tile/normal.png|tile/no-such-texture.png|' "$OUT/plain/material.gltf" >"$OUT/plain/broken.gltf"
if node "$V" "$OUT/plain/broken.gltf" >"$TMP/gltf-broken.log" 2>&1; then
	cat "$TMP/gltf-broken.log"; echo "FAIL: the validator passed a material whose texture is missing"; exit 1
fi
echo "a material with a missing texture is refused, as it should be:"
grep -m1 "error" "$TMP/gltf-broken.log" | sed 's/^/  /'

command -v python3 >/dev/null 2>&1 || { echo "no python3: MaterialX check skipped"; exit 0; }
for d in plain perforated no-tile shiny shiny-map; do
	python3 - "$OUT/$d/material.mtlx" <<'PY' || exit 1
import os, sys, xml.etree.ElementTree as ET
path = sys.argv[1]
root = ET.parse(path).getroot()
assert root.tag == "materialx", "root is not <materialx>"
assert root.find("standard_surface") is not None, "no standard_surface"
assert root.find("surfacematerial") is not None, "no surfacematerial"
names = set()
for el in root.iter():
    n = el.get("name")
    if el.tag != "input" and el.tag != "output" and n:
        assert n not in names or el.tag == "input", "duplicate node name " + n
        names.add(n)
files = [i.get("value") for i in root.iter("input") if i.get("type") == "filename"]
assert files, "no textures"
for f in files:
    p = os.path.join(os.path.dirname(path), f)
    assert os.path.isfile(p), "missing texture " + f
print("%s: well-formed MaterialX %s, %d textures present" % (path, root.get("version"), len(files)))
PY
done
echo "glTF and MaterialX checks passed"
