#!/usr/bin/env python3
"""connect_burst.py: bursts of connections to swatchd's socket from a client whose sockets
have a timeout (socket.settimeout: Python's usual way, which makes the socket non-blocking
underneath, so a connect finding the listen backlog full fails at once with EAGAIN rather
than waiting). Run by test_daemon_backlog.sh.

  connect_burst.py SOCKET N --connect-close
        N connections as fast as they go, each closed at once; prints "connected C failed F"
        and, for the first few failures, why.
  connect_burst.py SOCKET N --hold
        N connections opened while the daemon is stopped (SIGSTOP from the shell: none is
        accepted, all wait in the listen backlog), each sending a status request; prints
        "held C failed F", then waits for a line on stdin (the shell has continued the
        daemon) and reads the reply on each; prints "answered A of C".

Every timeout is stretched SWATCH_TIME_SCALE times (make valgrind: the daemon under memcheck).
"""
import errno
import os
import socket
import sys
import time

SCALE = float(os.environ.get("SWATCH_TIME_SCALE", "1") or 1)


def dial(path, timeout):
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    s.settimeout(timeout)
    try:
        s.connect(path)
    except OSError as e:
        s.close()
        return None, e
    return s, None


def connect_close(path, n):
    failed = []
    for _ in range(n):
        s, e = dial(path, 5.0 * SCALE)
        if s is None:
            failed.append(e)
            continue
        s.close()
    print(f"connected {n - len(failed)} failed {len(failed)}")
    for e in failed[:3]:
        print(f"  connect: {errno.errorcode.get(e.errno, e.errno)}: {e.strerror}")
    return 0 if not failed else 1


def hold(path, n):
    held, failed = [], []
    for i in range(n):
        s, e = dial(path, 20.0 * SCALE)
        if s is None:
            failed.append(e)
            continue
        s.sendall(b'{"id": %d, "cmd": "status"}\n' % (i + 1))
        held.append((i + 1, s))
    print(f"held {len(held)} failed {len(failed)}", flush=True)
    for e in failed[:3]:
        print(f"  connect: {errno.errorcode.get(e.errno, e.errno)}: {e.strerror}", flush=True)
    sys.stdin.readline()  # the daemon runs again
    answered = 0
    deadline = time.monotonic() + 30 * SCALE
    for ident, s in held:
        s.settimeout(max(0.1, deadline - time.monotonic()))
        buf = b""
        try:
            while not buf.endswith(b"\n"):
                chunk = s.recv(4096)
                if not chunk:
                    break
                buf += chunk
        except OSError:
            pass
        if b'"id": %d' % ident in buf or b'"id":%d' % ident in buf:
            answered += 1
        s.close()
    print(f"answered {answered} of {len(held)}")
    return 0 if not failed and answered == len(held) else 1


def main():
    if len(sys.argv) != 4 or sys.argv[3] not in ("--connect-close", "--hold"):
        print("usage: connect_burst.py SOCKET N --connect-close|--hold", file=sys.stderr)
        return 2
    path, n = sys.argv[1], int(sys.argv[2])
    if sys.argv[3] == "--connect-close":
        return connect_close(path, n)
    return hold(path, n)


if __name__ == "__main__":
    sys.exit(main())
