#!/bin/sh
# test_docs_standalone.sh: the repository's docs stand alone. No file of the tree refers to a
# design page outside it, nor to the folder beside the clone that holds the real captures,
# except the test code that reads those captures (tests/: run.sh, valgrind.sh, lib/ and the
# unit tests that open its data/); every page under docs/ that a file names exists; README.md
# lists every page of docs/ and names the license, and LICENSE is the Apache License 2.0.
set -u
: "${SWATCH_SRC:?}"
cd "$SWATCH_SRC" || exit 1
fails=0
bad() { echo "FAIL: $*"; fails=$((fails + 1)); }

# The tree's files: what git tracks, else (an exported tree) every file but builds and tools.
if git rev-parse --is-inside-work-tree >/dev/null 2>&1; then
	files=$(git ls-files)
else
	files=$(find . -type f ! -path './build*' ! -path './.git/*' ! -path './tools/*' \
		! -path './firmware-proto/build*' | sed 's,^\./,,')
fi
# Text files only (corpora and seeds are binary).
list=$SWATCH_TMP/docs-files
for f in $files; do [ -f "$f" ] && echo "$f"; done | xargs grep -Il . >"$list"
[ -s "$list" ] || { echo "FAIL: no files found under $SWATCH_SRC"; exit 1; }
echo "$(wc -l <"$list") text files"

# The two names, built here so that this file does not match itself.
design="DESIGN""\.md"
shared="\.\./""shared"
hits=$(xargs grep -n -e "$design" <"$list")
[ -z "$hits" ] || bad "files refer to a design page outside the repository:
$hits"
hits=$(xargs grep -n -e "$shared" <"$list" | grep -v -e '^tests/')
[ -z "$hits" ] || bad "files outside tests/ refer to the folder beside the clone:
$hits"
# In tests/, only where the real captures are read (data/uw-psm) or their folder is found.
hits=$(xargs grep -n -e "$shared" <"$list" | grep -e '^tests/' |
	grep -v -e 'data/uw-psm' -e 'SWATCH_SHARED' -e 'shared = ' -e 'shared ? shared' -e 'real uw-psm captures')
[ -z "$hits" ] || bad "test files refer to the folder beside the clone for something else than its captures:
$hits"

# Every page under docs/ named anywhere exists.
for d in $(xargs grep -oh -e 'docs/[A-Za-z0-9_-]*\.md' <"$list" | sort -u); do
	[ -f "$d" ] || bad "$d is named but does not exist: $(xargs grep -l -e "$d" <"$list" | tr '\n' ' ')"
done
# README.md lists every page of docs/.
for d in docs/*.md; do
	grep -q "($d)" README.md || bad "README.md's docs list does not link $d"
done

# The license.
[ -f LICENSE ] || bad "no LICENSE file"
if [ -f LICENSE ]; then
	head -n 3 LICENSE | grep -q 'Apache License' && grep -q 'Version 2.0, January 2004' LICENSE &&
		grep -q 'END OF TERMS AND CONDITIONS' LICENSE &&
		grep -q 'APPENDIX: How to apply the Apache License to your work' LICENSE ||
		bad "LICENSE is not the Apache License 2.0 text"
	[ "$(grep -c '^ *[0-9]\. [A-Z][a-zA-Z ]*\.' LICENSE)" -ge 9 ] || bad "LICENSE lacks some of its 9 sections"
fi
grep -q 'Apache License 2.0' README.md && grep -q '(LICENSE)' README.md || bad "README.md does not name the license and link LICENSE"

[ $fails -eq 0 ] || exit 1
echo "ok: no outside design page, the captures' folder only where tests read it, every named doc exists, LICENSE"
exit 0
