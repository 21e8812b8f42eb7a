"""The nonlocal calibration: A (and nu) recovered from synthetic field tables made by the
continuum solver with known mu_s, b, A away from the project's defaults (0.38, 0.94, 0.7),
smoothed by the Gaussian kernel and given kernel-correlated noise
(continuum.calibration_synthetic), mixed geometries in one call; ill-posed input refused or
flagged."""

import json
import math
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from continuum.calibration import CalibrationError, calibrate
from continuum.calibration_synthetic import Noise, write_synthetic
from continuum.field_profiles import read_field_profile
from continuum.xi_direct import extract
from continuum.xi_inverse import InverseOptions, fit_inverse

TRUE = {"mu_s": 0.31, "b": 0.9, "A": 0.55}
MATERIAL = {**TRUE, "phi": 0.8}
ANNULAR = {"name": "annular", "geometry": "annular_shear",
           "domain": {"r_inner": 20, "r_outer": 32},
           "loading": {"pressure": 1.0, "wall_omega": 0.025}, "material": MATERIAL}
GRAVITY = {"name": "gravity", "geometry": "shear_gravity", "domain": {"H": 30},
           "loading": {"pressure": 1.0, "gravity": 0.1, "wall_velocity": 1.0},
           "material": MATERIAL}
PLANE = [{"name": f"plane{k}", "geometry": "plane_shear", "domain": {"H": 20},
          "loading": {"pressure": 1.0, "wall_velocity": v}, "material": MATERIAL}
         for k, v in enumerate((0.1, 0.4, 1.0, 2.0, 4.0))]
NOISE = Noise().scaled(0.5)  # 1 % shear-rate, 0.25 % stress errors per bin


def tables(folder, rng, cases=(*PLANE, ANNULAR, GRAVITY), width=0.5, noise=NOISE, **kw):
    return [write_synthetic(c, folder, width, rng, noise, **kw) for c in cases]


def test_mixed_geometries_recover_mu_s_b_and_A_by_both_methods(tmp_path):
    paths = tables(tmp_path, np.random.default_rng(0))
    cal = calibrate(paths, xi_csv=tmp_path / "xi.csv")
    assert cal["mu_s"] == pytest.approx(TRUE["mu_s"], rel=0.01)
    assert cal["b"] == pytest.approx(TRUE["b"], rel=0.05)
    assert cal["A_direct"]["value"] == pytest.approx(TRUE["A"], rel=0.05)
    assert cal["A_inverse"]["value"] == pytest.approx(TRUE["A"], rel=0.05)
    assert cal["A"] == cal["A_inverse"]["value"] and cal["A_method"] == "inverse"
    assert 0 < cal["A_err"] < 0.05 and 0 < cal["A_direct"]["error"] < 0.05
    # the local law came from the plane-shear bulk only, A from all tables
    assert cal["local_cases"] == [c["name"] for c in PLANE]
    assert set(cal["nonlocal_cases"]) == {c["name"] for c in (*PLANE, ANNULAR, GRAVITY)}
    assert cal["A_direct"]["n_points_per_case"]["annular"] > 5
    assert cal["A_direct"]["n_points_per_case"]["gravity"] > 5
    assert cal["A_direct"]["n_points_per_case"]["plane0"] == 0  # homogeneous: lap g ~ 0
    # Bouzid et al.'s exponent is the solver's: nu = 1/2 inside the reported interval
    low, high = cal["nu"]["interval_2sigma"]
    assert low < 0.5 < high and cal["nu"]["error"] < 0.1
    scan = cal["A_inverse"]["objective_scan"]
    assert len(scan["A"]) == len(scan["objective"]) == 41
    k = int(np.argmin(scan["objective"]))
    assert scan["A"][k - 1] < TRUE["A"] * 1.1 and scan["A"][k + 1] > TRUE["A"] * 0.9
    assert cal["A_comparison"]["disagree"] is False
    xi = pd.read_csv(tmp_path / "xi.csv")
    assert list(xi.columns) == ["case", "coordinate", "mu", "p", "g", "g_loc", "lap_g",
                                "lap_g_err", "xi", "xi_err", "used", "reason"]
    used = xi[xi["used"] == 1]
    assert len(used) == cal["A_direct"]["n_points"]
    assert set(xi.loc[xi["used"] == 0, "reason"]) >= {"near_wall", "lap_g_not_significant"}
    # the used points follow the model's xi = A d / sqrt|mu - mu_s| (median within 10 %)
    model = TRUE["A"] / np.sqrt(np.abs(used["mu"] - TRUE["mu_s"]))
    assert np.median(used["xi"] / model) == pytest.approx(1.0, abs=0.1)


def test_noise_free_direct_extraction_is_exact_for_a_narrow_kernel(tmp_path):
    """With w = 0.05 d the kernel bias vanishes: the direct method returns A and nu = 1/2 of
    the solver to 0.2 %, which validates lap g in polar and Cartesian coordinates. (No noisy
    replicas: these tables have none of the noise their errors declare.)"""
    paths = tables(tmp_path, None, cases=(ANNULAR, GRAVITY), width=0.05, spacing=0.05)
    profiles = [read_field_profile(p) for p in paths]
    from continuum.xi_direct import DirectOptions

    out, _ = extract(profiles, "linear", {"mu_s": 0.31, "b": 0.9},
                     opts=DirectOptions(z=0.0, z_lap=0.0, noise_replicas=0))
    assert out["A"]["value"] == pytest.approx(TRUE["A"], rel=2e-3)
    assert out["nu"]["value"] == pytest.approx(0.5, abs=5e-3)


