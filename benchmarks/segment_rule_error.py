"""Error of the two contact-segment routes of the 1D profiles against exact line integrals.

    python benchmarks/segment_rule_error.py [--seeds 4] [--contacts 20000]

A contact's stress is f_a d_b times the line integral of the kernel along its branch. The
profile deposits a branch whose projection |d_y| is below ``quadrature_dy`` at its two
Gauss-Legendre nodes (point quadrature: error ~ |d_y|^4 psi''''), a longer one through the
kernel's CDF (+-f d / d_y at its ends: the sub-grid's interpolation error, amplified by
1/|d_y|). For branches of one length |d_y| = L (in units of w, within +-10 %, random sign;
random d_x, forces and heights in one frame of grains between two walls), this prints the
error of each route alone: max over the interior bins of |s_contact - exact| / max |exact| for
syy and sxy, the mean over ``--seeds`` frames, at the default sub-grid h = w / 20, and which
route the kernel's ``quadrature_below`` picks. Numbers quoted in docs/coarsegrain.md
("Numerics").
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_coarsegrain as bench  # noqa: E402

from coarsegrain.geometry import profile_geometry  # noqa: E402
from coarsegrain.kernels import make_kernel  # noqa: E402
from coarsegrain.profile import SUBGRID_PER_WIDTH, ProfileAccumulator  # noqa: E402
from coarsegrain.readers import Frame  # noqa: E402

LENGTHS = (0.005, 0.01, 0.02, 0.05, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5)
CONTACT_COLUMNS = "id1 id2 dx dy dz fx fy fz".split()
ROUTES = {"points": 1e9, "CDF": 1e-12}  # quadrature_dy: every segment on one route


def frame(rng, grains, contacts, length, lx=40.0, h=30.0):
    """(atoms, contacts, y of grain 1, d, f): one frame of grains, walls at y = 0 and h."""
    data = bench.make_frame(grains, rng, lx, h)
    box = np.array([[0, lx], [-1, h + 1], [-0.5, 0.5]])
    flowing = np.flatnonzero(data[:, 1] == 1) + 1
    reps = -(-contacts // len(flowing))  # pairs (a, a + r), r = 1 .. reps: each listed once
    i1 = np.tile(flowing, reps)[:contacts]
    i2 = (i1 - 1 + np.repeat(np.arange(1, reps + 1), len(flowing))[:contacts]) % grains + 1
    # |d_y| uniform in [0.9, 1.1] length: lengths commensurate with the sub-grid would hide the
    # CDF route's error (both ends at the same fraction of a node spacing: it cancels)
    dy = length * rng.uniform(0.9, 1.1, contacts) * rng.choice([-1.0, 1.0], contacts)
    d = np.column_stack([rng.normal(0, 1, contacts), dy])
    f = rng.normal(0, 1, (contacts, 2))
    c = np.column_stack([i1, i2, d, np.zeros(contacts), f, np.zeros(contacts)])
    return (Frame(0, "atoms", box, "pp ff pp", list(bench.COLS), data, "synthetic"),
            Frame(0, "local", box, "pp ff pp", CONTACT_COLUMNS, c, "synthetic"),
            data[i1 - 1, 5], d, f, lx, h)


def route_errors(kernel, length, seeds, grains, contacts):
    """{route: (syy error, sxy error)}, each the mean over the seeds."""
    out = {r: np.zeros(2) for r in ROUTES}
    for seed in range(seeds):
        atoms, cons, y1, d, f, lx, h = frame(np.random.default_rng(seed), grains, contacts,
                                             length * kernel.width)
        bins = np.linspace(3.0, h - 3.0, 241)
        seg = kernel.segment(bins[:, None], (y1 - d[:, 1])[None, :], y1[None, :])
        for route, dy in ROUTES.items():
            acc = ProfileAccumulator(profile_geometry("plane_shear"), kernel, 2, grid_lo=0.0,
                                     grid_hi=h, quadrature_dy=dy)
            acc.add(atoms, cons)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                mean = acc.fields(bins)[0]
            for i, (a, b) in enumerate(((1, 1), (0, 1))):
                exact = seg @ (f[:, a] * d[:, b]) / lx
                key = f"s{'xy'[a]}{'xy'[b]}_contact"
                out[route][i] += np.abs(mean[key] - exact).max() / np.abs(exact).max() / seeds
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--grains", type=int, default=4000)
    ap.add_argument("--contacts", type=int, default=20000)
    ap.add_argument("--kernels", nargs="+", default=["gaussian", "lucy"])
    args = ap.parse_args()
    if args.seeds < 1 or args.contacts < 1 or args.grains < 100:
        ap.error("--seeds and --contacts must be >= 1, --grains >= 100")
    print(f"sub-grid h = w / {SUBGRID_PER_WIDTH}; error = max |s - exact| / max |exact| over the "
          f"interior bins, mean of {args.seeds} frames of {args.contacts} contacts")
    for name in args.kernels:
        kernel = make_kernel(name, 1.0)
        print(f"\n{name} w = 1 (default: points below |d_y| = {kernel.quadrature_below:g} w)")
        print(f"{'|d_y| / w':>10s} {'points syy':>11s} {'points sxy':>11s} {'CDF syy':>9s} "
              f"{'CDF sxy':>9s}  default")
        for length in LENGTHS:
            e = route_errors(kernel, length, args.seeds, args.grains, args.contacts)
            pick = "points" if length < kernel.quadrature_below else "CDF"
            print(f"{length:10.3g} {e['points'][0]:11.2e} {e['points'][1]:11.2e} "
                  f"{e['CDF'][0]:9.2e} {e['CDF'][1]:9.2e}  {pick}")


if __name__ == "__main__":
    main()
