#!/bin/sh
# swatch export MATERIAL -o NAME.glb | NAME.zip: a solved material (synth twill, and a
# perforated burlap with its RGBA basecolor) packed into one binary glTF that the Khronos
# glTF-Validator passes with every texture embedded, byte for byte the folder's; and a zip
# (read back by Python's zipfile, CRCs checked) holding material.gltf, material.mtlx,
# material.json and every texture they name, the extracted glTF validator clean. Bad input:
# a folder without material.gltf, a missing texture, a reference leaving the folder, a name
# that is neither .glb nor .zip.
set -u
B="$SWATCH_BUILD/swatch"
S="$SWATCH_SRC"
T="$SWATCH_TMP/cli-export"
rm -rf "$T"
fails=0
ok() { echo "ok - $*"; }
bad() { echo "FAIL - $*"; fails=$((fails + 1)); }
check() { d=$1; shift; if "$@"; then ok "$d"; else bad "$d"; fi; }
validator=0
if command -v node >/dev/null && [ -d "$S/tools/node_modules/gltf-validator" ]; then
	validator=1
else
	echo "note: node or tools/node_modules/gltf-validator absent: the validator checks are skipped"
fi

"$B" synth -o "$T/twill" --weave twill --size 384x256 >/dev/null || { echo "FAIL - synth"; exit 1; }
"$B" synth -o "$T/burlap" --weave burlap --size 384x256 >/dev/null || { echo "FAIL - synth burlap"; exit 1; }
"$B" solve "$T/twill" --no-preview -q || { echo "FAIL - solve"; exit 1; }
"$B" solve "$T/burlap" --no-preview -q || { echo "FAIL - solve burlap"; exit 1; }

for m in twill burlap; do
	M=$T/$m/material
	check "$m: export .glb: exit 0" "$B" export "$M" -o "$T/$m.glb" -q
	check "$m: export .zip: exit 0" "$B" export "$M" -o "$T/$m.zip" -q
	if [ $validator = 1 ]; then
		check "$m.glb: validator clean" sh -c "node '$S/tests/gltf/validate.mjs' '$T/$m.glb' | tee /dev/stderr | grep -q ': 0 errors, 0 warnings'"
	fi
	# the GLB read back by hand: one buffer without a uri, images in bufferViews holding the
	# folder's files byte for byte, no external reference left
	check "$m.glb: every texture embedded, the folder's bytes" python3 - "$T/$m.glb" "$M" <<'PY'
import json, struct, sys, os
data = open(sys.argv[1], "rb").read()
magic, ver, length = struct.unpack_from("<4sII", data, 0)
assert magic == b"glTF" and ver == 2 and length == len(data) and length % 4 == 0, (magic, ver, length)
jl, jt = struct.unpack_from("<I4s", data, 12)
assert jt == b"JSON" and jl % 4 == 0
g = json.loads(data[20:20 + jl])
bl, bt = struct.unpack_from("<I4s", data, 20 + jl)
assert bt == b"BIN\0"
bin_ = data[28 + jl:28 + jl + bl]
assert len(g["buffers"]) == 1 and "uri" not in g["buffers"][0] and g["buffers"][0]["byteLength"] == bl
src = json.load(open(os.path.join(sys.argv[2], "material.gltf")))
assert len(g["images"]) == len(src["images"]) >= 2
for im, orig in zip(g["images"], src["images"]):
    assert "uri" not in im and im["mimeType"] == "image/png", im
    v = g["bufferViews"][im["bufferView"]]
    got = bin_[v.get("byteOffset", 0):v.get("byteOffset", 0) + v["byteLength"]]
    want = open(os.path.join(sys.argv[2], orig["uri"]), "rb").read()
    assert got == want, orig["uri"]
assert "uri" not in json.dumps(g), "an external reference is left"
PY
	rm -rf "$T/$m.x"
	check "$m.zip: CRCs right, the glTF, MaterialX, material.json and their textures, the folder's bytes" python3 - "$T/$m.zip" "$M" "$T/$m.x" <<'PY'
