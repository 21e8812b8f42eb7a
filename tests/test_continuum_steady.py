"""Steady continuum solver: convergence, analytic solutions, limits and input errors.

Every test prints the numbers it asserts (run with ``pytest -s`` to see them).
"""

from __future__ import annotations

import copy
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.special import ive, kve

from continuum import solve
from continuum.case import CaseError, load_case
from continuum.io import read_profile
from continuum.operators import NEUMANN, BoundaryCondition, solve_screened_poisson

DATA = Path(__file__).parent / "data"
ROOT = Path(__file__).parent.parent

PLANE = {
    "name": "plane", "geometry": "plane_shear",
    "material": {"mu_s": 0.3, "b": 0.8, "A": 0.6},
    "domain": {"H": 20.0}, "loading": {"pressure": 1.0, "wall_velocity": 0.5},
}
ANNULAR = {
    "name": "annulus", "geometry": "annular_shear",
    "material": {"mu_s": 0.3819, "b": 0.9377, "A": 0.48},
    "domain": {"r_inner": 25.0, "r_outer": 45.0}, "loading": {"pressure": 1.0, "wall_omega": 1e-4},
}
CHUTE = {
    "name": "chute", "geometry": "inclined_chute",
    "material": {"mu_s": 0.3, "b": 0.8, "A": 0.6, "phi": 0.6},
    "domain": {"H": 30.0, "theta_deg": math.degrees(math.atan(0.4))}, "loading": {"gravity": 1.0},
}


def variant(base: dict, **sections) -> dict:
    case = copy.deepcopy(base)
    for section, values in sections.items():
        if isinstance(values, dict):
            case.setdefault(section, {}).update(values)
        else:
            case[section] = values
    return case


def orders(errors: list[float]) -> np.ndarray:
    """Observed orders for grids refined by 2 each time."""
    return np.log2(np.array(errors[:-1]) / np.array(errors[1:]))


# --- discretisation ----------------------------------------------------------------------------

@pytest.mark.parametrize("polar", [False, True], ids=["cartesian", "polar"])
@pytest.mark.parametrize("bc", ["neumann", "dirichlet"])
def test_manufactured_solution_second_order(polar, bc):
    low, high = (1.0, 2.0) if polar else (0.0, 1.0)

    def exact(x):  # dg/dx = 0 at both ends, so it also satisfies the Neumann problem
        return 2.0 + np.cos(np.pi * (x - low))

    def laplacian(x):
        second = -np.pi**2 * np.cos(np.pi * (x - low))
        first = -np.pi * np.sin(np.pi * (x - low))
        return second + (first / x if polar else 0.0)

    errors = []
    for n in (41, 81, 161, 321, 641):
        x = np.linspace(low, high, n)
        a = (x - 0.5 * (low + high)) ** 2 + 0.05  # |mu - mu_s|-like, near zero mid-gap
        k = 0.1 * (1.0 + x)
        f = exact(x) - k * laplacian(x) / a
        if bc == "neumann":
            bcs = (NEUMANN, NEUMANN)
        else:
            bcs = (BoundaryCondition("dirichlet", exact(x[0])),
                   BoundaryCondition("dirichlet", exact(x[-1])))
        g = solve_screened_poisson(x, a, k, f, *bcs, polar=polar)
        errors.append(float(np.max(np.abs(g - exact(x)))))
    measured = orders(errors)
    print(f"\nmanufactured {'polar' if polar else 'cartesian'} {bc}: max errors {errors}, "
          f"orders {np.round(measured, 3)}")
    assert np.all(np.abs(measured[-2:] - 2.0) < 0.1)


def test_velocity_controlled_wall_stress_is_grid_independent():
    wall_mu = [solve(ANNULAR, nodes=n).solver["wall_mu"] for n in (101, 201, 401, 801, 1601)]
    changes = np.abs(np.diff(wall_mu))
    measured = orders(list(changes))
    print(f"\nannular wall mu vs nodes: {wall_mu}, orders of the changes {np.round(measured, 3)}")
    assert np.all(np.abs(measured - 2.0) < 0.2)
    assert changes[-1] / wall_mu[-1] < 1e-5