def test_intervals_cover_the_true_A_over_seeds(tmp_path):
    """2-sigma coverage over 40 seeds at w = 0.5 d, the local law held at its true values so
    that the interval under test is A's own. The inverse fit's interval is the sandwich
    covariance with the kernel correlation of the residuals (continuum.xi_inverse).

    Binomial numbers for X inside of 40: an exact 95 % interval gives X >= 33 with probability
    0.9993 (X >= 35: 0.986); an interval that covers 85 % passes X >= 33 with 0.76, one that
    covers 80 % with 0.44. Required: X >= 33 for the inverse fit and for nu, X >= 35 for the
    direct A. The direct A is corrected for the kernel's bias (+2.5 % at w = 0.5 d,
    xi_direct.kernel_bias) and for the noise's (-1 %, 0.7 of its standard error:
    xi_direct.noise_bias); its mean over the seeds must lie within 0.4 of its mean standard
    error of the truth, and closer than the value as read. Measured on these seeds
    (100 .. 139): inverse 36/40 (over 542 seeds 94.8 %, its spread 1.01 - 1.03 times its
    error); direct 40/40 (over 80 seeds 79, mean
    A 0.5513; with the kernel correction alone 67 of 80, mean 0.5442, 0.7 standard errors
    low); nu 35/40 (over 80 seeds 74, its errors the replicas' spread; the sandwich's, 0.56 of
    it, would cover 58). (docs/calibration.md, Uncertainty)."""
    params = {"mu_s": TRUE["mu_s"], "b": TRUE["b"]}
    inside = {"direct": 0, "inverse": 0, "nu": 0}
    corrected, uncorrected, errors = [], [], []
    seeds = 40
    for seed in range(seeds):
        rng = np.random.default_rng(100 + seed)
        profiles = [read_field_profile(p) for p in tables(tmp_path / str(seed), rng,
                                                          cases=(ANNULAR, GRAVITY))]
        fit = fit_inverse(profiles, "linear", params)
        inside["inverse"] += abs(fit["value"] - TRUE["A"]) < 2 * fit["error"]
        direct, _ = extract(profiles, "linear", params)
        inside["direct"] += abs(direct["A"]["value"] - TRUE["A"]) < 2 * direct["A"]["error"]
        inside["nu"] += abs(direct["nu"]["value"] - 0.5) < 2 * direct["nu"]["error"]
        corrected.append(direct["A"]["value"])
        uncorrected.append(direct["A"]["value_uncorrected"])
        errors.append(direct["A"]["error"])
    print("2-sigma coverage over", seeds, "seeds:", inside, "mean direct A corrected",
          np.mean(corrected), "uncorrected", np.mean(uncorrected))
    assert inside["inverse"] >= 33 and inside["nu"] >= 33, inside
    assert inside["direct"] >= 35, inside
    assert abs(np.mean(corrected) - TRUE["A"]) < 0.4 * np.mean(errors)
    assert abs(np.mean(corrected) - TRUE["A"]) < abs(np.mean(uncorrected) - TRUE["A"])


def test_inverse_error_is_the_sandwich_of_the_kernel_correlated_residuals(tmp_path):
    """A's error is (J^T J)^-1 J^T C J (J^T J)^-1 with C the residuals' kernel correlation:
    recomputed here from the fit's cases; with C = identity it would be the Gauss-Newton error
    of independent bins, smaller; and a table that declares the coarse graining's derivative
    noise model (gamma_dot = |dv/dq|, the default) gets v-rate cross-correlations. Driven by the
    measured wall speeds (A the only parameter: with the drives fitted, their columns join J)."""
    from continuum.xi_inverse import InverseOptions, Problem, prepare_case, sandwich

    params = {"mu_s": TRUE["mu_s"], "b": TRUE["b"]}
    paths = tables(tmp_path, np.random.default_rng(11), cases=(ANNULAR, GRAVITY))
    profiles = [read_field_profile(p) for p in paths]
    opts = InverseOptions(drive="wall")
    fit = fit_inverse(profiles, "linear", params, opts=opts)
    cases = [prepare_case(p, opts) for p in profiles]
    problem = Problem(cases, "linear", dict(params), ["A"], opts)
    a = fit["value"]
    step = 1e-4 * a
    J = ((problem.residuals([a + step]) - problem.residuals([a])) / step)[:, None]
    assert fit["error"] == pytest.approx(np.sqrt(sandwich(J, cases)[0, 0]), rel=1e-3)
    scale = np.concatenate([np.full(c.corr.shape[0], c.scale) for c in cases])
    unscaled = J[:, 0] / scale
    independent = 1.0 / np.sqrt(float(unscaled @ unscaled))
    assert fit["error"] > 1.5 * independent  # correlated bins carry less information
    # ... and the n_eff / n count was a fair stand-in here: curvature error within 10 %
    assert fit["error_curvature"] == pytest.approx(fit["error"], rel=0.1)
    n = cases[0].corr.shape[0] // 2
    assert np.all(cases[0].corr[:n, n:] == 0)  # synthetic: fields independent
    profiles[0].noise_model = "kernel_derivative"
    derived = prepare_case(profiles[0], opts)
    cross = derived.corr[:n, n:]
    # v and the rate (its derivative) are correlated up to e^(-1/2) at D = sqrt(2) w
    assert np.max(np.abs(cross)) == pytest.approx(np.exp(-0.5), abs=0.03)
    # at D = 0 only the annulus' -v/r term of r d(v/r)/dr: sqrt(2) w / r
    r = profiles[0].x[derived.used]
    assert np.allclose(np.abs(np.diag(cross)), np.sqrt(2) * 0.5 / r, rtol=0.02)


