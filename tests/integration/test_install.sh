#!/bin/sh
# test_install.sh: `make install` into a DESTDIR leaves the expected tree (PREFIX=/usr and
# /usr/local); the units pass `systemd-analyze verify --root`; the service's exposure from
# `systemd-analyze security --offline=true` is 4.0 or lower; sysusers and tmpfiles snippets
# apply to an empty root; every man page renders without a warning and swatchd.conf(5) lists
# exactly the keys of the schema. Skips (77) only when systemd-analyze is not installed.
set -u
: "${SWATCH_BUILD:?}" "${SWATCH_SRC:?}" "${SWATCH_TMP:?}"
T=$SWATCH_TMP/install
rm -rf "$T" && mkdir -p "$T"
failures=0
fail() { echo "FAIL: $*"; failures=$((failures + 1)); }
ok() { echo "ok: $*"; }

# --- install into DESTDIR with PREFIX=/usr
D=$T/dest
if ! sh "$SWATCH_SRC/scripts/install.sh" "$D" /usr "$SWATCH_BUILD" >"$T/install.log" 2>&1; then
	cat "$T/install.log"
	fail "install.sh $D /usr $SWATCH_BUILD"
	echo "$failures failure(s)"
	exit 1
fi
cat "$T/install.log"

# The expected tree: what this source tree has to install, with modes.
{
	echo "755 usr/sbin/swatchd"
	echo "755 usr/bin/swatchctl"
	echo "755 usr/bin/swatch"
	grep -q 'swatch-lights-off:' "$SWATCH_SRC/Makefile" && echo "755 usr/sbin/swatch-lights-off"
	echo "644 usr/lib/systemd/system/swatchd.service"
	echo "644 usr/lib/systemd/system/swatchd.socket"
	echo "644 usr/lib/sysusers.d/swatchd.conf"
	echo "644 usr/lib/tmpfiles.d/swatchd.conf"
	[ -f "$SWATCH_SRC/systemd/99-swatch.rules" ] && echo "644 usr/lib/udev/rules.d/99-swatch.rules"
	[ -f "$SWATCH_SRC/config/swatchd.conf" ] && echo "644 etc/swatchd/swatchd.conf"
	for f in "$SWATCH_SRC"/config/rigs/*.conf; do
		[ -f "$f" ] && echo "644 etc/swatchd/rigs/${f##*/}"
	done
	echo "644 usr/share/man/man1/swatch.1"
	echo "644 usr/share/man/man1/swatchctl.1"
	echo "644 usr/share/man/man5/swatchd.conf.5"
	echo "644 usr/share/man/man8/swatchd.8"
	echo "644 usr/share/bash-completion/completions/swatchctl"
} | sort -k2 >"$T/expected"
(cd "$D" && find . -type f -printf '%m %P\n' | sort -k2) >"$T/actual"
if diff -u "$T/expected" "$T/actual"; then
	ok "DESTDIR tree ($(wc -l <"$T/expected") files, modes as expected)"
else
	fail "DESTDIR tree differs from the expected one (- expected, + installed)"
fi
# With PREFIX=/usr the units are installed as written (without swatch-lights-off in the tree,
# only its ExecStopPost line is commented out), and every program they run is installed.
for u in swatchd.service swatchd.socket; do
	if [ -f "$D/usr/sbin/swatch-lights-off" ]; then
		cmp -s "$SWATCH_SRC/systemd/$u" "$D/usr/lib/systemd/system/$u" || fail "$u changed on install"
	else
		sed 's|^#ExecStopPost=|ExecStopPost=|' "$D/usr/lib/systemd/system/$u" |
			cmp -s "$SWATCH_SRC/systemd/$u" - || fail "$u changed on install"
	fi
done
for p in $(sed -n 's/^Exec[A-Za-z]*=[-@:+!]*\(\/[^ ]*\).*/\1/p' "$D"/usr/lib/systemd/system/swatchd.*); do
	if [ -x "$D$p" ]; then ok "the units run $p: installed"; else fail "the units run $p: not installed"; fi
done

