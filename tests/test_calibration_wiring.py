"""The calibration's wiring of the wall layers, the kinematic fluidity and the bootstrap
(continuum.calibration): on synthetic field tables made by the continuum solver with known
mu_s, b, A (and a known wall fluidity g_w, a known F(phi)), and on a small real DEM annulus.

* the kinematic fluidity F(phi) dv / d extends g into the creep zone of a wide annulus where
  the shear rate is below its error: the direct extraction uses more points there (marked
  ``kinematic g`` in xi.csv) and still returns A;
* wall layers in plane shear: the cosh fit's l equals the NGF xi of the run and A_wall = A, the
  per-run inverse fit returns the wall fluidity g_w that made the table;
* the parametric bootstrap's spread of mu_s, b, A, nu agrees with the reported errors; the
  block bootstrap of a real DEM table's time blocks agrees with its block-covariance error;
* with ``method='both'``, a method that refuses the tables is flagged and the other's A used;
* a small real DEM annulus gives a finite A with an interval by both methods.
"""

import json
import math
import subprocess
import sys
import warnings

import numpy as np
import pandas as pd
import pytest

from continuum.calibration import CalibrationError, calibrate
from continuum.calibration_synthetic import Noise, correlated_noise, synthetic_fields
from continuum.xi_inverse import InverseOptions

TRUE = {"mu_s": 0.31, "b": 0.9, "A": 0.55}
MATERIAL = {**TRUE, "phi": 0.8}
NOISE = Noise().scaled(0.5)  # 1 % shear-rate, 0.25 % stress errors per bin
PLANE = [{"name": f"plane{k}", "geometry": "plane_shear", "domain": {"H": 20},
          "loading": {"pressure": 1.0, "wall_velocity": v}, "material": MATERIAL}
         for k, v in enumerate((0.4, 1.0, 2.0))]
ANNULAR = {"name": "annular", "geometry": "annular_shear",
           "domain": {"r_inner": 20, "r_outer": 32},
           "loading": {"pressure": 1.0, "wall_omega": 0.025}, "material": MATERIAL}


def write_table(table: pd.DataFrame, meta: dict, folder, name: str):
    path = folder / name / "fields.csv"
    path.parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(path, index=False, float_format="%.10g")
    path.with_suffix(".json").write_text(json.dumps(meta, default=float))
    return path


def write_cases(folder, rng, cases, width=0.5, noise=NOISE, kinematic=None):
    """Synthetic tables of ``cases``; with ``kinematic = (a, phi_c)`` each table also gets a
    phi rising linearly across the gap (0.78 .. 0.82) and dv = g d / F(phi),
    F = a (phi_c - phi), from the noise-free g, with 1 % kernel-correlated errors."""
    paths = []
    for case in cases:
        table, meta = synthetic_fields(case, width, rng, noise)
        if kinematic is not None:
            clean, _ = synthetic_fields(case, width, None, noise)
            x = table[meta["coarse_graining"]["coordinate"]].to_numpy()
            lo, hi = meta["coarse_graining"]["span"]
            phi = 0.78 + 0.04 * (x - lo) / (hi - lo)
            dv = clean["g"].to_numpy() / (kinematic[0] * (kinematic[1] - phi))
            table["phi"] = phi
            table["dv"] = dv * (1.0 + 0.01 * correlated_noise(x, width, rng))
            table["dv_err"] = 0.01 * dv
        paths.append(write_table(table, meta, folder, case["name"]))
    return paths


