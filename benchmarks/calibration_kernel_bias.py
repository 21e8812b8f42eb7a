"""Kernel-width bias on A (docs/calibration.md): noise-free synthetic tables of an annular and a
shear-gravity case (mu_s 0.31, b 0.9, A 0.55) smoothed with w = 0.5, 1, 2 d; A by both methods
(the direct one before and after its kernel-bias correction) with the local law at its true
values, and the time of a 10-case joint inverse fit.

    python benchmarks/calibration_kernel_bias.py
"""

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from test_calibration_nonlocal import ANNULAR, GRAVITY, TRUE, tables  # noqa: E402

from continuum.field_profiles import read_field_profile  # noqa: E402
from continuum.xi_direct import extract  # noqa: E402
from continuum.xi_inverse import fit_inverse  # noqa: E402

PARAMS = {"mu_s": TRUE["mu_s"], "b": TRUE["b"]}

with tempfile.TemporaryDirectory() as folder:
    print("w/d   direct A uncorrected (bias)   corrected (bias)   inverse A (bias)")
    for width in (0.5, 1.0, 2.0):
        profiles = [read_field_profile(p) for p in tables(Path(folder) / str(width), None,
                                                          cases=(ANNULAR, GRAVITY), width=width)]
        direct, _ = extract(profiles, "linear", PARAMS)
        inverse = fit_inverse(profiles, "linear", PARAMS)
        a_u, a_d, a_i = direct["A"]["value_uncorrected"], direct["A"]["value"], inverse["value"]
        print(f"{width:<5} {a_u:.4f} ({a_u / TRUE['A'] - 1:+.3f})               "
              f"{a_d:.4f} ({a_d / TRUE['A'] - 1:+.4f})    {a_i:.4f} ({a_i / TRUE['A'] - 1:+.3f})")
    cases = []
    for k in range(5):
        cases.append({**ANNULAR, "name": f"annular{k}",
                      "loading": {"pressure": 1.0, "wall_omega": 0.01 * (k + 1)}})
        cases.append({**GRAVITY, "name": f"gravity{k}",
                      "loading": {"pressure": 1.0, "gravity": 0.1, "wall_velocity": 0.5 + k}})
    profiles = [read_field_profile(p) for p in tables(Path(folder) / "ten",
                                                      np.random.default_rng(0), cases=cases)]
    start = time.process_time()
    fit = fit_inverse(profiles, "linear", PARAMS)
    print(f"10-case joint inverse fit: A = {fit['value']:.4f} +- {fit['error']:.4f}, "
          f"{fit['evaluations']} case solves, {time.process_time() - start:.1f} s CPU")
