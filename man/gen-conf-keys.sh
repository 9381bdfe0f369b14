#!/bin/sh
# gen-conf-keys.sh [--check] [CC]: rebuilds the KEYS section of man/swatchd.conf.5 (between the
# "BEGIN KEYS" and "END KEYS" comment lines) from src/base/config_keys.c. With --check it
# changes nothing and fails, showing the difference, when the page is out of step.
set -eu
SRC=$(cd "$(dirname "$0")/.." && pwd)
CHECK=no
[ "${1:-}" = --check ] && { CHECK=yes; shift; }
CC=${1:-${CC:-cc}}
PAGE=$SRC/man/swatchd.conf.5
TMP=$(mktemp -d "${TMPDIR:-/tmp}/gen-conf-keys.XXXXXX")
trap 'rm -rf "$TMP"' EXIT

# shellcheck disable=SC2046
$CC -std=gnu11 -Wall -Wextra -Werror -I"$SRC/src" $(pkg-config --cflags jansson 2>/dev/null) \
	-o "$TMP/gen" "$SRC/man/gen-conf-keys.c" "$SRC/src/base/config_keys.c"
"$TMP/gen" >"$TMP/keys"
grep -q '^\.\\" BEGIN KEYS' "$PAGE" && grep -q '^\.\\" END KEYS' "$PAGE" ||
	{ echo "gen-conf-keys: $PAGE has no BEGIN KEYS / END KEYS lines" >&2; exit 1; }
awk -v keys="$TMP/keys" '
	/^\.\\" BEGIN KEYS/ { print; while ((getline l < keys) > 0) print l; skip = 1; next }
	/^\.\\" END KEYS/ { skip = 0 }
	!skip { print }
' "$PAGE" >"$TMP/page"
if [ $CHECK = yes ]; then
	if ! cmp -s "$PAGE" "$TMP/page"; then
		echo "gen-conf-keys: man/swatchd.conf.5 is out of step with src/base/config_keys.c;" \
			"run sh man/gen-conf-keys.sh" >&2
		diff -u "$PAGE" "$TMP/page" >&2 || true
		exit 1
	fi
else
	cat "$TMP/page" >"$PAGE"
fi