def test_kinematic_g_extends_the_direct_extraction_into_the_creep_zone(tmp_path):
    """A wide annulus (gap 20 d) whose outer zone creeps: gamma_dot falls below twice its error
    (the 0.05 % of max floor) beyond r ~ 35. F(phi) = 5 (0.84 - phi) is recovered on the
    resolved bins (a, phi_c within 2 sigma); g_kin then replaces the unresolved g there, the
    direct extraction uses those bins (reason 'kinematic g' in xi.csv), its A stays within the
    kernel bias of the truth (+2.5 % at w = 0.5 d in the sheared zone, more deep in the creep
    zone where xi shrinks towards w) and the kinematic points follow xi = A d / sqrt|mu - mu_s|.
    """
    wide = {**ANNULAR, "domain": {"r_inner": 20, "r_outer": 40}}
    paths = write_cases(tmp_path, np.random.default_rng(1), (*PLANE, wide),
                        kinematic=(5.0, 0.84))
    with_kin = calibrate(paths, method="direct", xi_csv=tmp_path / "xi.csv")
    without = calibrate(paths, method="direct", kinematic_g=False,
                        xi_csv=tmp_path / "xi_measured.csv")
    kin = with_kin["kinematic"]
    print("F fit a", kin["a"], "+-", kin["a_err"], "phi_c", kin["phi_c"], "+-",
          kin["phi_c_err"], "creep", kin["creep_extent"]["annular"], "A",
          with_kin["A_direct"]["value"], "+-", with_kin["A_direct"]["error"],
          with_kin["A_direct"]["n_points"], "points; without", without["A_direct"]["value"],
          "+-", without["A_direct"]["error"], without["A_direct"]["n_points"])
    assert kin["available"] and kin["determined"]
    assert abs(kin["a"] - 5.0) < 2 * kin["a_err"] and abs(kin["phi_c"] - 0.84) < 2 * kin[
        "phi_c_err"]
    tail = kin["creep_extent"]["annular"]["tail"]
    assert tail is not None and tail["length"] > 2.0 and tail["from"] > 30.0
    extension = with_kin["A_direct"]["kinematic_g"]
    assert extension["n_points_used"] >= 10
    # (the g_kin bins also sharpen lap g of their measured neighbours: not exactly additive)
    assert with_kin["A_direct"]["n_points"] >= without["A_direct"]["n_points"] + 10
    assert without["A_direct"]["kinematic_g"]["n_bins"] == 0
    for cal in (with_kin, without):
        assert cal["A_direct"]["value"] == pytest.approx(TRUE["A"], rel=0.08)
    xi = pd.read_csv(tmp_path / "xi.csv")
    kin_points = xi[xi["reason"] == "kinematic g"]
    assert len(kin_points) == extension["n_points_used"] and (kin_points["used"] == 1).all()
    assert kin_points["coordinate"].min() > 30.0  # the creep zone, not the sheared one
    assert (kin_points["mu"] < TRUE["mu_s"]).all()
    model = TRUE["A"] / np.sqrt(np.abs(kin_points["mu"] - TRUE["mu_s"]))
    assert np.median(kin_points["xi"] / model) == pytest.approx(1.0, abs=0.12)
    assert "kinematic g" not in set(pd.read_csv(tmp_path / "xi_measured.csv")["reason"])


def test_kinematic_g_skipped_with_a_note_without_dv(tmp_path):
    paths = write_cases(tmp_path, np.random.default_rng(2), (*PLANE, ANNULAR))
    cal = calibrate(paths, method="direct")
    assert cal["kinematic"]["available"] is False and "dv" in cal["kinematic"]["note"]
    assert cal["A_direct"]["kinematic_g"]["n_bins"] == 0
    assert "not fitted" in cal["A_direct"]["kinematic_g"]["notes"]["all"]


