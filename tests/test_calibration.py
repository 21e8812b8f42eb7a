"""Calibration of mu(I) from synthetic homogeneous field tables with a known law plus noise."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from continuum.calibration import CalibrationError, bulk_point, calibrate, mu_of_I, parse_fix

H = 40.0  # gap in grain diameters
Y = np.arange(0.25, H, 0.5)  # bin centres, 80 bins


def write_run(folder: Path, name: str, inertial: float, law: str, params: dict,
              rng: np.random.Generator, *, sigma_mu=0.004, sigma_i=0.0, err_columns=True,
              kernel_width=None, wall_mu=None, with_json=True, drop=()):
    """One plane-shear table whose bulk follows the law; bins within 5 d of a wall get wall_mu."""
    folder.mkdir(parents=True, exist_ok=True)
    n = len(Y)
    noise_mu = rng.normal(0.0, 1.0, n)
    noise_i = rng.normal(0.0, 1.0, n)
    if kernel_width is not None:  # correlate the noise like a Gaussian coarse-graining kernel
        fine = np.arange(-20.0, H + 20.0, 0.05)
        kernel = np.exp(-0.5 * ((Y[:, None] - fine[None, :]) / kernel_width) ** 2)
        kernel /= np.sqrt((kernel**2).sum(axis=1, keepdims=True))
        noise_mu = kernel @ rng.normal(0.0, 1.0, fine.size)
        noise_i = kernel @ rng.normal(0.0, 1.0, fine.size)
    i_true = np.full(n, inertial)
    mu = mu_of_I(law, params, i_true) + sigma_mu * noise_mu
    table = pd.DataFrame({"y": Y, "mu": mu, "I": i_true + sigma_i * noise_i,
                          "v": Y / H, "p": 1.0})
    if err_columns:
        table["mu_err"] = sigma_mu
        table["I_err"] = sigma_i
    if wall_mu is not None:
        near_wall = (Y < 5.0) | (Y > H - 5.0)
        table.loc[near_wall, "mu"] = wall_mu
    table = table.drop(columns=list(drop))
    path = folder / name / "fields.csv"
    path.parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(path, index=False)
    if with_json:
        case = {"name": name, "geometry": "plane_shear", "domain": {"H": H, "L": 20.0},
                "loading": {"pressure": 1.0, "wall_velocity": float(inertial * H)}}
        meta = {"case": case, "geometry_measured": {"H": H}, "units": "reduced"}
        if kernel_width is not None:
            meta["coarse_graining"] = {"kernel": "gaussian", "width": kernel_width, "bins": n}
        path.with_suffix(".json").write_text(json.dumps(meta))
    return path


LINEAR = {"mu_s": 0.38, "b": 0.94}
JOP = {"mu_s": 0.30, "mu_2": 0.60, "I_0": 0.30}
I_RUNS = (0.005, 0.02, 0.05, 0.1, 0.2)


def runs(folder, law, params, rng, inertials=I_RUNS, **kw):
    return [write_run(folder, f"run{k}", i, law, params, rng, **kw)
            for k, i in enumerate(inertials)]


def coverage(tmp_path, law, params, n_seeds=120, **kw):
    """Fraction of seeds in which each fitted parameter is within 1 reported sigma of the truth."""
    inside = {key: 0 for key in params}
    for seed in range(n_seeds):
        rng = np.random.default_rng(seed)
        cal = calibrate(runs(tmp_path / str(seed), law, params, rng, **kw), law=law)
        for key, true in params.items():
            inside[key] += abs(cal[key] - true) < cal[f"{key}_err"]
    return {key: count / n_seeds for key, count in inside.items()}


def test_linear_law_recovered_within_uncertainty(tmp_path):
    rng = np.random.default_rng(1)
    cal = calibrate(runs(tmp_path, "linear", LINEAR, rng), law="linear")
    for key, true in LINEAR.items():
        assert abs(cal[key] - true) < 3 * cal[f"{key}_err"]
    # bins independent, 80 bins, of which 60 in the bulk: the per-run error is sigma / sqrt(60)
    assert cal["points"][0]["mu_err"] == pytest.approx(0.004 / np.sqrt(60), rel=1e-9)
    assert cal["bins"]["run0"]["n"] == 60
    # no I errors: ordinary weighted linear regression, sigma_b = sigma / sqrt(Sxx)
    sxx = np.sum((np.array(I_RUNS) - np.mean(I_RUNS)) ** 2)
    assert cal["b_err"] == pytest.approx(0.004 / np.sqrt(60) / np.sqrt(sxx), rel=1e-6)
    assert "A" not in cal and "A_err" not in cal and "A" in cal["not_fitted"]
    assert cal["dof"] == 3 and cal["law"] == "linear" and cal["cases"] == [
        f"run{k}" for k in range(5)]


def test_linear_uncertainties_have_one_sigma_coverage(tmp_path):
    fractions = coverage(tmp_path, "linear", LINEAR, sigma_i=0.0005)
    for key, fraction in fractions.items():
        assert 0.55 < fraction < 0.82, (key, fraction)


def test_errors_estimated_from_scatter_without_err_columns(tmp_path):
    fractions = coverage(tmp_path, "linear", LINEAR, err_columns=False)
    for key, fraction in fractions.items():
        assert 0.55 < fraction < 0.82, (key, fraction)


def test_kernel_correlated_bins_counted_as_fewer_samples(tmp_path):
    fractions = coverage(tmp_path, "linear", LINEAR, n_seeds=100, kernel_width=1.5)
    for key, fraction in fractions.items():
        assert 0.5 < fraction < 0.85, (key, fraction)


def test_jop_law_recovered(tmp_path):
    rng = np.random.default_rng(3)
    inertials = (0.003, 0.01, 0.03, 0.1, 0.3, 0.6)
    cal = calibrate(runs(tmp_path, "jop", JOP, rng, inertials=inertials, sigma_mu=0.002),
                    law="jop")
    for key, true in JOP.items():
        assert abs(cal[key] - true) < 3 * cal[f"{key}_err"], key
        assert cal[f"{key}_err"] < 0.1 * true
    assert "b" not in cal
    # linear data over a small I range: no saturation, Jop's law is not determined
    linear = runs(tmp_path / "lin", "linear", LINEAR, rng, inertials=(0.01, 0.02, 0.03, 0.05))
    with pytest.raises(CalibrationError, match="law 'jop' is not determined"):
        calibrate(linear, law="jop")


def test_fixed_parameters_are_honoured(tmp_path):
    rng = np.random.default_rng(4)
    paths = runs(tmp_path, "linear", LINEAR, rng)
    cal = calibrate(paths, fixed=parse_fix(["mu_s=0.40", "A=0.7"], "linear"))
    assert cal["mu_s"] == 0.40 and cal["mu_s_err"] == 0.0
    assert cal["A"] == 0.7 and cal["A_err"] == 0.0 and cal["fitted"] == ["b"]
    # the slope compensates the wrong intercept: weighted mean of (mu - 0.40) / I
    assert cal["b"] < LINEAR["b"] - 0.05
    free = calibrate(paths)
    assert free["mu_s"] == pytest.approx(LINEAR["mu_s"], abs=4 * free["mu_s_err"])
    both = calibrate(paths, fixed={"mu_s": 0.38, "b": 0.94})
    assert both["fitted"] == [] and both["chi2"] > 0


def test_wall_bins_excluded(tmp_path):
    rng = np.random.default_rng(5)
    paths = runs(tmp_path, "linear", LINEAR, rng, wall_mu=5.0)
    cal = calibrate(paths)
    assert abs(cal["mu_s"] - LINEAR["mu_s"]) < 3 * cal["mu_s_err"]
    assert cal["bins"]["run0"]["range"] == [5.25, 34.75]
    # a margin of 2 d lets the wall bins in, and the fit is ruined
    assert calibrate(paths, wall_margin=2.0)["mu_s"] > 1.0
    point = bulk_point(paths[0], wall_margin=10.0)
    assert point.n_bins == 40 and point.range == (10.25, 29.75)


def test_too_few_runs(tmp_path):
    rng = np.random.default_rng(6)
    paths = runs(tmp_path, "linear", LINEAR, rng, inertials=(0.01, 0.1))
    with pytest.raises(CalibrationError, match="needs at least 3 runs at distinct loading"):
        calibrate(paths)
    calibrate(paths, fixed={"mu_s": 0.38})  # one free parameter: two runs suffice
    jop = runs(tmp_path / "j", "jop", JOP, rng, inertials=(0.01, 0.1, 0.3))
    with pytest.raises(CalibrationError, match="needs at least 4 runs"):
        calibrate(jop, law="jop")


def test_missing_column_and_metadata(tmp_path):
    rng = np.random.default_rng(7)
    path = write_run(tmp_path, "r", 0.1, "linear", LINEAR, rng, drop=("I",))
    with pytest.raises(CalibrationError, match=r"fields.csv: missing column 'I'"):
        bulk_point(path)
    path = write_run(tmp_path, "s", 0.1, "linear", LINEAR, rng, with_json=False)
    with pytest.raises(CalibrationError, match=r"fields.json: missing"):
        bulk_point(path)


def test_unknown_fix_key_and_bad_value():
    with pytest.raises(CalibrationError, match="unknown key 'mu2'"):
        parse_fix(["mu2=0.5"], "jop")
    with pytest.raises(CalibrationError, match="unknown key 'b' for law 'jop'"):
        parse_fix(["b=0.9"], "jop")
    with pytest.raises(CalibrationError, match="'abc' is not a number"):
        parse_fix(["mu_s=abc"], "linear")


def test_cli_writes_json_and_fails_cleanly(tmp_path):
    rng = np.random.default_rng(8)
    paths = [str(p) for p in runs(tmp_path, "linear", LINEAR, rng)]
    out = tmp_path / "calibration.json"
    cmd = [sys.executable, "-m", "continuum", "calibrate", *paths, "--out", str(out),
           "--fix", "A=0.7"]
    done = subprocess.run(cmd, capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr
    cal = json.loads(out.read_text())
    assert cal["A"] == 0.7 and abs(cal["b"] - LINEAR["b"]) < 3 * cal["b_err"]
    assert len(cal["points"]) == 5 and {"I", "I_err", "mu", "mu_err"} <= set(cal["points"][0])
    bad = subprocess.run(cmd[:-1] + ["q=1"], capture_output=True, text=True, check=False)
    assert bad.returncode != 0
    assert "unknown key 'q'" in bad.stderr and len(bad.stderr.strip().splitlines()) == 1


def test_block_errors_hold_noise_correlated_beyond_the_kernel(tmp_path):
    """Plane-shear tables made from 20 time blocks whose noise is correlated over 3 kernel
    widths (as the DEM's is: docs/calibration.md, "Real DEM noise is correlated beyond the
    kernel"): the bulk points' errors from the blocks (calibration.block_bulk_errors) give mu_s
    and b errors that match their spread over 40 seeds (measured ratio 0.92, 1-sigma coverage
    0.75), while the kernel's n_eff understates them (ratio 1.5, coverage 0.47: the blocks
    removed from the JSON)."""
    from continuum.calibration import fit_local_law
    from continuum.calibration_synthetic import Noise, write_synthetic

    true = {"mu_s": 0.31, "b": 0.9}
    material = {**true, "A": 0.55, "phi": 0.8}
    cases = [{"name": f"plane{k}", "geometry": "plane_shear", "domain": {"H": 20},
              "loading": {"pressure": 1.0, "wall_velocity": v}, "material": material}
             for k, v in enumerate((0.1, 0.4, 1.0, 2.0, 4.0))]
    fits = {"blocks": [], "n_eff": []}
    for seed in range(40):
        rng = np.random.default_rng(500 + seed)
        paths = [write_synthetic(c, tmp_path / str(seed), 0.5, rng, Noise().scaled(0.5),
                                 blocks=20, noise_width=1.5) for c in cases]
        points = [bulk_point(p) for p in paths]
        assert {(p.error_source, p.n_blocks) for p in points} == {("blocks", 20)}
        fits["blocks"].append(fit_local_law(points, "linear"))
        for p in paths:
            meta = json.loads(p.with_suffix(".json").read_text())
            del meta["coarse_graining"]["block_values"]
            p.with_suffix(".json").write_text(json.dumps(meta))
        points = [bulk_point(p) for p in paths]
        assert {p.error_source for p in points} == {"n_eff"}
        fits["n_eff"].append(fit_local_law(points, "linear"))
    ratio, inside = {}, {}
    for kind, runs_fits in fits.items():
        for key in true:
            values = np.array([f["params"][key] for f in runs_fits])
            errors = np.array([f["errors"][key] for f in runs_fits])
            ratio[kind, key] = np.std(values, ddof=1) / np.sqrt(np.mean(errors**2))
            inside[kind, key] = np.mean(np.abs(values - true[key]) < errors)
    print("spread / error:", ratio, "1-sigma coverage:", inside)
    for key in true:
        assert 0.75 < ratio["blocks", key] < 1.3 and 0.55 < inside["blocks", key] < 0.85, key
        assert ratio["n_eff", key] > 1.3, key
