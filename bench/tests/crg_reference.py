"""OpenCRG's own reader (the ASAM C API, through pycrg) on surfaces written by OpenCRG's own
writer: a seeded grid written in each of the four data formats, and the elevation the reader
gives at every cross section on two wheel paths.

usage: crg_reference.py OUT_DIR TRACK_M SEED [LENGTH_M, default 300]
writes OUT_DIR/road.<fmt>.crg for LRFI, LDFI, KRBI, KDBI, and OUT_DIR/expected.csv
(u_m,left_m,right_m: the reader's elevation at v = +TRACK_M/2 and -TRACK_M/2)."""

import sys

import numpy as np
import pycrg

out, track, seed = sys.argv[1], float(sys.argv[2]), int(sys.argv[3])
length = float(sys.argv[4]) if len(sys.argv) > 4 else 300.0
rng = np.random.default_rng(seed)
du = 0.05
nu = int(round(length / du))
v = np.linspace(-1.5, 1.5, 13)  # 0.25 m apart: the wheel paths fall between long sections
# A rough road: two random walks along u (ISO 8608's n^-2, class B), one common to the width,
# one tilting it; a little roughness across; the outer long sections empty here and there, as
# measured surfaces are at their edges.
common = np.cumsum(rng.normal(0.0, 7e-4, nu))
tilt = np.cumsum(rng.normal(0.0, 5e-4, nu))
z = common[:, None] + tilt[:, None] * (v[None, :] / 1.5)
z = z + np.cumsum(rng.normal(0.0, 1e-4, (nu, v.size)), axis=1)
z[rng.random(nu) < 0.05, 0] = np.nan
z[rng.random(nu) < 0.05, -1] = np.nan
for fmt in ("LRFI", "LDFI", "KRBI", "KDBI"):
    pycrg.write(f"{out}/road.{fmt}.crg", z, du, v, fmt=fmt, comment=[f"seed {seed}"])
# Every format holds the same grid to its precision; the reference is the double one.
u = np.arange(nu) * du
with pycrg.RoadSurface.open(f"{out}/road.KDBI.crg") as road:
    left = road.uv_to_z_many(u, np.full(nu, track / 2))
    right = road.uv_to_z_many(u, np.full(nu, -track / 2))
with open(f"{out}/expected.csv", "w") as f:
    f.write("u_m,left_m,right_m\n")
    for row in zip(u, left, right):
        f.write("%.6f,%.9f,%.9f\n" % row)
