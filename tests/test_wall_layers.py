"""Wall layers and slip of plane shear (continuum/wall_layers.py): synthetic recovery of the
cosh profile's l and gamma_dot_w/gamma_dot_b through the coarse-graining kernel, with correlated
noise; walls with different wall values (the two-sided default) or different l (the independent
check); the degenerate narrow gap flagged; noisy block errors; slip from a v profile with known
slip; the scaling with I and NGF's xi; bad input."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from coarsegrain.kernels import make_kernel
from continuum.wall_layers import (
    WallLayerError,
    cosh_moment,
    fit_wall_layer,
    kernel_variance,
    rognon_scaling,
)

H, V, WIDTH = 40.0, 2.0, 1.0


def smooth(fine_y, values, width=WIDTH):
    """Convolve samples on a uniform fine grid with the Gaussian kernel (direct sum, by kernel
    values: independent of cosh_moment)."""
    kern = make_kernel("gaussian", width)
    h = fine_y[1] - fine_y[0]
    u = np.arange(-kern.cutoff, kern.cutoff + h / 2, h)
    psi = kern.value(u)
    psi /= psi.sum()
    return np.convolve(values, psi, mode="same")


def correlated_noise(rng, fine_y, sigma, width=WIDTH):
    """White noise smoothed by the kernel, scaled to a standard deviation sigma per point."""
    white = rng.standard_normal(len(fine_y))
    noise = smooth(fine_y, white, width)
    return noise / noise[len(noise) // 4: -len(noise) // 4].std() * sigma


def plane_table(rng, *, ell=3.0, ratio=2.0, gamma_b=0.05, rel_noise=0.02, slip=(0.0, 0.0),
                height=H, velocity=V, pressure=1.0, mu=0.4, ratio_high=None, ell_high=None,
                width=WIDTH):
    """A plane-shear field table: the true cosh profile (1) (with ``ratio_high``/``ell_high``:
    a layer of its own at the high wall, written as exp(-(H - y)/l) sums, independently of the
    library's sinh form) smoothed by the kernel, correlated noise, gamma_dot_err = the noise
    level; v linear with the given slips (fractions of V)."""
    fine = np.arange(-8.0, height + 8.0, 0.01)
    half = height / 2
    if ratio_high is None and ell_high is None:
        true = gamma_b * (1 + (ratio - 1) * np.cosh((fine - half) / ell) / np.cosh(half / ell))
    else:
        r_hi, l_hi = ratio_high or ratio, ell_high or ell

        def layer(z, r, lz):  # excess (r - 1) sinh(z/l)/sinh(H/l), z the distance to the far wall
            return (r - 1) * (np.exp((z - height) / lz) - np.exp((-z - height) / lz)) / (
                1 - np.exp(-2 * height / lz))

        true = gamma_b * (1 + layer(height - fine, ratio, ell) + layer(fine, r_hi, l_hi))
    sigma = max(rel_noise, 1e-4) * gamma_b  # (noiseless: a small error for the weights)
    rate = smooth(fine, true, width) + (correlated_noise(rng, fine, sigma, width) if rel_noise
                                        else 0.0)
    y = (np.arange(int(height / 0.25)) + 0.5) * 0.25
    gd = np.interp(y, fine, rate)
    v_lo, v_hi = slip[0] * velocity, velocity * (1 - slip[1])
    v_sigma = 0.002 * velocity
    v = v_lo + (v_hi - v_lo) * y / height + np.interp(y, fine,
                                                      correlated_noise(rng, fine, v_sigma))
    n = len(y)
    table = pd.DataFrame({"y": y, "gamma_dot": gd, "gamma_dot_err": np.full(n, sigma),
                          "v": v, "v_err": np.full(n, v_sigma), "p": np.full(n, pressure),
                          "p_err": np.full(n, 0.01), "mu": np.full(n, mu),
                          "mu_err": np.full(n, 0.005)})
    meta = {"case": {"name": "synthetic", "geometry": "plane_shear", "domain": {"H": height},
                     "loading": {"pressure": pressure, "wall_velocity": velocity}},
            "geometry_measured": {"H": height, "wall_velocity": velocity},
            "coarse_graining": {"kernel": "gaussian", "width": width, "grain_diameter": 1.0,
                                "rho_s": 1.0, "span": [0.0, height]}}
    return table, meta


def test_kernel_moments_match_closed_forms():
    kern = make_kernel("gaussian", 1.0)
    # Gaussian truncated at 3 sigma: s^2 = w^2 (1 - 6 phi(3) / erf(3/sqrt 2))
    phi3 = math.exp(-4.5) / math.sqrt(2 * math.pi)
    assert kernel_variance(kern) == pytest.approx(1 - 6 * phi3 / math.erf(3 / math.sqrt(2)),
                                                  rel=1e-4)
    # M(l) ~ exp(w^2 / 2 l^2) (the truncation at 3 w changes it by < 1 % for l >= 1.5 w)
    for ell in (1.5, 3.0, 6.0):
        assert cosh_moment(kern, ell) == pytest.approx(math.exp(0.5 / ell**2), rel=0.01)
    assert cosh_moment(make_kernel("heaviside", 1.0), 2.0) == pytest.approx(
        2.0 * math.sinh(0.5), rel=1e-3)  # (l / w) sinh(w / l)


@pytest.mark.parametrize("ell,ratio,height", [(3.0, 2.0, 40.0), (5.0, 2.5, 40.0),
                                              (2.0, 3.0, 40.0)])
def test_recovers_ell_and_ratio_through_the_kernel(ell, ratio, height):
    """0.5 % correlated noise per bin (the scatter over seeds of l is then 2-3 %)."""
    rng = np.random.default_rng(17)
    table, meta = plane_table(rng, ell=ell, ratio=ratio, height=height, rel_noise=0.005)
    fit = fit_wall_layer(table, meta)
    assert fit["determined"], fit["notes"]
    assert fit["ell"] == pytest.approx(ell, rel=0.05)
    assert fit["ratio"] == pytest.approx(ratio, rel=0.04)
    assert fit["gamma_dot_b"] == pytest.approx(0.05, rel=0.02)
    assert abs(fit["ell"] - ell) < 3 * fit["ell_err"]
    assert abs(fit["ratio"] - ratio) < 3 * fit["ratio_err"]
    # bulk I from the bulk rate at p = 1, d = rho_s = 1
    assert fit["I_bulk"] == pytest.approx(fit["gamma_dot_b"], rel=1e-12)


def test_without_deconvolution_the_wall_value_carries_the_kernel_factor():
    """Smoothing multiplies the cosh part by M(l) = exp(w^2/2l^2): fitting the smoothed profile
    as it is overestimates R - 1 by that factor, l unchanged (an eigenfunction)."""
    table, meta = plane_table(np.random.default_rng(3), ell=1.5, ratio=2.0, rel_noise=0.0)
    true = fit_wall_layer(table, meta)
    raw = fit_wall_layer(table, meta, deconvolve=False)
    assert true["ratio"] == pytest.approx(2.0, rel=2e-3)
    assert raw["ell"] == pytest.approx(true["ell"], rel=1e-3)
    factor = cosh_moment(make_kernel("gaussian", WIDTH), 1.5)
    assert factor > 1.2
    assert raw["ratio"] - 1 == pytest.approx(factor * (true["ratio"] - 1), rel=3e-3)


def test_error_bars_cover_the_truth_over_seeds():
    hits_ell = hits_ratio = 0
    seeds = range(30)
    for seed in seeds:
        fit = fit_wall_layer(*plane_table(np.random.default_rng(100 + seed), ell=3.0,
                                          ratio=2.0, rel_noise=0.05))
        hits_ell += abs(fit["ell"] - 3.0) < 2 * fit["ell_err"]
        hits_ratio += abs(fit["ratio"] - 2.0) < 2 * fit["ratio_err"]
    assert hits_ell >= 0.8 * len(seeds)
    assert hits_ratio >= 0.8 * len(seeds)


def test_slip_recovered_from_a_linear_profile():
    table, meta = plane_table(np.random.default_rng(5), slip=(0.08, 0.12))
    slip = fit_wall_layer(table, meta)["slip"]
    assert slip["low"]["slip_fraction"] == pytest.approx(0.08, abs=0.01)
    assert slip["high"]["slip_fraction"] == pytest.approx(0.12, abs=0.01)
    assert slip["low"]["slip_velocity"] == pytest.approx(0.08 * V, abs=0.02)
    assert slip["total_slip_fraction"] == pytest.approx(0.20, abs=0.015)
    for wall in ("low", "high"):
        assert slip[wall]["slip_fraction_err"] < 0.01
    # no slip: both within their errors of 0
    noslip = fit_wall_layer(*plane_table(np.random.default_rng(6)))["slip"]
    for wall in ("low", "high"):
        assert abs(noslip[wall]["slip_fraction"]) < 3 * noslip[wall]["slip_fraction_err"] + 1e-3


def test_a_flat_profile_is_flagged_not_determined():
    table, meta = plane_table(np.random.default_rng(8), ratio=1.0, rel_noise=0.02)
    fit = fit_wall_layer(table, meta)
    assert fit["determined"] is False
    assert any("no significant wall layer" in n or "not determined" in n for n in fit["notes"])


def test_scaling_recovers_the_ngf_exponent_and_amplitude():
    """Runs made with the NGF wall layer l = A d / sqrt(mu - mu_s), mu - mu_s = b I: the power
    law gives alpha = 1/2 and A_wall = A."""
    a_true, mu_s, b = 0.9, 0.3, 1.2
    results = []
    for k, inertial in enumerate((0.01, 0.02, 0.05, 0.1)):
        mu = mu_s + b * inertial
        ell = a_true / math.sqrt(mu - mu_s)
        table, meta = plane_table(np.random.default_rng(40 + k), ell=ell, ratio=1.8,
                                  gamma_b=inertial, mu=mu, height=max(40.0, 8 * ell),
                                  rel_noise=0.005)
        table["mu_err"] = 1e-4
        meta["case"]["name"] = f"run{k}"
        results.append(fit_wall_layer(table, meta))
    scaling = rognon_scaling({r["case"]: r for r in results}, mu_s=mu_s, A=a_true)
    assert scaling["n_runs"] == 4
    for run in scaling["runs"]:  # NGF's expectation l = xi = A d / sqrt(mu - mu_s), met
        assert run["xi_ngf"] == pytest.approx(a_true / math.sqrt(run["mu_bulk"] - mu_s))
        assert run["ell_over_xi"] == pytest.approx(1.0, rel=0.06)
    law = scaling["ell_law"]
    assert law["alpha"] == pytest.approx(0.5, abs=0.05)
    assert law["c"] == pytest.approx(a_true / math.sqrt(b), rel=0.1)
    assert scaling["alpha_consistent_with_ngf"] is True
    assert scaling["alpha_tells_ngf_from_constant"] is True
    assert scaling["A_wall"] == pytest.approx(a_true, rel=0.05)
    assert abs(scaling["ratio_law"]["alpha"]) < 3 * scaling["ratio_law"]["alpha_err"] + 0.05


def test_scaling_says_when_the_exponent_is_not_measured():
    """Three runs whose l scatter by ~40 % (as the wall-layer campaign's): the power law's alpha
    is within 2 sigma of 0 and of 1/2, and the scaling says the exponent is not measured."""
    runs = [{"case": f"r{k}", "determined": True, "I_bulk": i, "I_bulk_err": 0.01 * i,
             "ell": ell, "ell_err": 0.35 * ell, "ratio": 2.0, "ratio_err": 0.3}
            for k, (i, ell) in enumerate(((0.03, 5.0), (0.08, 2.0), (0.16, 4.0)))]
    out = rognon_scaling(runs)
    law = out["ell_law"]
    assert abs(law["alpha"]) < 2 * law["alpha_err"]
    assert out["alpha_consistent_with_ngf"] is True
    assert out["alpha_tells_ngf_from_constant"] is False
    assert any("do not measure the exponent" in n for n in out["notes"])


def test_scaling_needs_two_runs():
    fit = fit_wall_layer(*plane_table(np.random.default_rng(9)))
    out = rognon_scaling([fit])
    assert "ell_law" not in out
    assert any("need 2" in n for n in out["notes"])


@pytest.mark.parametrize("width", [0.5, 1.0])
def test_two_sided_layer_recovers_each_walls_ratio_and_the_shared_ell(width):
    """Walls with different excesses (R = 1.6 low, 2.8 high; l = 2.5 d; H = 40 d), smoothed by
    kernels of 0.5 and 1 d, 0.5 % correlated noise: the default two-sided model returns both R
    and l; the symmetric model (one R for both walls) cannot fit it (chi2 many times larger)
    and the walls are flagged as different."""
    table, meta = plane_table(np.random.default_rng(21), ell=2.5, ratio=1.6, ratio_high=2.8,
                              rel_noise=0.005, width=width)
    fit = fit_wall_layer(table, meta)
    assert fit["fit_model"] == "two_sided"
    assert fit["determined"], fit["notes"]
    assert fit["ell"] == pytest.approx(2.5, rel=0.05)
    assert fit["ratio_low"] == pytest.approx(1.6, rel=0.03)
    assert fit["ratio_high"] == pytest.approx(2.8, rel=0.03)
    assert fit["ratio"] == pytest.approx(2.2, rel=0.03)  # the walls' mean
    assert fit["gamma_dot_w_high"] == pytest.approx(0.05 * 2.8, rel=0.03)
    assert fit["gamma_dot_b"] == pytest.approx(0.05, rel=0.02)
    for key, true in (("ell", 2.5), ("ratio_low", 1.6), ("ratio_high", 2.8)):
        assert abs(fit[key] - true) < 3 * fit[f"{key}_err"]
    checks = fit["checks"]
    assert checks["walls_differ"] is True
    assert checks["ratio_difference"] == pytest.approx(1.2, rel=0.05)
    assert checks["symmetric"]["chi2"] > 10 * fit["chi2"]
    assert checks["ells_differ"] is False  # the independent fit finds one l at both walls
    assert checks["independent"]["ell_low"] == pytest.approx(2.5, rel=0.1)
    assert checks["independent"]["ell_high"] == pytest.approx(2.5, rel=0.1)
    # model-free near-wall excesses tell the walls apart too
    assert fit["near_wall_ratio_high"] > fit["near_wall_ratio_low"] + 0.3


def test_symmetric_data_give_equal_walls_in_the_two_sided_fit():
    table, meta = plane_table(np.random.default_rng(22), ell=3.0, ratio=2.0, rel_noise=0.005)
    fit = fit_wall_layer(table, meta)
    sym = fit_wall_layer(table, meta, model="symmetric")
    assert fit["checks"]["walls_differ"] is False
    assert fit["ratio_low"] == pytest.approx(2.0, rel=0.03)
    assert fit["ratio_high"] == pytest.approx(2.0, rel=0.03)
    assert fit["ell"] == pytest.approx(sym["ell"], rel=0.02)
    assert sym["ratio"] == pytest.approx(2.0, rel=0.03)
    assert "ratio_low" not in sym


def test_independent_model_recovers_two_decay_lengths():
    """l = 1.5 d at the low wall, 4 d at the high wall (H = 40): model 'independent' returns
    both, and the two-sided default flags them as different."""
    table, meta = plane_table(np.random.default_rng(23), ell=1.5, ratio=2.0, ell_high=4.0,
                              ratio_high=1.8, rel_noise=0.003, width=0.5)
    ind = fit_wall_layer(table, meta, model="independent")
    assert ind["determined"], ind["notes"]
    assert ind["ell_low"] == pytest.approx(1.5, rel=0.08)
    assert ind["ell_high"] == pytest.approx(4.0, rel=0.08)
    assert ind["ratio_low"] == pytest.approx(2.0, rel=0.05)
    assert ind["ratio_high"] == pytest.approx(1.8, rel=0.05)
    assert fit_wall_layer(table, meta)["checks"]["ells_differ"] is True


def test_layers_filling_a_narrow_gap_are_not_determined():
    """The default campaign's situation: H = 20 d, l = 5 d (H/l = 4), w = 1 d and 3 % noise on
    ~5 kernel-independent samples: gamma_dot_b, R and l trade off (a pure cosh with no bulk fits
    as well) and the fit says so instead of returning numbers."""
    notes_seen = []
    for seed in range(5):
        table, meta = plane_table(np.random.default_rng(300 + seed), ell=5.0, ratio=1.8,
                                  height=20.0, rel_noise=0.03)
        fit = fit_wall_layer(table, meta)
        assert fit["determined"] is False
        notes_seen += fit["notes"]
        assert fit["n_eff"] < 6
    assert any("overlap" in n or "not determined" in n or "no bulk" in n for n in notes_seen)
    # the model-free near-wall excess still sees the layer: the true profile's mean over
    # 2.5 .. 4.5 d from the walls over its central-third mean is 1.16
    assert fit["near_wall_ratio"] == pytest.approx(1.16, abs=0.06)


def test_error_smoothing_removes_the_scatter_of_block_errors():
    """Block errors from 5 blocks scatter by ~35 % (sigma_k = sigma sqrt(chi2_4 / 4)): weights
    from them are noisy. The running RMS over +-2.5 d gives back the true sigma within ~10 % in
    every bin, and the fit with it recovers l and both R; with constant errors it changes
    nothing."""
    rng = np.random.default_rng(31)
    table, meta = plane_table(rng, ell=2.5, ratio=1.6, ratio_high=2.4, rel_noise=0.01, width=0.5)
    sigma = table["gamma_dot_err"].to_numpy()
    same = fit_wall_layer(table, meta)
    raw_weights = fit_wall_layer(table, meta, error_smoothing=0.0)
    assert same["ell"] == pytest.approx(raw_weights["ell"], rel=1e-9)
    assert same["error_smoothing"] == 2.5
    noisy = table.copy()
    noisy["gamma_dot_err"] = sigma * np.sqrt(rng.chisquare(4, len(sigma)) / 4)
    fit = fit_wall_layer(noisy, meta)
    assert fit["determined"], fit["notes"]
    for key, true in (("ell", 2.5), ("ratio_low", 1.6), ("ratio_high", 2.4)):
        assert abs(fit[key] - true) < 2.5 * fit[f"{key}_err"]
        assert fit[key] == pytest.approx(true, rel=0.1)
    with pytest.raises(WallLayerError, match="error_smoothing -1"):
        fit_wall_layer(table, meta, error_smoothing=-1)
    assert same["steady"] is None
    unsteady = {**meta, "window": {"steady": False, "steady_reason": "velocity drifts"}}
    flagged = fit_wall_layer(table, unsteady)
    assert flagged["steady"] is False
    assert any("not a steady state" in n and "velocity drifts" in n for n in flagged["notes"])
    assert flagged["ell"] == pytest.approx(same["ell"], rel=1e-12)


def test_unknown_model_is_a_named_error():
    table, meta = plane_table(np.random.default_rng(1))
    with pytest.raises(WallLayerError, match="model 'cosh'.*symmetric, two_sided, independent"):
        fit_wall_layer(table, meta, model="cosh")


def test_bad_tables_are_named_errors():
    table, meta = plane_table(np.random.default_rng(1))
    annular = {**meta, "case": {**meta["case"], "geometry": "annular_shear"}}
    with pytest.raises(WallLayerError, match="plane_shear tables only"):
        fit_wall_layer(table, annular)
    with pytest.raises(WallLayerError, match="no column 'gamma_dot_err'"):
        fit_wall_layer(table.drop(columns="gamma_dot_err"), meta)
    no_v = {**meta, "geometry_measured": {"H": H}, "case": {**meta["case"], "loading": {}}}
    with pytest.raises(WallLayerError, match="wall_velocity"):
        fit_wall_layer(table, no_v)
    with pytest.raises(WallLayerError, match="no 'case'"):
        fit_wall_layer(table, {})
    with pytest.raises(WallLayerError, match="need at least 6"):
        fit_wall_layer(table, meta, wall_margin=19.5)


@pytest.mark.dem
def test_real_plane_shear_run_slips_on_both_walls(long_plane_shear_run):
    """The long tiny run (H = 12, I ~ 0.06): the layer next to each rough wall lags it by about a
    tenth of V (linear extrapolation of v to the wall grains' centre line). In so narrow a gap the
    cosh fit cannot separate gamma_dot_b, R and l (H/l ~ 2-4 and 5 % noise on 3 independent
    samples): it is written with determined = False, not asserted."""
    import warnings

    from coarsegrain.pipeline import coarse_grain
    from continuum.case import load_case

    case = load_case(long_plane_shear_run / "case.yaml")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        table, meta = coarse_grain([long_plane_shear_run], case, kernel="gaussian", width=1.0)
    fit = fit_wall_layer(table, meta)
    slip = fit["slip"]
    print("slip", {w: (slip[w]["slip_fraction"], slip[w]["slip_fraction_err"])
                   for w in ("low", "high")}, "l", fit["ell"], "+-", fit["ell_err"],
          "R", fit["ratio"], fit["determined"], "near-wall ratio", fit["near_wall_ratio"],
          "+-", fit["near_wall_ratio_err"], "I_bulk", fit.get("I_bulk"))
    for wall in ("low", "high"):
        assert 0.02 < slip[wall]["slip_fraction"] < 0.3
        assert slip[wall]["slip_fraction_err"] < 0.1
    assert slip["total_slip_fraction"] > 2 * slip["total_slip_fraction_err"]
    assert 0.25 < fit["mu_bulk"] < 0.4  # frictional disks' mu(I) in the bulk


def test_metadata_readers_of_a_field_table():
    """One reader of fields.json's numbers (continuum.field_profiles) for the wall layers, the
    kinematic fit and the calibration: grain diameter, kernel width and kernel."""
    from continuum.field_profiles import (
        FieldTableError,
        grain_diameter,
        kernel_from_meta,
        kernel_width,
        meta_number,
    )

    meta = {"case": {"name": "c", "material": {"d": 2.0}},
            "coarse_graining": {"kernel": "lucy", "width": 1.5, "grain_diameter": 1.25}}
    assert grain_diameter(meta) == 1.25  # the measured mean first, then the case's d, then 1
    assert grain_diameter({"case": meta["case"], "coarse_graining": {"grain_diameter": 0}}) == 2.0
    assert grain_diameter({}) == 1.0
    assert kernel_width(meta, 2.0) == 3.0  # width in d times the case's d
    assert kernel_width({"coarse_graining": {"width": -1.0}}, 1.0) is None
    assert meta_number(meta, "coarse_graining", "kernel") is None  # not a number
    assert meta_number({"a": {"b": float("inf")}}, "a", "b") is None
    kernel = kernel_from_meta(meta)
    assert (kernel.name, kernel.width) == ("lucy", 1.5)
    assert kernel_from_meta({"coarse_graining": {"width": 1.0}}) is None
    with pytest.raises(FieldTableError, match="case 'c': coarse_graining kernel 'box'"):
        kernel_from_meta({"case": meta["case"], "coarse_graining": {"kernel": "box", "width": 1}})