import json, re, sys, os, zipfile
z = zipfile.ZipFile(sys.argv[1])
assert z.testzip() is None
names = set(z.namelist())
for n in ("material.gltf", "material.mtlx", "material.json"):
    assert n in names, n
g = json.load(z.open("material.gltf"))
refs = {im["uri"] for im in g["images"]}
refs |= set(re.findall(r'type="filename" value="([^"]+)"', z.read("material.mtlx").decode()))
assert refs and refs <= names, (refs, names)
for n in names:
    assert z.read(n) == open(os.path.join(sys.argv[2], n), "rb").read(), n
assert any(i.compress_type == zipfile.ZIP_DEFLATED for i in z.infolist())
z.extractall(sys.argv[3])
PY
	if [ $validator = 1 ]; then
		check "$m.zip: the extracted glTF validator clean" sh -c "node '$S/tests/gltf/validate.mjs' '$T/$m.x/material.gltf' | grep -q ': 0 errors, 0 warnings'"
	fi
done
check "burlap: its RGBA basecolor is what the GLB embeds" python3 -c "
import json, sys; g = json.load(open(sys.argv[1])); assert any(i['uri'].endswith('basecolor.png') for i in g['images'])" "$T/burlap/material/material.gltf"
check "--level 0: stored members" sh -c "'$B' export '$T/twill/material' -o '$T/s.zip' --level 0 -q && python3 -c \"
import zipfile, sys; z = zipfile.ZipFile(sys.argv[1]); assert z.testzip() is None and all(i.compress_type == 0 for i in z.infolist())\" '$T/s.zip'"

# bad input: named, exit 1 (2 for usage), no partial file
"$B" export "$T/twill" -o "$T/bad.glb" 2>"$T/e1"
check "a scan folder (no material.gltf): exit 1, says so" sh -c "[ $? -eq 1 ] && grep -q 'no material.gltf: not a material folder' '$T/e1' && [ ! -e '$T/bad.glb' ]"
cp -r "$T/twill/material" "$T/broken"
rm "$T/broken/tile/normal.png"
"$B" export "$T/broken" -o "$T/bad.glb" 2>"$T/e2"
check "a missing texture (glb): named" sh -c "[ $? -eq 1 ] && grep -q 'tile/normal.png' '$T/e2' && [ ! -e '$T/bad.glb' ]"
"$B" export "$T/broken" -o "$T/bad.zip" 2>"$T/e3"
check "a missing texture (zip): named, no archive left" sh -c "[ $? -eq 1 ] && grep -q 'names tile/normal.png, which is missing' '$T/e3' && [ ! -e '$T/bad.zip' ]"
cp -r "$T/twill/material" "$T/escape"
sed -i 's#"tile/albedo.png"#"../../etc/passwd"#' "$T/escape/material.gltf"
"$B" export "$T/escape" -o "$T/bad.glb" 2>"$T/e4"
check "a reference leaving the folder: refused, named" sh -c "[ $? -eq 1 ] && grep -q \"reference '../../etc/passwd' is not a file inside the material folder\" '$T/e4'"
"$B" export "$T/twill/material" -o "$T/x.tar" 2>"$T/e5"
check "-o x.tar: usage, exit 2, says what names work" sh -c "[ $? -eq 2 ] && grep -q 'must end in .glb or .zip' '$T/e5'"
printf '{"asset": 1' >"$T/escape/material.gltf"
"$B" export "$T/escape" -o "$T/bad.glb" 2>"$T/e6"
check "a material.gltf that is not JSON: exit 1, named" sh -c "[ $? -eq 1 ] && grep -q 'material.gltf' '$T/e6'"
check "export --help" sh -c "'$B' export --help | grep -q 'NAME.glb'"
[ $fails -eq 0 ] || { echo "$fails check(s) failed"; exit 1; }
rm -rf "$T"
echo "all checks passed"