# --- PREFIX=/usr/local: config under PREFIX/etc, units naming the installed paths
L=$T/dest-local
if sh "$SWATCH_SRC/scripts/install.sh" "$L" /usr/local "$SWATCH_BUILD" >"$T/install-local.log" 2>&1; then
	svc=$L/usr/local/lib/systemd/system/swatchd.service
	if grep -q '^ExecStart=/usr/local/sbin/swatchd -c /usr/local/etc/swatchd/swatchd.conf ' "$svc" &&
		! grep -E '^Exec' "$svc" | grep -v /usr/local/ | grep -q . &&
		[ -x "$L/usr/local/sbin/swatchd" ] && [ -f "$L/usr/local/share/man/man8/swatchd.8" ] &&
		[ ! -e "$L/etc" ] && [ ! -e "$L/usr/lib" ] &&
		{ [ ! -f "$SWATCH_SRC/config/swatchd.conf" ] || [ -f "$L/usr/local/etc/swatchd/swatchd.conf" ]; }; then
		ok "PREFIX=/usr/local: everything under /usr/local, config in /usr/local/etc, units rewritten"
	else
		grep -E '^Exec' "$svc"
		(cd "$L" && find . -type f | sort)
		fail "PREFIX=/usr/local install"
	fi
else
	cat "$T/install-local.log"
	fail "install.sh with PREFIX=/usr/local"
fi

# --- no DESTDIR (onto the running system; here a PREFIX in the scratch folder): a second
# install keeps an edited config and puts the shipped one next to it as .new
if [ -f "$SWATCH_SRC/config/swatchd.conf" ]; then
	P=$T/live/usr/local
	conf=$P/etc/swatchd/swatchd.conf
	if sh "$SWATCH_SRC/scripts/install.sh" "" "$P" "$SWATCH_BUILD" >"$T/live1.log" 2>&1 &&
		echo "# edited by the site" >>"$conf" &&
		sh "$SWATCH_SRC/scripts/install.sh" "" "$P" "$SWATCH_BUILD" >"$T/live2.log" 2>&1 &&
		grep -q '^# edited by the site' "$conf" && cmp -s "$SWATCH_SRC/config/swatchd.conf" "$conf.new"; then
		ok "reinstall without DESTDIR keeps an edited swatchd.conf ($(grep -m1 kept "$T/live2.log"))"
	else
		cat "$T/live1.log" "$T/live2.log"
		fail "reinstall without DESTDIR and an edited config"
	fi
fi

# --- a program missing from BUILD is an error
mkdir -p "$T/empty-build"
if sh "$SWATCH_SRC/scripts/install.sh" "$T/dest-bad" /usr "$T/empty-build" >"$T/install-bad.log" 2>&1; then
	fail "install.sh succeeded with no programs in BUILD"
elif grep -q 'swatchd is missing' "$T/install-bad.log"; then
	ok "install.sh refuses a BUILD without the programs: $(head -n1 "$T/install-bad.log")"
else
	cat "$T/install-bad.log"
	fail "install.sh failed without naming the missing program"
fi

# --- man pages: render without warnings; the key list is the schema's
for m in "$D"/usr/share/man/man*/*; do
	name=${m##*/}
	MANWIDTH=80 man -l --warnings=w "$m" >"$T/$name.txt" 2>"$T/$name.err"
	rc=$?
	groff -man -ww -z "$m" 2>>"$T/$name.err"
	if [ $rc -eq 0 ] && [ ! -s "$T/$name.err" ] && [ -s "$T/$name.txt" ]; then
		ok "man -l $name renders ($(wc -l <"$T/$name.txt") lines, no warnings)"
	else
		cat "$T/$name.err"
		fail "man -l $name (exit $rc)"
	fi
done
if sh "$SWATCH_SRC/man/gen-conf-keys.sh" --check >"$T/keys.log" 2>&1; then
	ok "swatchd.conf(5) lists the schema's keys (src/base/config_keys.c)"
else
	cat "$T/keys.log"
	fail "swatchd.conf(5) is out of step with the schema"
fi

