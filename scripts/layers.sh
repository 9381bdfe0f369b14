#!/bin/sh
# layers.sh [ROOT]: checks that no #include in src/ runs against the parts' order
# (docs/ARCHITECTURE.md, "Parts and their order"). A file in src/PART/ may include its own
# part and the parts before it; parts on one line are peers and include none of each other.
# daemon/ and client/ may include any part of src/, never each other. Prints each include
# against the order as FILE:LINE: PART includes LATER (RANK > RANK) and exits 1 if any.
set -eu
ROOT=${1:-$(cd "$(dirname "$0")/.." && pwd)}
cd "$ROOT"
ORDER='base
img
math
scan
maps
solve render rig synth
pipeline
capture
protocol'

# Every part of src/ must be in the order: a new folder is a decision, made here.
rank_of() {
	printf '%s\n' "$ORDER" | awk -v p="$1" '{ for (i = 1; i <= NF; i++) if ($i == p) { print NR; exit } }'
}
bad=0
for d in src/*/; do
	p=$(basename "$d")
	if [ -z "$(rank_of "$p")" ]; then
		echo "src/$p/: a part that is not in scripts/layers.sh's order"
		bad=1
	fi
done

files=$(find src daemon client -name '*.c' -o -name '*.h' -o -name '*.cpp' | sort)
out=$(printf '%s\n' "$ORDER" | awk '
	NR == FNR { for (i = 1; i <= NF; i++) rank[$i] = NR; next }
	FNR == 1 {
		n = split(FILENAME, parts, "/")
		top = parts[1]; part = (top == "src") ? parts[2] : top
	}
	/^[ \t]*#[ \t]*include[ \t]*"/ {
		inc = $0
		sub(/^[^"]*"/, "", inc); sub(/".*$/, "", inc)
		if (inc !~ /\//) next                       # a header beside the file
		q = inc; sub(/\/.*$/, "", q)
		if (q == ".." || q == part) next            # outside src/ (firmware-proto), or own part
		if (part == "daemon" || part == "client") {
			if (q == "daemon" || q == "client")
				printf "%s:%d: %s includes %s (daemon/ and client/ are apart)\n", FILENAME, FNR, part, inc
			else if (!(q in rank))
				printf "%s:%d: %s includes %s, not a part of src/\n", FILENAME, FNR, part, inc
			next
		}
		if (!(q in rank)) {
			printf "%s:%d: %s includes %s, not a part of src/\n", FILENAME, FNR, part, inc
			next
		}
		if (rank[q] >= rank[part])
			printf "%s:%d: %s includes %s (%s is at %d in the order, %s at %d)\n", FILENAME, FNR, part, inc, q, rank[q], part, rank[part]
	}' - $files)
if [ -n "$out" ]; then
	printf '%s\n' "$out"
	bad=1
fi
exit $bad