def test_wall_layers_and_the_wall_fluidity_of_an_ngf_plane_shear(tmp_path):
    """A plane shear solved by NGF with a wall fluidity g_w = 0.4 at both walls (about 1.8 g_loc
    of its bulk) beside homogeneous runs (Neumann walls) and an annulus: the cosh wall-layer
    fit gives l = xi = A d / sqrt(mu_bulk - mu_s) (NGF at uniform stress is exactly the cosh
    profile) and A_wall = A within 2 sigma; the per-run inverse fit at the calibrated A gives
    g_w within 3 %, and g_w/g_loc = gamma_dot_w/gamma_dot_b; the homogeneous runs have no
    determined wall layer and g_w/g_loc = 1."""
    g_w = 0.4
    layer = {"name": "layer", "geometry": "plane_shear", "domain": {"H": 20},
             "loading": {"pressure": 1.0, "wall_velocity": 2.0}, "material": MATERIAL,
             "fluidity_bc": {"bottom": {"value": g_w}, "top": {"value": g_w}}}
    paths = write_cases(tmp_path, np.random.default_rng(4), (*PLANE, layer, ANNULAR))
    cal = calibrate(paths, local_cases=[c["name"] for c in PLANE])
    walls = cal["wall_layers"]
    assert set(walls["cases"]) == {"plane0", "plane1", "plane2", "layer"}
    fit = walls["cases"]["layer"]
    xi = TRUE["A"] / math.sqrt(fit["mu_bulk"] - TRUE["mu_s"])
    print("layer: l", fit["ell"], "+-", fit["ell_err"], "xi", xi, "R", fit["ratio"], "+-",
          fit["ratio_err"], "g_w", walls["wall_fluidity"]["layer"])
    assert fit["determined"] and abs(fit["ell"] - xi) < 2 * fit["ell_err"]
    scaling = walls["scaling"]
    assert [r["case"] for r in scaling["runs"]] == ["layer"]
    assert abs(scaling["A_wall"] - TRUE["A"]) < 2 * scaling["A_wall_err"]
    assert all(not walls["cases"][c["name"]]["determined"] for c in PLANE)
    ngf = walls["wall_fluidity"]["layer"]
    for boundary in ("bottom", "top"):
        assert ngf[boundary]["g_w"] == pytest.approx(g_w, rel=0.03)
        assert 0 < ngf[boundary]["g_w_err"] < 0.02
        assert ngf[boundary]["ratio"] == pytest.approx(fit["ratio"], rel=0.05)
        for case in PLANE:
            homogeneous = walls["wall_fluidity"][case["name"]][boundary]
            assert abs(homogeneous["ratio"] - 1.0) < 3 * homogeneous["ratio_err"] + 0.01
    assert ngf["I_bulk"] > 0 and "per-run" in ngf["source"]
    # the wall-layer case is informative for A (its walls are not Neumann): A from both
    assert set(cal["A_inverse"]["informative_cases"]) == {"layer", "annular"}
    assert cal["A"] == pytest.approx(TRUE["A"], rel=0.05)


def test_bootstrap_spread_agrees_with_the_reported_errors(tmp_path):
    """The parametric bootstrap (each table resampled from its error columns with the kernel
    correlation, every fit repeated) against the linearised errors: the ratio of the
    bootstrap standard deviation to the reported error within 0.6 .. 1.6 for mu_s, b, A (both
    methods), nu and g_w. 20 replicates (the ratio itself is known to ~16 %)."""
    paths = write_cases(tmp_path, np.random.default_rng(0), (*PLANE, ANNULAR))
    cal = calibrate(paths, bootstrap=20, bootstrap_seed=3,
                    inverse_options=InverseOptions(scan_points=21, nodes=201))
    boot = cal["bootstrap"]
    print({k: round(v, 3) for k, v in boot["ratio"].items()})
    assert boot["n_replicates"] == 20 and boot["n_failed"] == 0
    for key in ("mu_s", "b", "A", "A_direct", "A_inverse", "nu"):
        assert key in boot and boot["reported"][key] > 0, key
        assert 0.6 <= boot["ratio"][key] <= 1.6, (key, boot[key], boot["reported"][key])
    g_w = [k for k in boot["ratio"] if k.startswith("g_w:")]
    assert len(g_w) == 2 * len(PLANE)
    assert all(0.6 <= boot["ratio"][k] <= 1.6 for k in g_w), boot["ratio"]
    assert boot["disagree"] == []
    assert len(boot["samples"]["A"]) == 20
    # the bootstrap mean sits on the estimate (no bias beyond the spread)
    assert abs(boot["mean"]["A"] - cal["A"]) < 2 * boot["A"]
    with pytest.raises(CalibrationError, match="--bootstrap 1"):
        calibrate(paths, bootstrap=1)


