#!/bin/sh
# install.sh DESTDIR PREFIX BUILD: `make install`. Copies the programs from BUILD and the
# service files, config, man pages and completion from this source tree under DESTDIR.
#
#   PREFIX/bin             swatchctl, swatch
#   PREFIX/sbin            swatchd, swatch-lights-off
#   SYSCONFDIR/swatchd     swatchd.conf, rigs/*.conf
#   PREFIX/lib/systemd/system  swatchd.service, swatchd.socket
#   PREFIX/lib/sysusers.d  swatchd.conf      PREFIX/lib/tmpfiles.d  swatchd.conf
#   PREFIX/lib/udev/rules.d 99-swatch.rules  PREFIX/share/man/man{1,5,8}
#   PREFIX/share/bash-completion/completions/swatchctl
#
# SYSCONFDIR is /etc when PREFIX is /usr, else PREFIX/etc (so /usr/local/etc for the default
# prefix); the units are rewritten to name the installed paths. State stays in /var/lib/swatchd
# and the socket in /run/swatchd whatever the prefix (systemd's StateDirectory= and
# RuntimeDirectory=).
#
# A program the tree builds that is missing from BUILD is an error (run `make` first); a data
# file this tree does not have (yet) is skipped with a note. Installing onto the running
# system (no DESTDIR) never overwrites an edited config: the new one goes next to it as .new.
set -eu

if [ $# -ne 3 ]; then
	echo "usage: install.sh DESTDIR PREFIX BUILD   (DESTDIR may be empty)" >&2
	exit 2
fi
DESTDIR=$1
PREFIX=${2%/}
BUILD=$3
SRC=$(cd "$(dirname "$0")/.." && pwd)

[ -n "$PREFIX" ] || { echo "install.sh: PREFIX is empty" >&2; exit 2; }
case $PREFIX in
/*) ;;
*) echo "install.sh: PREFIX must be an absolute path, not '$PREFIX'" >&2; exit 2 ;;
esac
if [ "$PREFIX" = /usr ]; then
	SYSCONFDIR=/etc
else
	SYSCONFDIR=$PREFIX/etc
fi
BINDIR=$PREFIX/bin
SBINDIR=$PREFIX/sbin
UNITDIR=$PREFIX/lib/systemd/system
SYSUSERSDIR=$PREFIX/lib/sysusers.d
TMPFILESDIR=$PREFIX/lib/tmpfiles.d
UDEVRULESDIR=$PREFIX/lib/udev/rules.d
MANDIR=$PREFIX/share/man
COMPLETIONSDIR=$PREFIX/share/bash-completion/completions

D=$DESTDIR
note() { echo "install: $*"; }
die() { echo "install.sh: $*" >&2; exit 1; }

# A program from BUILD; missing is fatal.
prog() { # NAME DIR
	[ -x "$BUILD/$1" ] || die "$BUILD/$1 is missing or not executable (run make first)"
	install -D -m 0755 "$BUILD/$1" "$D$2/$1"
}

# A data file from the tree, if the tree has it.
data() { # SRCFILE DESTFILE [MODE]
	if [ ! -f "$SRC/$1" ]; then
		note "skipping $1 (not in this tree)"
		return 0
	fi
	install -D -m "${3:-0644}" "$SRC/$1" "$D$2"
}

# A config file: never replaces an edited one on the live system.
conf() { # SRCFILE DESTFILE
	if [ ! -f "$SRC/$1" ]; then
		note "skipping $1 (not in this tree)"
		return 0
	fi
	if [ -z "$DESTDIR" ] && [ -f "$2" ] && ! cmp -s "$SRC/$1" "$2"; then
		install -m 0644 "$SRC/$1" "$2.new"
		note "kept your $2; the shipped one is $2.new"
		return 0
	fi
	install -D -m 0644 "$SRC/$1" "$D$2"
}

# --- programs
prog swatchd "$SBINDIR"
prog swatchctl "$BINDIR"
prog swatch "$BINDIR"
# swatch-lights-off is needed when this tree builds it; an older tree has no ExecStopPost helper
LIGHTS_OFF=yes
if grep -q 'swatch-lights-off:' "$SRC/Makefile"; then
	prog swatch-lights-off "$SBINDIR"
else
	LIGHTS_OFF=no
	note "this tree does not build swatch-lights-off: swatchd.service gets no ExecStopPost"
fi

# --- config
conf config/swatchd.conf "$SYSCONFDIR/swatchd/swatchd.conf"
if [ -d "$SRC/config/rigs" ]; then
	for f in "$SRC"/config/rigs/*.conf; do
		[ -f "$f" ] || continue
		conf "config/rigs/${f##*/}" "$SYSCONFDIR/swatchd/rigs/${f##*/}"
	done
else
	note "skipping config/rigs (not in this tree)"
fi

# --- systemd units, with the installed paths
install -d -m 0755 "$D$UNITDIR"
for u in swatchd.service swatchd.socket; do
	[ -f "$SRC/systemd/$u" ] || die "systemd/$u is missing from $SRC"
	sed -e "s|/usr/sbin/swatch|$SBINDIR/swatch|g" \
	    -e "s|/etc/swatchd/|$SYSCONFDIR/swatchd/|g" "$SRC/systemd/$u" >"$D$UNITDIR/$u.tmp"
	if [ $LIGHTS_OFF = no ]; then
		sed -i -e 's|^ExecStopPost=.*swatch-lights-off|#&|' "$D$UNITDIR/$u.tmp"
	fi
	chmod 0644 "$D$UNITDIR/$u.tmp"
	mv "$D$UNITDIR/$u.tmp" "$D$UNITDIR/$u"
done
data systemd/swatchd.sysusers "$SYSUSERSDIR/swatchd.conf"
data systemd/swatchd.tmpfiles "$TMPFILESDIR/swatchd.conf"
data systemd/99-swatch.rules "$UDEVRULESDIR/99-swatch.rules"

# --- man pages and completion
found=no
for m in "$SRC"/man/*.[1-8]; do
	[ -f "$m" ] || continue
	found=yes
	name=${m##*/}
	data "man/$name" "$MANDIR/man${name##*.}/$name"
done
[ $found = yes ] || note "skipping man pages (none in this tree)"
data completion/swatchctl.bash "$COMPLETIONSDIR/swatchctl"

if [ -z "$DESTDIR" ]; then
	cat <<EOT
install: done. To set the service up on this machine:
  systemd-sysusers $SYSUSERSDIR/swatchd.conf
  systemd-tmpfiles --create $TMPFILESDIR/swatchd.conf
  udevadm control --reload && udevadm trigger
  systemctl daemon-reload && systemctl enable --now swatchd.socket swatchd.service
  usermod -aG swatch OPERATOR     # who may use swatchctl
EOT
else
	note "installed under $DESTDIR (PREFIX=$PREFIX, SYSCONFDIR=$SYSCONFDIR)"
fi
