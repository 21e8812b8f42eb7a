"""Discretisation error of the profile sub-grid, in standard errors of the fields.

    python benchmarks/subgrid_error.py [--frames 40] [--kernel gaussian] [--per 40 20 10]

The benchmark's synthetic plane shear (bench_coarsegrain.make_frame: 5000 disks at random
heights, v_x = y / H plus noise, ~10^4 random contacts per frame) is coarse-grained with the
sub-grid spacing h = w / per for each ``--per`` and for the reference h = w / 80. Printed per
field: max over the interior bins of |f(h) - f(w/80)| / SE(f), and for gamma_dot and v the rms
z-score against the exact rate 1/H and velocity y/H of the flow (what the sub-grid adds to the
error the standard errors already hold). Numbers quoted in docs/coarsegrain.md ("Numerics").
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_coarsegrain as bench  # noqa: E402

import coarsegrain.profile as profile  # noqa: E402
from coarsegrain.geometry import profile_geometry  # noqa: E402
from coarsegrain.kernels import KERNELS, make_kernel  # noqa: E402
from coarsegrain.readers import Frame  # noqa: E402

FIELDS = ["rho", "phi", "v", "gamma_dot", "dv", "sxx", "syy", "sxy", "syx"]
CONTACT_COLUMNS = "id1 id2 dx dy dz fx fy fz".split()


def frames(n: int, count: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    lx = np.sqrt(n / 0.8)
    h = n / 0.8 / lx
    box = np.array([[0, lx], [-1, h + 1], [-0.5, 0.5]])
    out = []
    for s in range(count):
        data = bench.make_frame(n, rng, lx, h)
        i1 = np.tile(np.arange(1, n + 1), 2)
        i2 = (i1 - 1 + np.repeat([1, 2], n)) % n + 1
        c = np.column_stack([i1, i2, rng.normal(0, 0.7, (2 * n, 2)), np.zeros(2 * n),
                             rng.normal(0, 1, (2 * n, 2)), np.zeros(2 * n)])
        out.append((Frame(s, "atoms", box, "pp ff pp", list(bench.COLS), data, "synthetic"),
                    Frame(s, "local", box, "pp ff pp", CONTACT_COLUMNS, c, "synthetic")))
    return out, h


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=40)
    ap.add_argument("--grains", type=int, default=5000)
    ap.add_argument("--kernel", default="gaussian", choices=list(KERNELS))
    ap.add_argument("--per", type=int, nargs="+", default=[40, 20, 10],
                    help="sub-grid nodes per kernel width to compare with 80")
    args = ap.parse_args()
    if any(p < 2 for p in args.per):
        ap.error(f"--per: need at least 2 nodes per width, got {args.per}")
    fr, h = frames(args.grains, args.frames)
    bins = np.linspace(0.25, h - 0.25, int(h / 0.25))
    interior = slice(16, -16)  # more than 3 w from the walls
    geo = profile_geometry("plane_shear")
    res = {}
    warnings.simplefilter("ignore")
    default = profile.SUBGRID_PER_WIDTH
    try:
        for per in [80, *args.per]:
            profile.SUBGRID_PER_WIDTH = per
            acc = profile.ProfileAccumulator(geo, make_kernel(args.kernel, 1.0), 2, grid_lo=0,
                                             grid_hi=h)
            for a, c in fr:
                acc.add(a, c)
            res[per] = acc.fields(bins)
    finally:
        profile.SUBGRID_PER_WIDTH = default
    print(f"{args.kernel} w = 1, {args.grains} disks, {args.frames} frames, H = {h:.1f}; "
          f"default sub-grid h = w/{default}")
    for per, (mean, err, _) in res.items():
        z_rate = (mean["gamma_dot"][interior] - 1 / h) / err["gamma_dot"][interior]
        z_v = (mean["v"][interior] - bins[interior] / h) / err["v"][interior]
        line = (f"h = w/{per:<3d} rms z vs exact: gamma_dot {np.sqrt(np.mean(z_rate**2)):.3f}, "
                f"v {np.sqrt(np.mean(z_v**2)):.3f}")
        if per != 80:
            ref = res[80][0]
            diffs = ", ".join(
                f"{k} {np.max(np.abs(mean[k] - ref[k])[interior] / err[k][interior]):.3f}"
                for k in FIELDS)
            line += f"; max |f - f(w/80)| / SE: {diffs}"
        print(line)


if __name__ == "__main__":
    main()