def test_both_methods_one_refused_is_flagged_and_the_other_used(tmp_path):
    """Errors a hundred times larger: the direct extraction finds no resolvable lap g; with
    method 'both' the inverse fit's A is used and the refusal is flagged (explicit methods
    still raise, test_calibration_nonlocal)."""
    rng = np.random.default_rng(3)
    noisy = write_cases(tmp_path, rng, (ANNULAR,), noise=Noise().scaled(100))
    cal = calibrate(noisy, fixed={"mu_s": 0.31, "b": 0.9})
    assert cal["A_method"] == "inverse" and "A_direct" not in cal
    assert "no resolvable lap g" in cal["A_refused"]["direct"]
    assert any("direct extraction refused" in f for f in cal["A_flags"])
    assert math.isfinite(cal["A"]) and cal["A_err"] > 0


def test_unsteady_table_left_out_of_the_inverse_fit_with_a_flag(tmp_path):
    """A table whose averaging window is not steady (fields.json window.steady false, as the
    coarse graining writes for a run too short to reach a steady state) is left out of the
    inverse fit with a note and a flag, and its bins are masked 'unsteady_window' in the direct
    extraction; A comes from the others (here the gravity-free annulus)."""
    gravity = {"name": "gravity", "geometry": "shear_gravity", "domain": {"H": 30},
               "loading": {"pressure": 1.0, "gravity": 0.1, "wall_velocity": 1.0},
               "material": MATERIAL}
    paths = write_cases(tmp_path, np.random.default_rng(6), (*PLANE, ANNULAR, gravity))
    meta_path = paths[-1].with_suffix(".json")
    meta = json.loads(meta_path.read_text())
    meta["window"] = {"start": 0.0, "end": 1.0, "frames": 10, "steady": False}
    meta_path.write_text(json.dumps(meta))
    cal = calibrate(paths, xi_csv=tmp_path / "xi.csv")
    assert list(cal["A_inverse"]["excluded"]) == ["gravity"]
    assert "window.steady is false" in cal["A_inverse"]["excluded"]["gravity"]
    assert any("inverse fit without gravity" in f for f in cal["A_flags"])
    assert "gravity" not in cal["A_inverse"]["cases"]
    xi = pd.read_csv(tmp_path / "xi.csv")
    assert set(xi.loc[xi["case"] == "gravity", "reason"]) <= {"unsteady_window", "empty_or_nan"}
    assert cal["A"] == pytest.approx(TRUE["A"], rel=0.05)


def test_cli_bootstrap_and_options(tmp_path):
    paths = [str(p) for p in write_cases(tmp_path, np.random.default_rng(5), (*PLANE, ANNULAR))]
    out = tmp_path / "cal" / "calibration.json"
    cmd = [sys.executable, "-m", "continuum", "calibrate", *paths, "--out", str(out),
           "--method", "inverse", "--no-kinematic-g"]
    done = subprocess.run(cmd + ["--bootstrap", "3"], capture_output=True, text=True,
                          check=False)
    assert done.returncode == 0, done.stderr
    cal = json.loads(out.read_text())
    assert cal["bootstrap"]["n_replicates"] == 3 and cal["bootstrap"]["A"] > 0
    assert "bootstrap (3 replicates, 0 failed)" in done.stdout
    assert {"cases", "scaling", "wall_fluidity"} <= set(cal["wall_layers"])
    assert cal["kinematic"]["available"] is False
    bad = subprocess.run(cmd + ["--bootstrap", "1"], capture_output=True, text=True,
                         check=False)
    assert bad.returncode == 2 and "--bootstrap 1" in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1