def test_inverse_fit_solves_the_case_of_the_solve_stage(tmp_path):
    """The inverse fit's case for a field table (field_profiles.solver_case) is the one that
    ``continuum solve --calibration --dem-fields`` runs for it: same gap, drive and phi, the
    weight-consistent geometry_measured.phi (not the table's mean phi column)."""
    import yaml

    from continuum.__main__ import dem_solver_case
    from continuum.case import load_case
    from continuum.field_profiles import solver_case

    path = tables(tmp_path, None, cases=(GRAVITY,))[0]
    meta = json.loads(path.with_suffix(".json").read_text())
    meta["geometry_measured"]["phi"] = 0.77  # the weight's packing, the columns' mean is 0.8
    meta["geometry_measured"]["H"] = 29.5
    path.with_suffix(".json").write_text(json.dumps(meta))
    (tmp_path / "case.yaml").write_text(yaml.safe_dump(meta["case"]))
    material = {"mu_s": 0.3, "b": 0.95, "A": 0.6}
    (tmp_path / "calibration.json").write_text(json.dumps(material))
    profile = read_field_profile(path)
    assert profile.mean_phi() == pytest.approx(0.8)
    inverse_case, source, drive = solver_case(profile, material)
    solve_case = dem_solver_case(load_case(tmp_path / "case.yaml"), path, material)
    assert inverse_case == solve_case and source == "geometry_measured (drive wall)"
    assert drive == "wall"
    # the drive used is data: near_wall only where the table has the near-wall velocities
    missing = solver_case(profile, material, "near_wall")
    assert missing.drive == "wall" and "near_wall keys missing" in missing.source
    meta["geometry_measured"] |= {"v_near_low": 0.1, "v_near_high": 0.9}
    path.with_suffix(".json").write_text(json.dumps(meta))
    near = solver_case(read_field_profile(path), material, "near_wall")
    assert near.drive == "near_wall" and near.case["loading"]["wall_velocity"] == pytest.approx(0.8)
    assert inverse_case["material"]["phi"] == 0.77 and inverse_case["domain"]["H"] == 29.5
    out = tmp_path / "solved.csv"
    done = subprocess.run([sys.executable, "-m", "continuum", "solve", str(tmp_path / "case.yaml"),
                           "--calibration", str(tmp_path / "calibration.json"),
                           "--dem-fields", str(path), "--out", str(out)],
                          capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr
    assert pd.read_csv(out)["phi"].iloc[0] == pytest.approx(0.77)
    # a table without geometry_measured.phi: the mean of its phi column
    del meta["geometry_measured"]["phi"]
    path.with_suffix(".json").write_text(json.dumps(meta))
    fallback, source, _ = solver_case(read_field_profile(path), material)
    assert fallback["material"]["phi"] == pytest.approx(0.8) and "mean" in source


def test_kernel_width_bias(tmp_path):
    """Noise-free tables at w = 0.5, 1, 2 d: the inverse fit (which smooths the solver's
    profiles with the same kernel) stays within 1 %; the direct extraction is biased high,
    growing with w, and its correction (the bias the extraction shows on the model's own
    noise-free tables, xi_direct.kernel_bias) takes A back within 0.2 % and nu to 1/2 within
    0.005 (benchmarks/calibration_kernel_bias.py prints the table: 0.5500, 0.5500, 0.5502).
    No noisy replicas (xi_direct.noise_bias): these tables have none of their errors' noise."""
    from continuum.xi_direct import DirectOptions

    params = {"mu_s": TRUE["mu_s"], "b": TRUE["b"]}
    direct_bias = []
    for width in (0.5, 1.0, 2.0):
        paths = tables(tmp_path / str(width), None, cases=(ANNULAR, GRAVITY), width=width)
        profiles = [read_field_profile(p) for p in paths]
        inverse = fit_inverse(profiles, "linear", params)
        assert inverse["value"] == pytest.approx(TRUE["A"], rel=0.01), width
        direct, _ = extract(profiles, "linear", params, opts=DirectOptions(noise_replicas=0))
        direct_bias.append(direct["A"]["value_uncorrected"] / TRUE["A"] - 1)
        assert direct["A"]["value"] == pytest.approx(TRUE["A"], rel=2e-3), width
        assert direct["nu"]["value"] == pytest.approx(0.5, abs=5e-3), width
        assert direct["A"]["kernel_bias"]["relative_bias_A"] == pytest.approx(
            direct_bias[-1], rel=0.05)
    print("direct bias at w = 0.5, 1, 2:", np.round(direct_bias, 3))
    assert 0 < direct_bias[0] < 0.05 < direct_bias[1] < direct_bias[2]


def test_kernel_correction_is_not_applied_where_the_model_carries_no_curvature(tmp_path):
    """Plane shear between Neumann walls is homogeneous in the model: its noise-free tables have
    no lap g, so they cannot measure the extraction's bias. kernel_bias says so instead of
    returning the starting A as a 'bias-free' value."""
    from continuum.xi_direct import DirectOptions, kernel_bias, prepare_table

    path = tables(tmp_path, np.random.default_rng(3), cases=PLANE[2:3])[0]
    table = prepare_table(read_field_profile(path), DirectOptions())
    used = table.base_reason == ""
    assert used.sum() > 20
    params = {"mu_s": TRUE["mu_s"], "b": TRUE["b"]}
    bias = kernel_bias([table], [used], "linear", params, 0.5, np.array([0.25, 0.5]),
                       DirectOptions())
    assert bias["applied"] is False and "no curvature" in bias["notes"]["all"]
    # the annulus' model tables do carry it: the bias is measured, positive (A read high)
    annulus = prepare_table(read_field_profile(tables(tmp_path / "a", None, cases=(ANNULAR,))[0]),
                            DirectOptions())
    used = annulus.base_reason == ""
    bias = kernel_bias([annulus], [used], "linear", params, TRUE["A"],
                       np.array([TRUE["A"] ** 2, 0.5]), DirectOptions())
    assert bias["applied"] and 0 < bias["relative_bias_A"] < 0.1


def test_wall_fluidity_fitted_with_A(tmp_path):
    """A wall fluidity g_w (fluidity_bc {value: g_w}) at the annulus' outer wall, fitted
    jointly with A, with the drives fitted (the default) and with the measured wall drive: A
    within 5 %, g_w within 2 of its standard errors (~45 % here: the outer wall creeps, and
    only bins 2 w away from it enter the fit)."""
    g_w = 2e-3
    annular = {**ANNULAR, "fluidity_bc": {"inner": "neumann", "outer": {"value": g_w}}}
    paths = tables(tmp_path, np.random.default_rng(7), cases=(annular, GRAVITY))
    for drive in ("fitted", "wall"):
        fit = fit_inverse([read_field_profile(p) for p in paths], "linear",
                          {"mu_s": TRUE["mu_s"], "b": TRUE["b"]}, wall_fluidity=("outer",),
                          opts=InverseOptions(drive=drive))
        assert fit["value"] == pytest.approx(TRUE["A"], rel=0.05)
        cov = fit["covariance"]
        k = cov["params"].index("g_w:annular:outer")
        error = np.sqrt(cov["matrix"][k][k])
        assert 0 < error < g_w
        assert abs(fit["fitted"]["g_w:annular:outer"] - g_w) < 2 * error, drive


def test_joint_wall_fluidity_carries_the_held_law(tmp_path):
    """Fitted jointly with A (--fit-wall-fluidity), g_w's error carries the held law's: the
    inverse fit's covariance_from_local_law (its total derivative in mu_s and b, drives
    refitted) against central re-fits with mu_s and b moved (measured dg_w/d(mu_s, b) =
    (-0.064, 0.019): the law's part 0.00099 outweighs the statistical 0.00087 at g_w = 0.0027),
    and the calibration entry adds it to the statistical error in quadrature. A's own held
    part, once the re-fits are taken (calibration.refit_law_part_of_A), is their reading and
    matches the central re-fits' A too."""
    from continuum.calibration import joint_wall_fluidity, refit_law_part_of_A
    from continuum.xi_inverse import law_covariance_by_refits

    annular = {**ANNULAR, "fluidity_bc": {"inner": "neumann", "outer": {"value": 2e-3}}}
    profiles = [read_field_profile(p) for p in
                tables(tmp_path, np.random.default_rng(7), cases=(annular, GRAVITY))]
    params = {"mu_s": TRUE["mu_s"], "b": TRUE["b"]}
    sigma = np.diag([0.004, 0.05]) ** 2
    fit = fit_inverse(profiles, "linear", params, wall_fluidity=("outer",),
                      param_cov={"params": ["mu_s", "b"], "matrix": sigma.tolist()})
    key = "g_w:annular:outer"
    law = fit["covariance_from_local_law"]
    k = law["params"].index(key)
    gradient, gradient_A = [], []
    for name, step in (("mu_s", 0.003), ("b", 0.05)):
        ends = [fit_inverse(profiles, "linear", dict(params, **{name: params[name] + sign * step}),
                            wall_fluidity=("outer",))["fitted"] for sign in (1, -1)]
        gradient.append((ends[0][key] - ends[1][key]) / (2 * step))
        gradient_A.append((ends[0]["A"] - ends[1]["A"]) / (2 * step))
    gradient, gradient_A = np.array(gradient), np.array(gradient_A)
    expected = math.sqrt(gradient @ sigma @ gradient)
    assert expected > 0.1 * np.sqrt(fit["covariance"]["matrix"][k][k]), gradient
    assert math.sqrt(law["matrix"][k][k]) == pytest.approx(expected, rel=0.15), gradient
    assert math.sqrt(law["matrix"][0][0]) == pytest.approx(fit["error_from_local_law"])
    # the re-fit reading (what calibrate uses for joint g_w) agrees with the tangent here,
    # where the joint fit is well conditioned
    refits = law_covariance_by_refits(profiles, "linear", params, fit,
                                      wall_fluidity=("outer",),
                                      param_cov={"params": ["mu_s", "b"],
                                                 "matrix": sigma.tolist()})
    assert refits["params"] == law["params"]
    assert math.sqrt(refits["matrix"][k][k]) == pytest.approx(expected, rel=0.15)
    assert refits["linear"][k] is True
    entry = joint_wall_fluidity(fit, key)
    assert entry["error_from_held"] == pytest.approx(math.sqrt(law["matrix"][k][k]))
    assert entry["error"] == pytest.approx(math.hypot(entry["error_statistical"],
                                                      entry["error_from_held"]))
    # A's held part from the re-fits, as calibrate takes it
    expected_A = math.sqrt(gradient_A @ sigma @ gradient_A)
    taken = dict(fit, flags=[], covariance_from_local_law=refits | {
        "matrix_tangent": law["matrix"]})
    refit_law_part_of_A(taken)
    assert taken["error_from_local_law_tangent"] == fit["error_from_local_law"]
    assert taken["error_from_local_law"] == pytest.approx(expected_A, rel=0.15), gradient_A
    assert taken["error_from_local_law_linear"] is True and taken["flags"] == []
    assert taken["error"] == pytest.approx(math.hypot(fit["error_statistical"],
                                                      taken["error_from_local_law"]))
    entry = joint_wall_fluidity(taken, key)
    assert entry["error_from_held"] == pytest.approx(math.sqrt(refits["matrix"][k][k]))


def test_wall_slip_is_not_read_as_nonlocality(tmp_path):
    """DEM walls slip: synthetic tables whose flow takes up only 70 % of the moving wall's
    speed (calibration_synthetic slip = 0.3; geometry_measured holds the wall's speed and the
    near-wall velocities). With the drives fitted (the default) A is recovered within 5 %
    and each case's drive scale within 2 % of 0.7; driven by the measured wall speed the fit
    reads the slip as a far smaller A (measured 0.31 for the true 0.55); driven by the
    near-wall velocities (the bins nearest the walls, which the kernel smooths) it is biased
    high (0.65)."""
    rng = np.random.default_rng(3)
    profiles = [read_field_profile(write_synthetic(c, tmp_path, 0.5, rng, NOISE, slip=0.3))
                for c in (ANNULAR, GRAVITY)]
    params = {"mu_s": TRUE["mu_s"], "b": TRUE["b"]}
    fitted = fit_inverse(profiles, "linear", params)
    assert fitted["drive"] == "fitted"
    assert fitted["value"] == pytest.approx(TRUE["A"], rel=0.05)
    assert abs(fitted["value"] - TRUE["A"]) < 3 * fitted["error"]
    for name in ("annular", "gravity"):
        assert fitted["cases"][name]["drive_scale"] == pytest.approx(0.7, rel=0.02)
    wall = fit_inverse(profiles, "linear", params, opts=InverseOptions(drive="wall"))
    assert wall["value"] < 0.7 * TRUE["A"]
    near = fit_inverse(profiles, "linear", params, opts=InverseOptions(drive="near_wall"))
    assert near["value"] > 1.1 * TRUE["A"]


def test_ill_posed_input_is_refused_or_flagged(tmp_path):
    rng = np.random.default_rng(3)
    paths = tables(tmp_path / "ok", rng)
    nonlocal_only = paths[len(PLANE):]
    # mu range of the tables does not reach mu_s
    with pytest.raises(CalibrationError, match="does not reach mu_s"):
        calibrate(nonlocal_only, fixed={"mu_s": 0.7, "b": 0.9}, method="direct")
    # no resolvable lap g: errors a hundred times larger
    noisy = tables(tmp_path / "noisy", rng, cases=(ANNULAR,), noise=Noise().scaled(100))
    with pytest.raises(CalibrationError, match="no resolvable lap g"):
        calibrate(noisy, fixed={"mu_s": 0.31, "b": 0.9}, method="direct")
    # a joint fit of A with the law on a single case
    with pytest.raises(CalibrationError, match="needs at least 2 cases"):
        calibrate(paths[-2:-1], fixed={"mu_s": 0.31, "b": 0.9}, method="inverse",
                  inverse_free=["mu_s"])
    # one informative case: fitted, flagged
    single = calibrate(paths[-2:-1], fixed={"mu_s": 0.31, "b": 0.9}, method="inverse")
    assert single["A_inverse"]["single_case"] is True
    assert any("single informative case" in f for f in single["A_flags"])
    # A at a bound of the search
    from continuum.xi_inverse import InverseOptions

    bound = calibrate(nonlocal_only, fixed={"mu_s": 0.31, "b": 0.9}, method="inverse",
                      inverse_options=InverseOptions(A_bounds=(0.8, 3.0)))
    assert bound["A_inverse"]["at_bound"] is True
    assert any("at a bound" in f for f in bound["A_flags"])
    # ... with both methods, the determined direct value is the one used, the bound one beside it
    both = calibrate(nonlocal_only, fixed={"mu_s": 0.31, "b": 0.9}, method="both",
                     inverse_options=InverseOptions(A_bounds=(0.8, 3.0)))
    assert both["A_inverse"]["at_bound"] is True and both["A_method"] == "direct"
    assert both["A"] == both["A_direct"]["value"] == pytest.approx(TRUE["A"], rel=0.05)
    assert "at a bound" in both["A_note"]
    # only plane shear: A is not measured, and the output says so (no number)
    plane = calibrate(paths[:len(PLANE)])
    assert "A" not in plane and "not measured" in plane["A_note"]
    with pytest.raises(CalibrationError, match="no plane_shear table for the local law"):
        calibrate(nonlocal_only)
    with pytest.raises(CalibrationError, match="--local-cases 'nope'"):
        calibrate(paths, local_cases=["nope"])


def test_cli_both_methods_and_bad_option(tmp_path):
    paths = [str(p) for p in tables(tmp_path, np.random.default_rng(5))]
    out = tmp_path / "cal" / "calibration.json"
    out.parent.mkdir()
    cmd = [sys.executable, "-m", "continuum", "calibrate", *paths, "--out", str(out)]
    done = subprocess.run(cmd, capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr
    cal = json.loads(out.read_text())
    assert cal["xi_csv"] == str(out.with_name("xi.csv")) and out.with_name("xi.csv").exists()
    for key in ("A", "A_err", "A_method", "A_direct", "A_inverse", "nu", "mu_s", "b"):
        assert key in cal
    assert {"value", "error", "n_points", "form"} <= set(cal["A_direct"])
    assert {"value", "error", "objective_scan"} <= set(cal["A_inverse"])
    assert "inverse A =" in done.stdout and "direct A =" in done.stdout
    bad = subprocess.run(cmd + ["--method", "magic"], capture_output=True, text=True,
                         check=False)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1
    bad = subprocess.run(cmd + ["--nonlocal-cases", "nope"], capture_output=True, text=True,
                         check=False)
    assert bad.returncode == 2 and "--nonlocal-cases 'nope'" in bad.stderr
    bad = subprocess.run(cmd + ["--xi-noise-replicas", "-1"], capture_output=True, text=True,
                         check=False)
    assert bad.returncode == 2 and "--xi-noise-replicas" in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1


def test_noise_replicas_carry_the_tables_covariance(tmp_path):
    """xi_direct.noise_draws: the replicas' noise has the data table's covariance. With time
    blocks (12 here): each bin's own block variance of the mean, and the correlations between
    bins and between fields pooled along the profile (noise_correlation.pooled_block_covariance)
    - full rank, where the blocks' own covariance spans nb - 1 = 11 directions. The synthetic
    blocks' noise is correlated as exp(-D^2 / 4 w^2): the pooled correlation of g finds it at
    D = 0.5 d (0.78; the profile's ~7 independent stretches of 11 dof fix it to ~0.05, a
    single pair of bins to ~0.15) and at 1 d (0.37, to ~0.1); g = gamma_dot / mu is
    anticorrelated with mu, and the draws carry that. Without blocks: the kernel model's
    diag(err) R diag(err). 4000 draws: a covariance's relative sampling error is ~
    sqrt(2 / 4000) = 2 %."""
    from continuum.xi_direct import DirectOptions, noise_draws, prepare_table

    rng = np.random.default_rng(11)
    blocked = prepare_table(read_field_profile(tables(tmp_path / "b", rng, cases=(ANNULAR,),
                                                      blocks=12)[0]), DirectOptions())
    plain = prepare_table(read_field_profile(tables(tmp_path / "k", rng, cases=(ANNULAR,))[0]),
                          DirectOptions())
    dg, dmu, dp = noise_draws(blocked, np.random.default_rng(0), 4000)
    bg, bmu, _ = blocked.block_dev
    nb = bg.shape[0]
    open_bins = np.flatnonzero(blocked.base_reason == "")
    own_var = (bg**2).sum(0) / (nb * (nb - 1))
    drawn_var = np.mean(dg**2, axis=0)
    assert drawn_var[open_bins] == pytest.approx(own_var[open_bins], rel=0.1)
    # full rank over the open bins (38 here), where the blocks' own covariance has nb - 1
    sv = np.linalg.svd(dg[:, open_bins] / np.sqrt(own_var[open_bins]), compute_uv=False)
    assert int(np.sum(sv > 1e-3 * sv[0])) == open_bins.size > 3 * (nb - 1)
    spacing = float(np.diff(blocked.profile.x)[0])
    width = blocked.profile.width
    for distance, tolerance in ((0.5, 0.08), (1.0, 0.15)):
        m = int(round(distance / spacing))
        k = open_bins[(open_bins + m <= open_bins[-1])]
        drawn = np.mean(dg[:, k] * dg[:, k + m], axis=0) / np.sqrt(drawn_var[k] * drawn_var[k + m])
        true = math.exp(-(m * spacing) ** 2 / (4 * width**2))
        assert np.mean(drawn) == pytest.approx(true, abs=tolerance), distance
    # g's anticorrelation with mu: the blocks' per-bin correlations averaged, as drawn
    per_bin = (bg * bmu).sum(0) / np.sqrt((bg**2).sum(0) * (bmu**2).sum(0))
    drawn_gmu = np.mean(dg * dmu, axis=0) / np.sqrt(drawn_var * np.mean(dmu**2, axis=0))
    assert np.mean(per_bin[open_bins]) < -0.3
    assert np.mean(drawn_gmu[open_bins]) == pytest.approx(np.mean(per_bin[open_bins]), abs=0.05)
    kg, _, kp = noise_draws(plain, np.random.default_rng(1), 4000)
    i = int(np.argmax(plain.profile.errors["g"] * (plain.base_reason == "")))
    assert np.mean(kg[:, i] ** 2) == pytest.approx(plain.cov_g[i, i], rel=0.08)
    assert np.mean(kg[:, i] * kg[:, i + 1]) == pytest.approx(plain.cov_g[i, i + 1], rel=0.08)
    assert abs(np.mean(kg[:, i] * kp[:, i])) < 0.06 * math.sqrt(plain.cov_g[i, i]
                                                                * plain.cov_p[i, i])


def test_direct_masks_take_the_point_errors_from_the_blocks(tmp_path):
    """The direct extraction's per-bin errors of g - g_loc and lap g (its masks, lap_g_err,
    xi_err) from a table's time blocks match their spread over seeds; the kernel model, with
    noise correlated over 1.5 d = 3 w, overstates lap g's error many times (smoother noise has
    far less curvature), masking resolvable points as lap_g_not_significant.

    Measured (seeds 400 .. 439, 20 blocks): median over the open bins of the spread over seeds /
    the mean reported variance: g - g_loc 0.92 (blocks), 1.06 (kernel); lap g 1.06 (blocks),
    0.062 (kernel). Each ratio's estimate from 40 seeds is good to about 1 / sqrt(20) = 22 % at
    one bin, less in the median over bins: blocks within 0.75 .. 1.33, the kernel model's lap g
    variance > 4 times the spread."""
    from continuum.xi_direct import DirectOptions, point_set, point_variances, prepare_table

    params = {"mu_s": TRUE["mu_s"], "b": TRUE["b"]}
    M, lap, blocks, kernel = [], [], [], []
    for seed in range(40):
        rng = np.random.default_rng(400 + seed)
        path = write_synthetic(ANNULAR, tmp_path / str(seed), 0.5, rng, NOISE, blocks=20,
                               noise_width=1.5)
        table = prepare_table(read_field_profile(path), DirectOptions())
        assert table.block_dev is not None
        points = point_set(table, "linear", params)
        M.append(points.M)
        lap.append(table.lap)
        blocks.append(point_variances(table, points))
        kernel.append(point_variances(table, points, "kernel"))
    open_ = table.base_reason == ""
    assert open_.sum() > 30
    for k, spread in enumerate((np.var(M, axis=0, ddof=1), np.var(lap, axis=0, ddof=1))):
        block_ratio = np.median(spread[open_] / np.mean([b[k] for b in blocks], 0)[open_])
        kernel_ratio = np.median(spread[open_] / np.mean([b[k] for b in kernel], 0)[open_])
        print(f"{'M lap'.split()[k]}: spread / variance {block_ratio:.3f} (blocks), "
              f"{kernel_ratio:.3f} (kernel)")
        assert 0.75 < block_ratio < 1.33
    assert kernel_ratio < 0.25  # lap g (the loop's last)
    # the masks use the blocks: fewer resolvable points are refused for lap g's error
    reason_blocks = masks_reasons(table, points, params)
    table.block_dev = None
    reason_kernel = masks_reasons(table, points, params)
    assert (np.sum(reason_blocks == "lap_g_not_significant")
            < np.sum(reason_kernel == "lap_g_not_significant"))


def masks_reasons(table, points, params):
    from continuum.xi_direct import DirectOptions, masks

    return masks(table, points, "linear", params, DirectOptions())[0]


def test_block_covariance_gives_the_spread_of_A_when_the_noise_outreaches_the_kernel(tmp_path):
    """Synthetic annulus (w = 0.5 d) made from 20 time blocks whose noise is correlated over
    s = 1.5 d = 3 w (exp(-dx^2 / 4 s^2); the real DEM noise's effective width at w = 0.5 d is
    1.2 - 1.7 d, docs/calibration.md), fields independent; the table's errors the blocks'
    standard errors. The kernel model (correlation over w) understates A's error; the
    empirical covariance of the blocks (the linearised block jackknife) gives the spread of A
    over seeds.

    Measured on these 40 seeds (400 .. 439; default fitted drive, A alone, law at its true
    values, 201 solver nodes; the errors pooled, field_profiles.pooled_errors): spread of A
    0.00560; rms block-C error 0.00608 (spread / error 0.92); rms kernel-C error 0.00508
    (1.10); 2-sigma coverage 37/40 (block C), 37/40 (kernel C); on seeds 300 .. 339: 0.00663,
    0.00632 (1.05), 0.00517 (1.28), 37/40 and 37/40. (With the blocks' errors bin by bin as
    weights the kernel-C error was smaller, 0.00455 and 0.00470: those weights favour the bins
    whose blocks agree by chance.) Thresholds: the spread's own estimate over 40 seeds is good
    to about 1 / sqrt(78) = 11 %, so spread / block error within 0.75 .. 1.33 (about 2.5 of
    those) and spread / kernel error > 1; the two errors come from the same tables, so their
    ratio is sharp: kernel / block < 0.9 (measured 0.84 and 0.82); block-C coverage >= 34 of
    40 (an interval of 94 % coverage -- a t-like interval from 20 blocks -- passes with
    probability 0.97)."""
    from continuum.xi_inverse import prepare_case

    params = {"mu_s": TRUE["mu_s"], "b": TRUE["b"]}
    opts = InverseOptions(nodes=201)
    values, block_err, kernel_err = [], [], []
    for seed in range(40):
        rng = np.random.default_rng(400 + seed)
        path = write_synthetic(ANNULAR, tmp_path / str(seed), 0.5, rng, NOISE, blocks=20,
                               noise_width=1.5)
        profile = read_field_profile(path)
        fit = fit_inverse([profile], "linear", params, opts=opts)
        assert fit["cases"]["annular"]["noise_covariance"] == "blocks"
        assert fit["cases"]["annular"]["n_blocks"] == 20
        values.append(fit["value"])
        block_err.append(fit["error_statistical"])
        kernel_err.append(fit["error_statistical_kernel"])
    # the empirical covariance of the error-weighted v: its diagonal is the table's own
    # (block) variance over the pooled one that weights the fit (field_profiles.pooled_errors)
    data = prepare_case(profile, opts)
    u = data.block_deviations
    n = u.shape[1] // 2
    raw = pd.read_csv(path)["v_err"].to_numpy()[data.used]
    pooled = profile.errors["v"][data.used]
    np.testing.assert_allclose(np.sum(u[:, :n] ** 2, axis=0) / (20 * 19), (raw / pooled) ** 2,
                               rtol=1e-6)
    assert np.mean((raw / pooled) ** 2) == pytest.approx(1.0, abs=0.1)
    assert np.std(raw / pooled) > 0.05  # the blocks' scatter that pooling takes out
    values, block_err, kernel_err = map(np.array, (values, block_err, kernel_err))
    spread = float(np.std(values, ddof=1))
    rms_block = float(np.sqrt(np.mean(block_err**2)))
    rms_kernel = float(np.sqrt(np.mean(kernel_err**2)))
    inside = int(np.sum(np.abs(values - TRUE["A"]) < 2 * block_err))
    inside_kernel = int(np.sum(np.abs(values - TRUE["A"]) < 2 * kernel_err))
    print(f"spread {spread:.5f}, block-C {rms_block:.5f}, kernel-C {rms_kernel:.5f}, "
          f"coverage {inside}/40 (kernel C {inside_kernel}/40)")
    assert abs(np.mean(values) - TRUE["A"]) < 3 * spread / np.sqrt(40)
    assert 0.75 < spread / rms_block < 1.33
    assert spread / rms_kernel > 1.0
    assert rms_kernel / rms_block < 0.9
    assert inside >= 34


def test_few_block_errors_are_pooled_and_the_interval_is_students(tmp_path):
    """Tables made from 6 time blocks (annulus + shear_gravity, w = 0.5 d, noise correlated over
    w): each bin's block error is a chi^2 draw with 5 dof from the same blocks as its value, so
    as a weight it understates the inverse fit's error (field_profiles.pooled_errors). Pooled
    over +-4 w on reading, the errors give an interval that holds, and a better estimate;
    interval_95 is Student's t with the blocks' Welch-Satterthwaite dof.

    Measured on these seeds (900 .. 939; 201 solver nodes): pooled 2 sigma 36/40, interval_95
    37/40, z spread 1.16, A spread 0.00363, rms error 0.00340; each bin's own errors 29/40,
    32/40, 1.61, 0.00409, 0.00270 (over 200 other seeds, pooled: 91.5 % and 94.5 %,
    docs/calibration.md). Thresholds: interval_95 covers >= 34 of 40 (a 94.5 % interval passes
    with probability 0.97); the paired numbers are sharp (the same tables): pooled errors
    > 1.1 times the bin-by-bin ones (1.26), the pooled estimate's spread below the other's,
    its 2-sigma coverage above it."""
    params = {"mu_s": TRUE["mu_s"], "b": TRUE["b"]}
    opts = InverseOptions(nodes=201)
    fits = {True: [], False: []}
    for seed in range(40):
        rng = np.random.default_rng(900 + seed)
        paths = [write_synthetic(c, tmp_path / str(seed), 0.5, rng, NOISE, blocks=6)
                 for c in (ANNULAR, GRAVITY)]
        for pool in (True, False):
            profiles = [read_field_profile(p, pool_errors=pool) for p in paths]
            fits[pool].append(fit_inverse(profiles, "linear", params, opts=opts))
    pooled, raw = fits[True], fits[False]
    assert pooled[0]["dof_statistical"] < 11  # two cases of 5 dof each
    low, high = pooled[0]["interval_95"]
    factor = stats.t.ppf(0.975, pooled[0]["dof"])
    assert (high - low) / 2 == pytest.approx(factor * pooled[0]["error"])

    def summary(fs):
        values = np.array([f["value"] for f in fs])
        errors = np.array([f["error"] for f in fs])
        inside_95 = sum(f["interval_95"][0] < TRUE["A"] < f["interval_95"][1] for f in fs)
        inside_2 = int(np.sum(np.abs(values - TRUE["A"]) < 2 * errors))
        return values.std(ddof=1), math.sqrt(np.mean(errors**2)), inside_2, inside_95

    spread_p, rms_p, in2_p, in95_p = summary(pooled)
    spread_r, rms_r, in2_r, in95_r = summary(raw)
    print(f"pooled: spread {spread_p:.5f}, rms error {rms_p:.5f}, 2 sigma {in2_p}/40, "
          f"95 % {in95_p}/40; bin by bin: {spread_r:.5f}, {rms_r:.5f}, {in2_r}/40, {in95_r}/40")
    assert in95_p >= 34
    assert rms_p > 1.1 * rms_r
    assert spread_p < spread_r and in2_p > in2_r


def held_wall_fluidity_fit(tmp_path, a_sigma: float):
    """A synthetic plane-shear run with wall fluidities 0.3 at both walls, and its per-run
    g_w fit with mu_s, b and A held at their true values, errors (0.004, 0.05, ``a_sigma``):
    (profile, held values, their covariance, the fit)."""
    from continuum.xi_inverse import fit_wall_fluidity

    plane = {**PLANE[2], "fluidity_bc": {"bottom": {"value": 0.3}, "top": {"value": 0.3}}}
    profile = read_field_profile(tables(tmp_path, np.random.default_rng(4), cases=(plane,))[0])
    held = {"mu_s": TRUE["mu_s"], "b": TRUE["b"], "A": TRUE["A"]}
    sigma = np.diag([0.004, 0.05, a_sigma]) ** 2
    fit = fit_wall_fluidity(profile, "linear", held,
                            held_cov={"params": ["mu_s", "b", "A"], "matrix": sigma.tolist()})
    return profile, held, sigma, fit


def test_wall_fluidity_errors_carry_the_held_law_and_A(tmp_path):
    """fit_wall_fluidity holds mu_s, b and A: their errors enter g_w's through the fit's
    implicit derivative (xi_inverse.held_gradients, the drive refitted too). On a synthetic
    plane-shear run with wall fluidities 0.3 the derivative matches re-fits at A +- 0.03 and
    mu_s +- 0.003 (central differences), and error_from_held is sqrt(g^T Sigma g)."""
    from continuum.xi_inverse import fit_wall_fluidity

    profile, held, sigma, fit = held_wall_fluidity_fit(tmp_path, a_sigma=0.04)
    assert fit["held"] == ["mu_s", "b", "A"]
    gradient = {}
    for name, step in (("mu_s", 0.003), ("b", 0.05), ("A", 0.03)):
        up = fit_wall_fluidity(profile, "linear", dict(held, **{name: held[name] + step}))
        down = fit_wall_fluidity(profile, "linear", dict(held, **{name: held[name] - step}))
        gradient[name] = {b: (up[b]["value"] - down[b]["value"]) / (2 * step)
                          for b in ("bottom", "top")}
    for b in ("bottom", "top"):
        g = np.array([gradient[n][b] for n in ("mu_s", "b", "A")])
        # measured dg_w/d(mu_s, b, A) = (-0.99, 0, 0.031): g_w moves with mu_s one for one,
        # and the held errors (0.0042) outweigh the statistical one (0.0026)
        assert g[0] < -0.5 and fit[b]["error_from_held"] > fit[b]["error_statistical"], g
        expected = math.sqrt(g @ sigma @ g)
        assert fit[b]["error_from_held"] == pytest.approx(expected, rel=0.1), b
        assert fit[b]["error"] == pytest.approx(math.hypot(fit[b]["error_statistical"],
                                                           fit[b]["error_from_held"]), rel=0.01)
        assert fit[b]["value"] == pytest.approx(0.3, rel=0.15)
        # the linearisation's check: re-fits 2 sigma along g_w's steepest held direction land
        # at g_w +- 2 error_from_held on each side (measured 0.3095 and 0.2927 at the bottom)
        assert fit[b]["held_linear"] is True
        for end in fit[b]["held_excursion"]:
            assert abs(end - fit[b]["value"]) / 2 == pytest.approx(fit[b]["error_from_held"],
                                                                   rel=0.1), (b, end)
        assert fit[b]["error_from_held_refit"] == pytest.approx(fit[b]["error_from_held"],
                                                                rel=0.1)
        low, high = sorted(fit[b]["held_excursion"])
        assert low < fit[b]["value"] < high


def test_wall_fluidity_flags_a_held_error_beyond_its_linear_range(tmp_path):
    """With A held at 0.55 +- 0.2 (2 sigma reaches A = 0.15) g_w is far from linear in A: the
    re-fits at -2 sigma give g_w = 0.54 where the tangent predicts 0.29 (measured: tangent
    0.0074, the -2 sigma side's half-excursion 0.12). The check says so (held_linear false, a
    note) and the wider side, not the tangent, enters g_w's error."""
    fit = held_wall_fluidity_fit(tmp_path, a_sigma=0.2)[3]
    for b in ("bottom", "top"):
        w = fit[b]
        assert w["held_linear"] is False and "not linear" in w["note"], w
        assert w["error_from_held_refit"] > 3 * w["error_from_held"], w
        assert w["error"] == pytest.approx(math.hypot(w["error_statistical"],
                                                      w["error_from_held_refit"]))
        assert max(w["held_excursion"]) > w["value"] + 4 * w["error_from_held"]


def test_held_linearity_catches_a_lopsided_interval():
    """The default campaign's plane_V2.0 top wall (2026-12-22): g_w = 0.652, tangent held error
    0.128, re-fits 1.050 at +2 sigma and 0.504 at -2 sigma. A quarter of their span (0.137)
    matches the tangent, yet the +2 sigma side moves 1.55 tangents per sigma and the -2 sigma
    side 0.58: lopsided, so not linear, and the wider side (0.199) is the held error. A
    symmetric pair within a few per cent of the tangent is linear."""
    from continuum.xi_inverse import held_linearity

    refit, linear = held_linearity([(1.050 - 0.652) / 2, (0.652 - 0.504) / 2], 0.128)
    assert linear is False
    assert refit == pytest.approx((1.050 - 0.652) / 2)
    assert abs(1.050 - 0.504) / 4 == pytest.approx(0.128, rel=0.1)  # the span alone passes
    refit, linear = held_linearity([(0.3085 - 0.30) / 2, (0.30 - 0.2918) / 2], 0.0042)
    assert linear is True and refit == pytest.approx(0.0042, rel=0.03)


def test_joint_wall_fluidity_flags_a_lopsided_law_part():
    """A jointly fitted g_w whose law re-fits move it 0.004 one way and 0.001 the other (against
    the symmetric 0.0025) is flagged, and the wider side, not the symmetric reading, enters its
    error; a symmetric one keeps the symmetric reading. The same for A
    (calibration.refit_law_part_of_A)."""
    from continuum.calibration import joint_wall_fluidity, refit_law_part_of_A

    inverse = {"fitted": {"A": 1.0, "g_w:r:top": 0.3, "g_w:r:bottom": 0.2},
               "covariance": {"params": ["A", "g_w:r:top", "g_w:r:bottom"],
                              "matrix": np.diag([1e-4, 9e-6, 9e-6]).tolist()},
               "covariance_from_local_law": {
                   "params": ["A", "g_w:r:top", "g_w:r:bottom"],
                   "matrix": np.diag([1e-6, 0.0025**2, 0.0025**2]).tolist(),
                   "one_sided": {"up": [1e-3, 0.004, 0.0026], "down": [1e-3, 0.001, 0.0024]},
                   "linear": [True, False, True]}}
    top = joint_wall_fluidity(inverse, "g_w:r:top")
    assert top["held_linear"] is False and "not linear" in top["note"]
    assert top["error_from_held"] == pytest.approx(0.004)
    assert top["error"] == pytest.approx(math.hypot(0.003, 0.004))
    bottom = joint_wall_fluidity(inverse, "g_w:r:bottom")
    assert bottom["held_linear"] is True and "note" not in bottom
    assert bottom["error"] == pytest.approx(math.hypot(0.003, 0.0025))
    # A the same way: lopsided re-fits flagged, the wider side in its error
    inverse["covariance_from_local_law"]["one_sided"]["up"][0] = 3e-3
    inverse["covariance_from_local_law"]["linear"][0] = False
    inverse |= {"value": 1.0, "error_statistical": 0.01, "error_from_local_law": 5e-3,
                "error": 0.0112, "dof_statistical": 9.0, "flags": []}
    refit_law_part_of_A(inverse)
    assert inverse["error_from_local_law"] == pytest.approx(3e-3)
    assert inverse["error_from_local_law_tangent"] == 5e-3
    assert inverse["error"] == pytest.approx(math.hypot(0.01, 3e-3))
    assert len(inverse["flags"]) == 1 and inverse["flags"][0].startswith("A is not linear")
    # its 95 % interval: Welch-Satterthwaite over the statistical part (9 dof) and the law's
    dof = (1e-4 + 9e-6) ** 2 / (1e-4**2 / 9)
    assert inverse["dof"] == pytest.approx(dof)
    low, high = inverse["interval_95"]
    assert (high - low) / 2 == pytest.approx(stats.t.ppf(0.975, dof) * inverse["error"])


def test_effective_dof_is_welch_satterthwaite():
    """Two equal variances of 5 dof each are a variance of 10 dof; one that dominates keeps its
    own; a known part (inf) adds variance but no scatter; all known: inf. The 95 % interval
    is Student's t of that dof (1.96 for a known error)."""
    from continuum.noise_correlation import effective_dof, interval_95

    assert effective_dof([1.0, 1.0], [5, 5]) == pytest.approx(10.0)
    assert effective_dof([1.0, 1e-6], [5, 5]) == pytest.approx(5.0, rel=1e-4)
    assert effective_dof([1.0, 1.0], [5, math.inf]) == pytest.approx(20.0)
    assert effective_dof([1.0], [math.inf]) == math.inf
    assert interval_95(1.0, 0.1, 5) == pytest.approx([1 - 0.25706, 1 + 0.25706], rel=1e-4)
    assert interval_95(1.0, 0.1, math.inf) == pytest.approx([1 - 0.19600, 1 + 0.19600],
                                                             rel=1e-4)


def test_pooled_block_covariance_recovers_a_stationary_correlation():
    """noise_correlation.pooled_block_covariance on blocks of noise with a known covariance
    (correlation exp(-D^2 / 4 w^2), w = 0.5, errors varying 1 -> 3 along 80 bins, g-like field
    anticorrelated -0.6 with a mu-like one): its diagonal is each bin's own block variance; it
    has full rank where the 6 blocks' own covariance has rank 5; averaged over 200 draws of the
    blocks its correlations at lags 0.5 and 1 (0.78 and 0.37) and the cross-correlation (-0.6)
    come back as 0.72, 0.32 and -0.57: the repair to a positive semi-definite matrix lowers
    them a little (0.76 at 0.5 before it); required within 0.07, 0.07 and 0.05. Bins that are
    not uniform give None (the caller falls back on the blocks' own covariance)."""
    from continuum.noise_correlation import pooled_block_covariance

    n, nb, width, spacing = 80, 6, 0.5, 0.25
    x = np.arange(n) * spacing
    corr = np.exp(-np.subtract.outer(x, x) ** 2 / (4 * width**2))
    sigma = np.linspace(1.0, 3.0, n)
    cross = -0.6
    joint = np.block([[corr, cross * corr], [cross * corr, corr]])
    root = np.linalg.cholesky(joint + 1e-10 * np.eye(2 * n))
    rng = np.random.default_rng(5)
    valid = np.ones(n, bool)
    lag2, lag4, lag0_cross = [], [], []
    for _ in range(200):
        noise = (rng.standard_normal((nb, 2 * n)) @ root.T) * np.tile(sigma, 2)
        devs = [noise[:, :n] - noise[:, :n].mean(0), noise[:, n:] - noise[:, n:].mean(0)]
        cov = pooled_block_covariance(devs, valid, x, 4 * width)
        own = np.concatenate([(d**2).sum(0) / (nb * (nb - 1)) for d in devs])
        assert np.diag(cov) == pytest.approx(own, rel=1e-9)
        sd = np.sqrt(np.diag(cov))
        rho = cov / np.outer(sd, sd)
        lag2.append(np.mean(np.diag(rho[:n, :n], 2)))
        lag4.append(np.mean(np.diag(rho[:n, :n], 4)))
        lag0_cross.append(np.mean(np.diag(rho[:n, n:])))
    assert np.linalg.matrix_rank(cov, tol=1e-8 * np.max(np.diag(cov))) > 10 * (nb - 1)
    assert np.mean(lag2) == pytest.approx(corr[0, 2], abs=0.07)
    assert np.mean(lag4) == pytest.approx(corr[0, 4], abs=0.07)
    assert np.mean(lag0_cross) == pytest.approx(cross, abs=0.05)
    x_uneven = x.copy()
    x_uneven[10] += 0.05
    assert pooled_block_covariance(devs, valid, x_uneven, 4 * width) is None
