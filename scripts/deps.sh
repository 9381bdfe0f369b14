#!/bin/sh
# deps.sh: install every Debian package that swatch's build, tests and benchmarks need.
# Idempotent and non-interactive; quick when everything is already there. Needs root (or sudo)
# only when something is missing.
set -e
PKGS="build-essential pkg-config clang llvm libclang-rt-14-dev
libgphoto2-dev libgpiod-dev libusb-1.0-0-dev libraw-dev libjansson-dev libinih-dev
libsystemd-dev libcmocka-dev zlib1g-dev libopenexr-dev libjpeg62-turbo-dev
libopencv-core-dev libopencv-imgproc-dev libopencv-imgcodecs-dev
python3 python3-numpy systemd man-db groff-base socat valgrind"
# djpeg: tests/tools/accuracy.py reads the rendered scenes' JPEG frames with it, and the bench
# times it beside swatch's decoder; dcraw_emu (libraw-bin): the bench's RAW reference
PKGS="$PKGS libjpeg-turbo-progs libraw-bin"

missing=""
# Node.js and npm (for glTF-Validator) come from Debian unless the machine already has them.
command -v npm >/dev/null 2>&1 || PKGS="$PKGS nodejs npm"
# Chromium: the results page (material/index.html) is loaded headless by test_results_page.
PKGS="$PKGS chromium"
for p in $PKGS; do
	dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "ok installed" || missing="$missing $p"
done
if [ -n "$missing" ]; then
	echo "deps: installing:$missing"
	SUDO=""
	[ "$(id -u)" -eq 0 ] || SUDO="sudo"
	$SUDO env DEBIAN_FRONTEND=noninteractive apt-get update -qq
	$SUDO env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $missing
fi
# Khronos glTF-Validator, for checking exported materials (npm, into tools/node_modules). The
# npm package is a library with no command line: tests/gltf/validate.mjs drives it. Its
# versions are all 2.0.0-dev.*, so the version is pinned exactly.
GLTF_VALIDATOR_VERSION=2.0.0-dev.3.10
if command -v npm >/dev/null &&
	! grep -qs "\"version\": \"$GLTF_VALIDATOR_VERSION\"" tools/node_modules/gltf-validator/package.json; then
	echo "deps: installing gltf-validator $GLTF_VALIDATOR_VERSION (npm)"
	mkdir -p tools
	(cd tools && npm install --silent --no-audit --no-fund --prefix . "gltf-validator@$GLTF_VALIDATOR_VERSION" >/dev/null) ||
		echo "deps: warning: gltf-validator could not be installed; glTF validation will be skipped" >&2
fi
echo "deps: all present"
