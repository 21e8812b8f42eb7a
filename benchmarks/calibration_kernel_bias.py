"""Kernel-width bias on A (docs/calibration.md): noise-free synthetic tables of an annular and a
shear-gravity case (mu_s 0.31, b 0.9, A 0.55) smoothed with w = 0.5, 1, 2 d; A by both methods
(the direct one before and after its kernel-bias correction; no noisy replicas: these tables
have none of the noise their errors declare) with the local law at its true values; the
noise's bias of the direct A over 20 seeds of noisy tables at w = 0.5 d (kernel correction
alone against kernel + noise correction, xi_direct.noise_bias) and the time of one extraction;
the time of a 10-case joint inverse fit.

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
from continuum.xi_direct import DirectOptions, extract  # noqa: E402
from continuum.xi_inverse import fit_inverse  # noqa: E402

PARAMS = {"mu_s": TRUE["mu_s"], "b": TRUE["b"]}

with tempfile.TemporaryDirectory() as folder:
    print("w/d   direct A uncorrected (bias)   corrected (bias)   inverse A (bias)")
    for width in (0.5, 1.0, 2.0):
        profiles = [read_field_profile(p) for p in tables(Path(folder) / str(width), None,
                                                          cases=(ANNULAR, GRAVITY), width=width)]
        direct, _ = extract(profiles, "linear", PARAMS, opts=DirectOptions(noise_replicas=0))
        inverse = fit_inverse(profiles, "linear", PARAMS)
        a_u, a_d, a_i = direct["A"]["value_uncorrected"], direct["A"]["value"], inverse["value"]
        print(f"{width:<5} {a_u:.4f} ({a_u / TRUE['A'] - 1:+.3f})               "
              f"{a_d:.4f} ({a_d / TRUE['A'] - 1:+.4f})    {a_i:.4f} ({a_i / TRUE['A'] - 1:+.3f})")
    kernel_only, both, errors, seconds = [], [], [], []
    for seed in range(20):
        profiles = [read_field_profile(p) for p in tables(
            Path(folder) / f"noisy{seed}", np.random.default_rng(100 + seed),
            cases=(ANNULAR, GRAVITY))]
        kernel_only.append(extract(profiles, "linear", PARAMS,
                                   opts=DirectOptions(noise_replicas=0))[0]["A"]["value"])
        start = time.process_time()
        direct = extract(profiles, "linear", PARAMS)[0]["A"]
        seconds.append(time.process_time() - start)
        both.append(direct["value"])
        errors.append(direct["error"])
    err = np.mean(errors)
    for label, values in (("kernel correction alone", kernel_only),
                          ("kernel + noise correction", both)):
        print(f"noisy w = 0.5 d, 20 seeds, {label}: mean direct A {np.mean(values):.4f} "
              f"({np.mean(values) / TRUE['A'] - 1:+.4f}, {(np.mean(values) - TRUE['A']) / err:+.2f}"
              f" standard errors), spread {np.std(values, ddof=1) / err:.2f} x the error")
    print(f"one direct extraction with 32 noisy replicas: {np.median(seconds):.2f} s CPU (median)")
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
