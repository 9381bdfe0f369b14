#!/usr/bin/python3
# numpy_lstsq.py STACK N W H LIGHTS: the usual numpy photometric stereo on the bench's stack,
# as a baseline for solve_bench: luminance of every pixel under each light, one
# np.linalg.lstsq of the N x 3 light matrix against all pixels at once, then normalise.
# STACK is raw uint16, planar [light][channel][row][col] (what solve_bench dumps); LIGHTS is
# "x,y,z;x,y,z;...". Prints "numpy_seconds S" (the solve only: the file is read and
# converted to float32 before the clock starts) and "numpy_version V".
# Run it with Debian's /usr/bin/python3 (python3-numpy): a pyenv python3 may lack numpy.
import sys
import time

import numpy as np


def main():
    if len(sys.argv) != 6:
        sys.stderr.write("usage: numpy_lstsq.py STACK N W H LIGHTS\n")
        return 2
    path, n, w, h = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
    A = np.array([[float(v) for v in l.split(",")] for l in sys.argv[5].split(";")])
    assert A.shape == (n, 3)
    p = w * h
    raw = np.memmap(path, dtype=np.uint16, mode="r", shape=(n, 3, p))
    # decoded linear floats in memory, as the solver has them after loading
    stack = raw.astype(np.float32) / np.float32(65535.0)
    del raw
    t0 = time.perf_counter()
    lum = (np.float32(0.2126) * stack[:, 0] + np.float32(0.7152) * stack[:, 1]
           + np.float32(0.0722) * stack[:, 2])                      # (n, P)
    x, _, _, _ = np.linalg.lstsq(A, lum, rcond=None)               # (3, P)
    albedo = np.linalg.norm(x, axis=0)                             # (P,)
    normal = x / np.maximum(albedo, 1e-12)                         # (3, P)
    t1 = time.perf_counter()
    # keep the results alive until the clock stopped; a tiny checksum shows they were made
    print("numpy_seconds %.6f" % (t1 - t0))
    print("numpy_version %s" % np.__version__)
    print("numpy_check %.6f %.6f" % (float(normal[2].mean()), float(albedo.mean())))
    return 0


if __name__ == "__main__":
    sys.exit(main())