@pytest.mark.dem
def test_real_dem_annulus_gives_A_by_both_methods(long_annular_run, tmp_path):
    """The tiny DEM annulus (tests/data/long_annular.yaml: rings at r = 5 and 12, ~300 disks,
    strain 5), coarse-grained with a narrow kernel (w = 0.5 d, 56 bins: at w = 1 d only 12
    bins lie away from the walls and the direct method refuses): a finite A with an interval
    by the direct extraction and by the inverse fit. The local law is held at mu_s = 0.26,
    b = 0.9 (2D disks, friction 0.4; one annulus cannot fit it): the test is about measuring
    A. Single case: the inverse fit is flagged so; the two A are compared in A_comparison."""
    from coarsegrain.pipeline import coarse_grain, write_fields
    from continuum.case import load_case

    case = load_case(long_annular_run / "case.yaml")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        table, meta = coarse_grain([long_annular_run], case, kernel="gaussian", width=0.5,
                                   bins=56)
    path, _ = write_fields(table, meta, tmp_path / "fields.csv")
    cal = calibrate([path], fixed={"mu_s": 0.26, "b": 0.9}, xi_csv=tmp_path / "xi.csv")
    print("direct", cal["A_direct"]["value"], "+-", cal["A_direct"]["error"],
          cal["A_direct"]["n_points"], "points; inverse", cal["A_inverse"]["value"], "+-",
          cal["A_inverse"]["error"], "; flags", cal["A_flags"])
    for key in ("A_direct", "A_inverse"):
        value, error = cal[key]["value"], cal[key]["error"]
        assert 0.05 < value < 3.0 and 0 < error < 0.5 * value and math.isfinite(error), key
    assert cal["A_direct"]["n_points"] >= 3
    assert not cal["A_inverse"].get("at_bound", False)
    assert cal["A_inverse"]["single_case"] is True
    assert cal["A"] == cal["A_inverse"]["value"] and cal["A_method"] == "inverse"
    assert "A_comparison" in cal


@pytest.mark.dem
def test_block_bootstrap_of_a_real_dem_table(long_annular_run, tmp_path):
    """The tiny DEM annulus (long_annular_run) coarse-grained at w = 0.5 d, 56 bins, with its
    time blocks (5 blocks of 8 frames: the window holds 41 frames): A's error from the blocks'
    empirical covariance (the linearised block jackknife), and ``--bootstrap`` resamples the
    blocks (kind ``block``) and re-fits. Measured (law held at mu_s = 0.26, b = 0.9, inverse
    fit, seed 1): A = 0.758, block-C error 0.172, kernel-C error 0.116; bootstrap spread over
    the test's 20 replicates 0.202 (1.17 times the block-C error), over 30 replicates 0.253
    (1.47: with 5 blocks A's error is 23 % of A
    and the fit is not linear over it; and a spread from 5 blocks is itself good to about
    sqrt(1 / (2 x 4)) = 35 %). Stated factor: the spread within 0.5 .. 2.5 times the block-C
    error; replicates centred on the table's A within 3 spreads / sqrt(N)."""
    from coarsegrain.pipeline import coarse_grain_widths, write_fields
    from continuum.case import load_case

    case = load_case(long_annular_run / "case.yaml")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        [(table, meta, blocks)] = coarse_grain_widths(
            [long_annular_run], case, kernel="gaussian", widths=[0.5], bins=56, blocks=True)
    path, _ = write_fields(table, meta, tmp_path / "fields.csv", blocks)
    cal = calibrate([path], fixed={"mu_s": 0.26, "b": 0.9}, method="inverse", bootstrap=20,
                    bootstrap_seed=1)
    inverse, boot = cal["A_inverse"], cal["bootstrap"]
    nb = meta["coarse_graining"]["blocks"]
    print("A", inverse["value"], "block-C", inverse["error_statistical"], "kernel-C",
          inverse["error_statistical_kernel"], "bootstrap", boot["A"], boot["ratio"])
    assert nb >= 5 and boot["kind"] == "block" and boot["n_blocks"] == {case["name"]: nb}
    assert inverse["cases"][case["name"]]["noise_covariance"] == "blocks"
    assert inverse["cases"][case["name"]]["n_blocks"] == nb
    assert boot["n_failed"] == 0 and len(boot["samples"]["A"]) == 20
    error = inverse["error_statistical"]
    assert 0 < error < 0.5 * inverse["value"]
    assert boot["reported"]["A"] == pytest.approx(inverse["error"])
    assert 0.5 < boot["A"] / error < 2.5
    assert abs(boot["mean"]["A"] - inverse["value"]) < 3 * boot["A"] / math.sqrt(20)