def test_annular_velocity_profile_converges_second_order():
    profiles = {n: solve(ANNULAR, nodes=n).table for n in (201, 401, 801, 1601)}
    ref = profiles[1601]
    errors = [float(np.max(np.abs(profiles[n].v.values - ref.v.values[:: (1600 // (n - 1))])))
              for n in (201, 401, 801)]
    measured = orders(errors)
    print(f"\nannular v self-convergence errors {errors}, orders {np.round(measured, 3)}")
    assert np.all(measured > 1.8)


# --- limits and analytic solutions -------------------------------------------------------------

def test_plane_shear_local_uniform_shear_rate_obeys_the_law():
    for material in ({"mu_s": 0.3, "b": 0.8}, {"mu_s": 0.3, "mu_2": 0.6, "I_0": 0.3}):
        case = copy.deepcopy(PLANE)
        case["material"] = material
        profile = solve(case, model="local", nodes=101)
        rate = 0.5 / 20.0
        inertial = rate * 1.0 * math.sqrt(1.0 / 1.0)
        if "b" in material:
            expected_mu = 0.3 + 0.8 * inertial
        else:
            expected_mu = 0.3 + 0.3 / (0.3 / inertial + 1.0)
        mu_w = profile.solver["wall_mu"]
        print(f"\nplane local {material}: gamma_dot range {profile.table.gamma_dot.min()!r} .. "
              f"{profile.table.gamma_dot.max()!r}, wall mu {mu_w!r} (law {expected_mu!r})")
        np.testing.assert_allclose(profile.table.gamma_dot, rate, rtol=1e-12)
        np.testing.assert_allclose(profile.table.I, inertial, rtol=1e-12)
        assert abs(mu_w - expected_mu) < 1e-12
        np.testing.assert_allclose(profile.table.v, rate * profile.table.y, atol=1e-12)


def test_plane_shear_nonlocal_neumann_equals_local_and_negative_speed_flips():
    local = solve(PLANE, model="local", nodes=51)
    nonlocal_ = solve(variant(PLANE, loading={"wall_velocity": -0.5}), nodes=51)
    print(f"\nplane: local wall mu {local.solver['wall_mu']!r}, "
          f"nonlocal {nonlocal_.solver['wall_mu']!r}")
    assert abs(local.solver["wall_mu"] - nonlocal_.solver["wall_mu"]) < 1e-12
    np.testing.assert_allclose(nonlocal_.table.v, -local.table.v, atol=1e-12)


def test_nonlocal_tends_to_local_as_A_vanishes():
    local = solve(ANNULAR, model="local", nodes=4001)
    speed = 1e-4 * 25.0
    gaps = []
    for amplitude in (1e-1, 1e-2, 1e-3):
        profile = solve(variant(ANNULAR, material={"A": amplitude}), nodes=4001)
        gaps.append(float(np.max(np.abs(profile.table.v - local.table.v)) / speed))
    print(f"\nA -> 0: max |v_nonlocal - v_local| / V = {gaps}")
    assert gaps[0] > 3 * gaps[1] > 9 * gaps[2]
    assert gaps[-1] < 0.02
    exact_zero = solve(variant(ANNULAR, material={"A": 0.0}), nodes=401)
    local_401 = solve(ANNULAR, model="local", nodes=401)
    assert exact_zero.solver["wall_mu"] == pytest.approx(local_401.solver["wall_mu"], rel=1e-12)


def test_creeping_zone_decays_exponentially_in_plane_shear():
    mu, mu_s, amplitude, height = 0.2, 0.3, 0.6, 20.0
    case = variant(PLANE, loading={"pressure": 1.0, "shear_stress": mu},
                   fluidity_bc={"bottom": {"value": 1.0}, "top": "neumann"})
    case["loading"].pop("wall_velocity")
    xi = amplitude / math.sqrt(mu_s - mu)
    errors = []
    for n in (251, 501, 1001):
        table = solve(case, nodes=n).table
        y = table.y.values
        exact_g = np.cosh((height - y) / xi) / np.cosh(height / xi)
        exact_v = (mu * xi * (np.sinh(height / xi) - np.sinh((height - y) / xi))
                   / np.cosh(height / xi))
        errors.append(float(max(np.max(np.abs(table.g - exact_g)),
                                np.max(np.abs(table.v - exact_v)))))
        assert np.all(table.g_loc == 0.0)
        np.testing.assert_allclose(table.xi, xi, rtol=1e-12)
    measured = orders(errors)
    print(f"\ncreep (cosh) max errors of g and v: {errors}, orders {np.round(measured, 3)}")
    assert errors[-1] < 1e-5 and np.all(np.abs(measured - 2.0) < 0.1)


def test_creeping_zone_decays_as_modified_bessel_in_annular_shear():
    mu_s, amplitude, r_in, r_out = 0.3819, 0.48, 25.0, 45.0
    case = variant(ANNULAR, loading={"pressure": 1.0, "shear_stress": 1e-12},
                   fluidity_bc={"inner": {"value": 1.0}, "outer": "zero"})
    case["loading"].pop("wall_omega")
    xi = amplitude / math.sqrt(mu_s)  # mu ~ 1e-12: xi uniform to 1e-12
    errors = []
    for n in (501, 1001, 2001):
        table = solve(case, nodes=n).table
        s = table.r.values / xi
        s_out = r_out / xi
        # g = c_i I0(r/xi) + c_k K0(r/xi), g(r_in) = 1, g(r_out) = 0 (scaled: no overflow)
        shape = (ive(0, s) / ive(0, s_out) * np.exp(s - s_out)
                 - kve(0, s) / kve(0, s_out) * np.exp(s_out - s))
        exact = shape / shape[0]
        errors.append(float(np.max(np.abs(table.g - exact))))
    measured = orders(errors)
    print(f"\ncreep (modified Bessel), xi = {xi:.4f}, r_in = {r_in}: max |g - exact| = {errors}, "
          f"orders {np.round(measured, 3)}; g at mid-gap {table.g.values[1000]:.6e} vs "
          f"{exact[1000]:.6e}")
    assert errors[-1] < 5e-6 and np.all(np.abs(measured - 2.0) < 0.1)


def test_annular_creep_is_rate_independent_at_slow_driving():
    shapes = {}
    for omega in (1e-5, 1e-6, 1e-7):
        profile = solve(variant(ANNULAR, loading={"wall_omega": omega}), nodes=801)
        shapes[omega] = profile.table.v.values / (omega * 25.0)
    step_1 = np.max(np.abs(shapes[1e-5] - shapes[1e-6]))
    step_2 = np.max(np.abs(shapes[1e-6] - shapes[1e-7]))
    local = solve(variant(ANNULAR, loading={"wall_omega": 1e-7}), model="local", nodes=801)
    creep_far = shapes[1e-7][400]  # mid-gap, where mu < mu_s
    print(f"\nrate independence: max change of v/V per decade {step_1:.4f}, {step_2:.4f}; "
          f"mid-gap v/V nonlocal {creep_far:.4e}, local {local.table.v.values[400]:.1e}")
    assert step_2 < 0.01 and step_2 < 0.6 * step_1  # converges to one shape as V -> 0
    assert creep_far > 1e-4 and local.table.v.values[400] == 0.0


def test_local_inclined_chute_is_bagnold():
    profile = solve(CHUTE, model="local", nodes=4001)
    table = profile.table
    inertial = (0.4 - 0.3) / 0.8
    cos_theta = math.cos(math.atan(0.4))
    exact = ((2.0 / 3.0) * inertial * math.sqrt(0.6 * cos_theta)
             * (30.0**1.5 - (30.0 - table.z) ** 1.5))
    error = np.max(np.abs(table.v - exact)) / exact.max()
    print(f"\nBagnold: surface v {table.v.values[-1]:.8f} vs {exact.values[-1]:.8f}, "
          f"max relative error {error:.2e}")
    assert error < 1e-5
    np.testing.assert_allclose(table.I, inertial, rtol=1e-12)


def test_local_vertical_chute_matches_the_plug_flow_integral():
    case = {"name": "vc", "geometry": "vertical_chute",
            "material": {"mu_s": 0.3, "b": 0.8, "phi": 0.6},
            "domain": {"W": 20.0}, "loading": {"pressure": 10.0, "gravity": 1.0}}
    table = solve(case, model="local", nodes=2001).table
    slope = 0.6 * 1.0 / 10.0  # mu = slope |x|
    x_c = 0.3 / slope
    rate_scale = math.sqrt(10.0)
    depth = np.clip(10.0 - np.abs(table.x), 0.0, 10.0 - x_c)
    # v(x) = integral from the wall of rate_scale (slope |x'| - mu_s) / b over |x'| > x_c
    exact = rate_scale / 0.8 * (slope * (10.0**2 - (10.0 - depth) ** 2) / 2 - 0.3 * depth)
    error = np.max(np.abs(table.v - exact)) / exact.max()
    print(f"\nvertical chute local: centre v {table.v.values[1000]:.6f} vs "
          f"{exact.values[1000]:.6f}, "
          f"max relative error {error:.2e}")
    assert error < 1e-6
    assert table.v.values[0] == 0.0 and table.v.values[-1] == 0.0


def test_shear_gravity_local_follows_the_law_pointwise():
    case = {"name": "sg", "geometry": "shear_gravity",
            "material": {"mu_s": 0.3, "b": 0.8, "A": 0.6, "phi": 0.6},
            "domain": {"H": 20.0}, "loading": {"pressure": 1.0, "gravity": 0.05,
                                               "wall_velocity": 0.2}}
    table = solve(case, model="local", nodes=1001).table
    expected_p = 1.0 + 0.6 * 0.05 * (20.0 - table.y)
    np.testing.assert_allclose(table.p, expected_p, rtol=1e-14)
    np.testing.assert_allclose(table.tau, table.tau.values[-1], rtol=1e-12)
    law_rate = np.sqrt(table.p) * np.maximum(table.mu - 0.3, 0.0) / 0.8
    np.testing.assert_allclose(table.gamma_dot, law_rate, rtol=1e-12, atol=1e-15)
    print(f"\nshear_gravity local: top v {table.v.values[-1]!r}, flowing fraction "
          f"{np.mean(table.gamma_dot > 0):.3f}")
    assert abs(table.v.values[-1] - 0.2) < 1e-12
    nonlocal_ = solve(case, nodes=1001).table
    assert abs(nonlocal_.v.values[-1] - 0.2) < 1e-12 and nonlocal_.v.values[1] > 0


def test_plasticity_limits():
    plane = solve(PLANE, model="plasticity", nodes=101)
    np.testing.assert_allclose(plane.table.gamma_dot, 0.5 / 20.0, rtol=1e-12)
    assert plane.solver["wall_mu"] == 0.3
    annulus = solve(ANNULAR, model="plasticity", nodes=101)
    v = annulus.table.v.values
    print(f"\nplasticity: plane gamma_dot {plane.table.gamma_dot.values[0]!r}; "
          f"annulus v[:3] {v[:3]}, "
          f"band {annulus.solver['band']}")
    assert v[0] == pytest.approx(25.0 * 1e-4, rel=1e-12) and np.all(v[1:] == 0.0)
    assert annulus.table.yielded.sum() == 1


# --- the command line ------------------------------------------------------------------------

def run_cli(*args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "continuum", *map(str, args)], cwd=ROOT,
                          capture_output=True, text=True)


def test_henann_kamrin_example_runs_from_the_cli(tmp_path):
    out = tmp_path / "henann.csv"
    result = run_cli("solve", DATA / "henann_annular_nograv.yaml", "--out", out)
    assert result.returncode == 0, result.stderr
    profile = read_profile(out)
    table, solver = profile.table, profile.meta["solver"]
    print(f"\nHenann & Kamrin: wall mu {solver['wall_mu']:.6f}, torque/height "
          f"{solver['wall_torque']:.6f} N, v_wall {table.v.values[0]:.6e} m/s, "
          f"v at r = 70 mm {np.interp(0.07, table.r, table.v):.3e} m/s")
    assert table.v.values[0] == pytest.approx(3.3672e-3 * 0.060, rel=1e-10)
    assert table.v.values[-1] == 0.0 and np.all(np.diff(table.v) <= 0)
    assert 0.3819 < solver["wall_mu"] < 0.45
    assert list(table.columns[:10]) == ["r", "v", "g", "g_loc", "xi", "gamma_dot", "mu", "p",
                                        "tau", "I"]
    assert profile.meta["case"]["name"] == "henann_annular_nograv"


def test_cli_calibration_and_dem_fields_override(tmp_path):
    case_path = tmp_path / "plane.yaml"
    case_path.write_text(json.dumps(PLANE))  # JSON is YAML
    calibration = tmp_path / "calibration.json"
    calibration.write_text(json.dumps({"mu_s": 0.25, "mu_s_err": 0.01, "b": 1.2, "b_err": 0.1,
                                       "A": 0.5, "A_err": 0.1}))
    fields = tmp_path / "fields.csv"
    fields.write_text("y,v\n0,0\n")
    (tmp_path / "fields.json").write_text(json.dumps(
        {"geometry_measured": {"H": 18.0, "wall_velocity": 0.36}}))
    out = tmp_path / "p.csv"
    result = run_cli("solve", case_path, "--out", out, "--model", "local", "--nodes", 51,
                     "--calibration", calibration, "--dem-fields", fields)
    assert result.returncode == 0, result.stderr
    profile = read_profile(out)
    print(f"\noverrides: wall mu {profile.meta['solver']['wall_mu']!r}, H {profile.table.y.max()}")
    assert profile.table.y.max() == 18.0
    assert profile.meta["solver"]["wall_mu"] == pytest.approx(0.25 + 1.2 * 0.36 / 18.0, rel=1e-12)


@pytest.mark.parametrize("args, message", [
    (["--model", "nonlocal"], "material.A"),
    (["--model", "plasticity"], "plasticity"),
])
def test_cli_bad_input_is_one_line(tmp_path, args, message):
    case = variant(CHUTE)
    case["material"].pop("A")
    path = tmp_path / "c.yaml"
    path.write_text(json.dumps(case))
    result = run_cli("solve", path, "--out", tmp_path / "p.csv", *args)
    print(f"\n{result.stderr.strip()}")
    assert result.returncode == 2 and message in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("case, model, message", [
    (variant(PLANE, material={"mu_s": 0.5, "mu_2": 0.4, "I_0": 0.3, "b": None}), "local", "mu_2"),
    (variant(PLANE, material={"A": None}), "nonlocal", "material.A"),
    (variant(CHUTE, domain={"theta_deg": 15.0}), "local", "no steady flow"),
    (variant(CHUTE, domain={"theta_deg": 15.0}), "nonlocal", "no steady flow"),
    (variant(CHUTE, material={"phi": None}), "local", "material.phi"),
    (variant(CHUTE, material={"b": None, "mu_2": 0.35, "I_0": 0.3}), "local", "mu_2"),
    (variant(PLANE, loading={"wall_velocity": 0.0}), "nonlocal", "nonzero"),
    (variant(PLANE), "viscous", "model"),
])
def test_bad_input_raises_case_error(case, model, message):
    material = case["material"]
    for key in [k for k, v in material.items() if v is None]:
        material.pop(key)
    with pytest.raises(CaseError, match=message) as info:
        solve(case, model=model, nodes=51)
    print(f"\n{info.value}")


@pytest.mark.parametrize("case", [
    variant(CHUTE, domain={"theta_deg": 15.0}),  # tan 15 deg = 0.268 < mu_s: below repose
    {**variant(PLANE, loading={"pressure": 1.0, "shear_stress": 0.29}),  # tau / p < mu_s
     "loading": {"pressure": 1.0, "shear_stress": 0.29}},
])
@pytest.mark.parametrize("model", ["local", "nonlocal"])
def test_static_ok_writes_the_static_prediction(case, model):
    """A load below mu_s everywhere: refused by default; with static_ok the model's own
    prediction, rest (v = g = gamma_dot = 0 at every node, the stresses still the load's),
    flagged solver.static with the reason."""
    with pytest.raises(CaseError, match="no steady flow"):
        solve(case, model=model, nodes=51)
    profile = solve(case, model=model, nodes=51, static_ok=True)
    cols = profile.columns
    assert profile.solver["static"] is True and "no steady flow" in profile.solver["note"]
    for name in ("v", "g", "gamma_dot"):
        assert np.all(cols[name] == 0), name
    assert np.all(cols["mu"] < case["material"]["mu_s"]) and np.all(cols["p"] >= 0)
    if case["geometry"] == "plane_shear":
        np.testing.assert_allclose(cols["tau"] / cols["p"], 0.29, rtol=1e-12)


def test_example_case_file_is_valid():
    case = load_case(DATA / "henann_annular_nograv.yaml")
    assert case["loading"]["wall_omega"] == 3.3672e-3


VERTICAL = {"name": "vc2", "geometry": "vertical_chute",
            "material": {"mu_s": 0.3, "b": 0.8, "A": 0.6, "phi": 0.6},
            "domain": {"W": 30.0}, "loading": {"pressure": 10.0, "gravity": 1.0},
            "fluidity_bc": {"left": "zero", "right": "neumann"}}


def test_vertical_chute_zero_stress_plane_by_no_slip_at_both_walls():
    from continuum.case import validate_case
    from continuum.geometries import make_geometry
    from continuum.rheology import material_from_case
    from continuum.steady import fluidity

    # equal conditions: the root find (forced) lands on the centre
    case = validate_case({**VERTICAL, "fluidity_bc": {"left": "zero", "right": "zero"}})
    material = material_from_case(case, "nonlocal")
    geometry = make_geometry(case, material)
    x = geometry.coordinates(1001)
    x0 = geometry.balance(x, lambda s: s.mu * fluidity(geometry, material, "nonlocal", x, s)[0],
                          force=True)
    assert abs(x0) < 1e-10 * 30.0
    # unequal conditions: converged x0 off centre, v = 0 at both walls
    profile = solve(VERTICAL, nodes=1001)
    table, solver = profile.table, profile.solver
    x0 = solver["zero_stress_plane"]
    print(f"\nvertical chute zero/neumann: x0 = {x0:.10f}, v(W/2)/max v = "
          f"{solver['right_wall_velocity_relative']:.2e}, wall mu {solver['wall_mu_left']:.6f} / "
          f"{solver['wall_mu_right']:.6f}")
    assert 0.1 < x0 < 2.0
    assert table.v.values[0] == 0.0 and abs(table.v.values[-1]) < 1e-12 * table.v.max()
    slope = 0.6 * 1.0 / 10.0
    np.testing.assert_allclose(table.mu, slope * np.abs(table.x - x0), rtol=1e-12, atol=1e-15)
    assert solver["wall_mu_left"] == pytest.approx(slope * (15.0 + x0), rel=1e-12)
    assert table.v.idxmax() == np.argmin(np.abs(table.x - x0))  # fastest at the zero-stress plane
    # mirror symmetry: swapping the conditions mirrors the profile
    swapped = solve({**VERTICAL, "fluidity_bc": {"left": "neumann", "right": "zero"}}, nodes=1001)
    assert swapped.solver["zero_stress_plane"] == pytest.approx(-x0, rel=1e-9)
    scale = table.v.max()
    assert np.max(np.abs(swapped.table.v.values[::-1] - table.v.values)) < 1e-9 * scale
    # x0 converges with the grid, second order
    coarse = solve(VERTICAL, nodes=501).solver["zero_stress_plane"]
    fine = solve(VERTICAL, nodes=2001).solver["zero_stress_plane"]
    ratio = (coarse - x0) / (x0 - fine)
    print(f"x0 at 501 / 1001 / 2001 nodes: {coarse:.8f} {x0:.8f} {fine:.8f}, ratio {ratio:.3f}")
    assert 3.8 < ratio < 4.2 and abs(x0 - fine) < 1e-4


def test_vertical_chute_unequal_local_value_condition_is_ignored_by_local():
    # the local model has no boundary layers: unequal conditions still give the centre
    profile = solve(VERTICAL, model="local", nodes=1001)
    assert abs(profile.solver["zero_stress_plane"]) < 1e-9


# --- the solver's own root finder and CSV writer, against scipy's and pandas' -------------------

JOP_PLANE = variant(PLANE, material={"mu_s": 0.3, "mu_2": 0.6, "I_0": 0.4, "A": 0.6, "b": None})


@pytest.mark.parametrize("case, model", [
    (PLANE, "nonlocal"), (PLANE, "local"), (ANNULAR, "nonlocal"), (JOP_PLANE, "nonlocal"),
    (VERTICAL, "nonlocal")])
def test_solution_by_brent_equals_solution_by_scipy_brentq(monkeypatch, case, model):
    """continuum.roots.brent in the velocity control and the vertical chute's balance gives the
    profile that scipy.optimize.brentq (same tolerances) gives, to round-off: 1e-12 relative to
    each column's largest value; xi = A d / sqrt|mu - mu_s| pointwise to 1e-12 times its condition
    number mu / (2 |mu - mu_s|) (the vertical chute's x0 is a root to 1e-13 W, and mu crosses mu_s
    inside the layer: xi there amplifies the last bits of x0)."""
    from scipy.optimize import brentq

    import continuum.geometries.vertical_chute as vertical_chute
    import continuum.steady as steady

    case = copy.deepcopy(case)
    if case["material"].get("b", 0) is None:
        del case["material"]["b"]
    ours = solve(case, model=model, nodes=801)

    def by_scipy(f, low, high, xtol, rtol, maxiter):
        return brentq(f, low, high, xtol=xtol, rtol=rtol, maxiter=maxiter), 0

    monkeypatch.setattr(steady, "brent", by_scipy)
    monkeypatch.setattr(vertical_chute, "brent", by_scipy)
    reference = solve(case, model=model, nodes=801)
    key = "zero_stress_plane" if case["geometry"] == "vertical_chute" else "wall_mu"
    print(f"\n{case['name']} {model}: {key} brent {ours.solver[key]!r}, brentq "
          f"{reference.solver[key]!r}")
    assert list(ours.columns) == list(reference.columns)
    assert ours.solver[key] == pytest.approx(reference.solver[key], rel=1e-13, abs=1e-14)
    for name, column in reference.columns.items():
        finite = np.isfinite(column)
        assert np.array_equal(np.isfinite(ours.columns[name]), finite), name
        gap = np.abs(ours.columns[name][finite] - column[finite])
        if name == "xi":
            mu = reference.columns["mu"][finite]
            condition = mu / (2.0 * np.abs(mu - case["material"]["mu_s"]))
            assert np.all(gap <= 1e-12 * np.maximum(1.0, condition) * column[finite]), name
        else:
            assert np.max(gap) <= 1e-12 * np.max(np.abs(column[finite])), name


def test_brent_finds_roots_as_scipy_brentq_within_the_tolerance():
    from scipy.optimize import brentq

    from continuum.roots import RTOL_MIN, RootError, brent

    functions = [(lambda x: x**3 - 2 * x - 5, 2.0, 3.0), (lambda x: math.exp(x) - 10, 0.0, 5.0),
                 (lambda x: math.tan(x) - x, 4.0, 4.7), (lambda x: (x - 0.3) ** 5, 0.0, 1.0),
                 (lambda x: math.cos(x) - x, 0.0, 1.0), (lambda x: x - 1e-9, -1.0, 1.0)]
    for f, low, high in functions:
        for xtol in (1e-15, 2e-12):
            root, calls = brent(f, low, high, xtol=xtol, rtol=RTOL_MIN, maxiter=200)
            reference = brentq(f, low, high, xtol=xtol, rtol=RTOL_MIN, maxiter=200)
            assert abs(root - reference) <= 2 * (xtol + RTOL_MIN * abs(reference)), (root, f)
            assert calls < 150
    with pytest.raises(RootError, match="same sign"):
        brent(lambda x: x * x + 1.0, -1.0, 1.0)


@pytest.mark.parametrize("case, model", [(PLANE, "plasticity"), (ANNULAR, "nonlocal"),
                                         (CHUTE, "local")])
def test_profile_csv_equals_pandas_to_csv_byte_for_byte(tmp_path, case, model):
    """write_profile writes the columns without pandas, as DataFrame.to_csv(index=False,
    float_format="%.12g") would (integers: plasticity's yielded; inf: xi, I)."""
    import pandas as pd

    from continuum.io import FLOAT_FORMAT, write_profile

    profile = solve(case, model=model, nodes=301)
    write_profile(profile, tmp_path / "p.csv")
    expected = pd.DataFrame(profile.columns).to_csv(index=False, float_format=FLOAT_FORMAT)
    assert (tmp_path / "p.csv").read_text() == expected
    assert FLOAT_FORMAT == "%.12g"