# --- bash completion: loads, completes commands and their options
if command -v bash >/dev/null; then
	got=$(bash -c '. "$1"; COMP_WORDS=(swatchctl sc); COMP_CWORD=1; _swatchctl; echo "${COMPREPLY[*]}";
		COMP_WORDS=(swatchctl -s x scan --); COMP_CWORD=4; _swatchctl; echo "${COMPREPLY[*]}"' \
		sh "$D/usr/share/bash-completion/completions/swatchctl" 2>&1)
	if [ "$got" = "$(printf 'scan scans\n--label --perforated --wait --help')" ]; then
		ok "bash completion: 'swatchctl sc' and 'swatchctl -s x scan --' complete"
	else
		echo "$got"
		fail "bash completion"
	fi
fi

# --- sysusers and tmpfiles applied to an empty root
if command -v systemd-sysusers >/dev/null && command -v systemd-tmpfiles >/dev/null; then
	R=$T/root-users
	mkdir -p "$R/etc" "$R/usr/lib"
	cp -a "$D/usr/lib/sysusers.d" "$D/usr/lib/tmpfiles.d" "$R/usr/lib/"
	if systemd-sysusers --root="$R" >"$T/sysusers.log" 2>&1 &&
		grep -q '^swatch:x:[0-9]*:[0-9]*:.*:/var/lib/swatchd:' "$R/etc/passwd" &&
		grep -q '^swatch:' "$R/etc/group" && grep -q '^plugdev:' "$R/etc/group" &&
		grep -q '^gpio:' "$R/etc/group"; then
		ok "sysusers: $(tr '\n' ' ' <"$T/sysusers.log")"
	else
		cat "$T/sysusers.log"
		fail "systemd-sysusers --root"
	fi
	uid=$(sed -n 's/^swatch:x:\([0-9]*\):.*/\1/p' "$R/etc/passwd")
	if systemd-tmpfiles --root="$R" --create >"$T/tmpfiles.log" 2>&1 &&
		[ "$(stat -c '%u %a' "$R/run/swatchd")" = "$uid 750" ] &&
		[ "$(stat -c '%u %a' "$R/var/lib/swatchd/scans")" = "$uid 750" ]; then
		ok "tmpfiles: /run/swatchd and /var/lib/swatchd/scans owned by swatch, mode 750"
	else
		cat "$T/tmpfiles.log"
		fail "systemd-tmpfiles --root --create"
	fi
else
	echo "note: systemd-sysusers/systemd-tmpfiles not found: snippets not applied"
fi

# --- systemd-analyze: verify and security
if ! command -v systemd-analyze >/dev/null; then
	echo "skip: systemd-analyze is not installed (Debian package systemd; make deps installs it)"
	[ $failures -eq 0 ] || { echo "$failures failure(s)"; exit 1; }
	exit 77
fi
systemd-analyze --version | head -n1

# Our units alone in the DESTDIR (the host's targets are not there: dependencies unchecked);
# MANPATH lets verify find the Documentation= pages that were installed with them.
if MANPATH=$D/usr/share/man systemd-analyze verify --root="$D" --recursive-errors=no \
	swatchd.service swatchd.socket >"$T/verify.log" 2>&1 && [ ! -s "$T/verify.log" ]; then
	ok "systemd-analyze verify --root=DESTDIR swatchd.service swatchd.socket: clean"
else
	cat "$T/verify.log"
	fail "systemd-analyze verify --root=DESTDIR"
fi
# And with the host's units under the DESTDIR copy: every dependency resolves too.
V=$T/root-verify
mkdir -p "$V/usr/lib/systemd/system"
cp -a /usr/lib/systemd/system/. "$V/usr/lib/systemd/system/" 2>/dev/null
cp -a "$D/." "$V/"
if MANPATH=$V/usr/share/man systemd-analyze verify --root="$V" \
	swatchd.service swatchd.socket >"$T/verify-full.log" 2>&1 && [ ! -s "$T/verify-full.log" ]; then
	ok "systemd-analyze verify --root (DESTDIR + host units, recursive): clean"
else
	cat "$T/verify-full.log"
	fail "systemd-analyze verify --root with the host's units"
fi
# The /usr/local variant verifies too.
if MANPATH=$L/usr/local/share/man systemd-analyze verify --root="$L" --recursive-errors=no \
	swatchd.service swatchd.socket >"$T/verify-local.log" 2>&1 && [ ! -s "$T/verify-local.log" ]; then
	ok "systemd-analyze verify --root (PREFIX=/usr/local): clean"
else
	cat "$T/verify-local.log"
	fail "systemd-analyze verify --root (PREFIX=/usr/local)"
fi

systemd-analyze security --no-pager --offline=true --root="$D" swatchd.service >"$T/security.log" 2>&1
rc=$?
score=$(sed -n 's/.*Overall exposure level for swatchd\.service: *\([0-9][0-9]*\.[0-9]\).*/\1/p' "$T/security.log")
if [ -z "$score" ]; then
	cat "$T/security.log"
	fail "systemd-analyze security printed no exposure level (exit $rc)"
else
	grep '✗' "$T/security.log" | sed 's/  */ /g; s/^/    /'
	if awk -v s="$score" 'BEGIN { exit !(s <= 4.0) }'; then
		ok "systemd-analyze security --offline=true: exposure $score (at most 4.0)"
	else
		cat "$T/security.log"
		fail "exposure $score is above 4.0"
	fi
fi

if [ $failures -ne 0 ]; then
	echo "$failures failure(s)"
	exit 1
fi
echo "all install checks passed"
