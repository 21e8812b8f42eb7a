"""Tiny real DEM runs of every implemented geometry (LAMMPS), 2D and 3D, asserting physics.

Each case of tests/data/tiny_*.yaml below is run once per session (a few seconds each); the tests
check what must hold for any run: grain count and masses, contact forces adding up to the grain
forces, and each geometry's momentum balance (servo pressure, hydrostatic weight on the base,
wall friction carrying the weight). Rendering and bad-input tests need no LAMMPS.
"""

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from continuum.case import CaseError, load_case
from dem_inputs import render, run_case
from dem_inputs.dumps import frame_paths, read_dump

DATA = Path(__file__).parent / "data"
CASES = ["tiny_plane_shear_3d", "tiny_shear_gravity", "tiny_inclined_chute",
         "tiny_inclined_chute_3d", "tiny_vertical_chute", "tiny_annular", "tiny_annular_3d",
         "tiny_plane_shear_stress", "tiny_annular_stress"]
SERVO_WALL_TYPES = {"plane_shear": [3], "shear_gravity": [3], "vertical_chute": [3],
                    "inclined_chute": [], "annular_shear": [3]}  # equal-mass rigid servo walls
_RUNS: dict[str, Path] = {}
FAST_FLOWS = {"tiny_annular", "tiny_annular_3d", "tiny_plane_shear_stress",
              "tiny_annular_stress"}
# grains whose dumped force a fix adds to besides the contacts (stress-controlled inner ring)
DRIVEN_TYPES = {"tiny_annular_stress": [2]}


@pytest.fixture(scope="session")
def geometry_run(tmp_path_factory):
    from dem_inputs.engine import EngineError, find_lammps

    try:
        find_lammps()
    except EngineError as exc:
        pytest.skip(str(exc))

    def run(name: str) -> tuple[dict, dict, Path]:
        case = load_case(DATA / f"{name}.yaml")
        if name not in _RUNS:
            out = tmp_path_factory.mktemp("geometries") / name
            run_case(case, out, say=lambda line: None)
            _RUNS[name] = out
        out = _RUNS[name]
        return case, json.loads((out / "manifest.json").read_text()), out

    return run


def frames(run_dir: Path, kind: str):
    return [read_dump(p) for p in frame_paths(run_dir / "dumps", kind)]


# ---- every geometry --------------------------------------------------------------------------

@pytest.mark.dem
@pytest.mark.parametrize("name", CASES)
def test_run_completes_with_all_checks(geometry_run, name):
    case, m, out = geometry_run(name)
    assert m["status"] == "complete" and m["dimension"] == case["dimension"]
    # the 3D annular smoke run is too short for its informational (steady-state) torque_balance
    short = {"torque_balance"} if name == "tiny_annular_3d" else set()
    assert all(c["pass"] for k, c in m["checks"].items() if k not in short), m["checks"]
    assert m["checks"]["contact_force_balance"]["value"] < 1e-6
    assert len(frames(out, "atoms")) == len(frames(out, "contacts")) == case["run"]["dumps"]
    thermo = pd.read_csv(out / "thermo.csv")
    assert thermo["step"].is_unique and thermo["step"].iloc[-1] == m["steps"]["shear"]
    assert m["frame"]


@pytest.mark.dem
@pytest.mark.parametrize("name", CASES)
def test_grain_count_and_masses(geometry_run, name):
    case, m, out = geometry_run(name)
    dim = case["dimension"]
    ids0 = None
    for header, atoms in frames(out, "atoms"):
        assert header["count"] == m["n_grains"] == len(atoms)
        assert ids0 is None or set(atoms["id"]) == ids0
        ids0 = set(atoms["id"])
        servo = atoms["type"].isin(SERVO_WALL_TYPES[case["geometry"]])
        grains = atoms[~servo]
        d = 2 * grains["radius"]
        expected = math.pi * d**2 / 4 if dim == 2 else math.pi * d**3 / 6
        np.testing.assert_allclose(grains["mass"], expected, rtol=1e-10)
        if servo.any():  # rigid wall: one mass, the mean grain mass
            delta = case["grains"]["polydispersity"]
            mean = math.pi / 4 * (1 + delta**2 / 3) if dim == 2 else math.pi / 6 * (1 + delta**2)
            np.testing.assert_allclose(atoms.loc[servo, "mass"], mean, rtol=1e-10)
        if dim == 2:
            assert (atoms["z"] == 0).all() and (atoms["vz"] == 0).all()
        assert (atoms["type"] == 1).sum() == m["n_flow"]


@pytest.mark.dem
@pytest.mark.parametrize("name", CASES)
def test_contact_forces_add_up_to_grain_forces(geometry_run, name):
    """Per grain: sum of contact forces + m g (flowing grains) = LAMMPS total force."""
    case, m, out = geometry_run(name)
    g = {"shear_gravity": (0, -1, 0), "vertical_chute": (0, -1, 0)}.get(case["geometry"])
    gvec = np.zeros(3) if g is None else case["loading"]["gravity"] * np.array(g, float)
    if case["geometry"] == "inclined_chute":
        t = math.radians(case["domain"]["theta_deg"])
        gvec = np.array([math.sin(t), -math.cos(t), 0] if case["dimension"] == 2 else
                        [math.sin(t), 0, -math.cos(t)])
    for (_, atoms), (_, contacts) in zip(frames(out, "atoms"), frames(out, "contacts"),
                                         strict=True):
        atoms = atoms.set_index("id")
        # rapid flows (annular near the rotating ring, stress control) have fewer contacts
        assert len(contacts) > m["n_flow"] / (4 if name in FAST_FLOWS else 2)
        sums = np.zeros((len(atoms), 3))
        f = contacts[["fx", "fy", "fz"]].to_numpy()
        np.add.at(sums, atoms.index.get_indexer(contacts["id1"]), f)
        np.add.at(sums, atoms.index.get_indexer(contacts["id2"]), -f)
        flow = (atoms["type"] == 1).to_numpy()
        sums[flow] += atoms["mass"].to_numpy()[flow, None] * gvec
        keep = ~atoms["type"].isin(SERVO_WALL_TYPES[case["geometry"]]
                                   + DRIVEN_TYPES.get(name, [])).to_numpy()
        assert np.abs(sums[keep] - atoms[["fx", "fy", "fz"]].to_numpy()[keep]).max() < 1e-8
        # contacts are real overlaps (3D: branch vectors with a z part)
        r = atoms["radius"]
        dist = np.sqrt(contacts["dx"]**2 + contacts["dy"]**2 + contacts["dz"]**2)
        assert (dist <= r[contacts["id1"]].to_numpy() + r[contacts["id2"]].to_numpy()).all()
        if case["dimension"] == 3:
            assert np.abs(contacts["dz"]).max() > 0.3


# ---- per geometry ----------------------------------------------------------------------------

@pytest.mark.dem
def test_plane_shear_3d_servo_and_walls(geometry_run):
    case, m, out = geometry_run("tiny_plane_shear_3d")
    print("plane_shear 3D measured:", m["measured"])
    # the servo holds P within 3 % or 3 standard errors of this short run's mean (~0.03)
    servo = m["checks"]["pressure_servo"]
    assert servo["mean"] == m["measured"]["normal_stress_top"]
    assert abs(servo["mean"] - 1.0) < max(0.03, 3 * servo["standard_error"])
    assert servo["standard_error"] < 0.05
    assert m["measured"]["normal_stress_bottom"] == pytest.approx(1.0, abs=0.05)
    assert 0.2 < m["measured"]["mu_wall"] < 0.7
    assert m["W"] == 6 and m["measured"]["H_mean"] == pytest.approx(6.0, rel=0.1)
    W = case["domain"]["W"]
    for _, atoms in frames(out, "atoms"):
        top, bottom, flow = (atoms[atoms["type"] == t] for t in (3, 2, 1))
        np.testing.assert_allclose(top["vx"], 1.0, rtol=1e-12)
        assert (top["vz"] == 0).all() and np.ptp(top["y"]) < 1e-9
        assert (bottom["y"] == 0).all() and np.ptp(bottom["z"]) > 0.8 * W
        assert flow["z"].between(0, W).all() and flow["y"].between(0, top["y"].iloc[0]).all()
        assert np.abs(flow["omegax"]).max() > 0  # spheres rotate about every axis


@pytest.mark.dem
def test_shear_gravity_bottom_wall_carries_load_plus_weight(geometry_run):
    case, m, out = geometry_run("tiny_shear_gravity")
    meas = m["measured"]
    print("shear_gravity measured:", meas)
    _, atoms = frames(out, "atoms")[-1]
    flow = atoms[atoms["type"] == 1]
    weight = flow["mass"].sum() * case["loading"]["gravity"] / case["domain"]["L"]
    assert meas["weight_per_area"] == pytest.approx(weight, rel=1e-9)
    assert meas["normal_stress_top"] == pytest.approx(1.0, abs=0.02)
    assert meas["normal_stress_bottom"] - meas["normal_stress_top"] == pytest.approx(
        weight, rel=0.03)


@pytest.mark.dem
@pytest.mark.parametrize("name", ["tiny_inclined_chute", "tiny_inclined_chute_3d"])
def test_inclined_chute_base_carries_the_normal_weight(geometry_run, name):
    case, m, out = geometry_run(name)
    meas = m["measured"]
    print(f"{name} measured:", meas)
    dim, theta = case["dimension"], math.radians(case["domain"]["theta_deg"])
    normal = "y" if dim == 2 else "z"
    area = case["domain"]["L"] * (case["domain"]["W"] if dim == 3 else 1)
    _, atoms = frames(out, "atoms")[-1]
    flow = atoms[atoms["type"] == 1]
    weight_n = flow["mass"].sum() * math.cos(theta) / area
    assert meas["weight_normal_per_area"] == pytest.approx(weight_n, rel=1e-9)
    assert meas["base_normal_stress"] == pytest.approx(weight_n, rel=0.02)
    # the layer is about H deep, above the base, and flows downslope
    assert meas["surface_height"] == pytest.approx(case["domain"]["H"], rel=0.2)
    assert (flow[normal] > 0).all()
    assert meas["flow_rate"] > 0 and meas["velocity_mean_last"] > 0
    assert m["theta_deg"] == case["domain"]["theta_deg"] and normal in m["frame"]
    thermo = pd.read_csv(out / "thermo.csv")
    for c in "xn":  # the base force, derived from the flow's momentum, against its samples
        assert_matches_sampled(thermo, f"base_f{c}_per_area", f"base_f{c}_now")


def assert_matches_sampled(thermo: pd.DataFrame, derived: str, sampled: str) -> None:
    """The time mean of a wall force derived from the flow's momentum (the geometry's
    thermo_records) = the time mean of the same force sampled at the record steps (compute
    reduce), within 4 standard errors of the samples: an independent check of the derivation."""
    x = thermo[sampled]
    error = x.std() / np.sqrt(len(x))
    print(f"{derived}: {thermo[derived].mean():.4f}, sampled {x.mean():.4f} +- {error:.4f}")
    assert thermo[derived].mean() == pytest.approx(x.mean(), abs=4 * error)


@pytest.mark.dem
def test_vertical_chute_walls_carry_the_weight(geometry_run):
    """Impulse of walls + gravity between the first and last frames = change of the grains'
    momentum (exact); once the flow has arrested, the wall friction carries the weight."""
    case, m, out = geometry_run("tiny_vertical_chute")
    meas = m["measured"]
    print("vertical_chute measured:", meas)
    thermo = pd.read_csv(out / "thermo.csv")
    g, L = case["loading"]["gravity"], case["domain"]["L"]
    momentum, mass = {}, None
    for header, atoms in frames(out, "atoms"):
        flow = atoms[atoms["type"] == 1]
        momentum[header["step"]] = (flow["mass"] * flow["vy"]).sum()
        mass = flow["mass"].sum()
    s1, s2 = min(momentum), max(momentum)
    rows = thermo[(thermo["step"] > s1) & (thermo["step"] <= s2)]
    span = (s2 - s1) * m["dt"]
    wall_impulse = -(rows["left_fy_per_area"] + rows["right_fy_per_area"]).sum() * L \
        * m["thermo_every"] * m["dt"]
    assert wall_impulse - mass * g * span == pytest.approx(momentum[s2] - momentum[s1],
                                                           abs=1e-4 * mass * g * span)
    for c in "xy":
        assert_matches_sampled(thermo, f"left_f{c}_per_area", f"left_f{c}_now")
    assert meas["wall_force_over_weight_second_half"] == pytest.approx(1.0, abs=0.02)
    assert meas["shear_stress_left"] + meas["shear_stress_right"] == pytest.approx(
        2 * meas["weight_per_wall_area"], rel=0.05)
    assert meas["normal_stress_right"] == pytest.approx(1.0, abs=0.03)
    assert meas["normal_stress_left"] == pytest.approx(1.0, abs=0.05)
    assert meas["W_mean"] == pytest.approx(case["domain"]["W"], rel=0.05)
    assert meas["flow_rate"] > 0  # it flowed downward before arresting


# ---- rendering and bad input (no LAMMPS) -----------------------------------------------------

def test_3d_decks_have_spheres_and_no_enforce2d(tmp_path):
    params = render(load_case(DATA / "tiny_plane_shear_3d.yaml"), tmp_path)
    prepare = (tmp_path / "in.prepare.lammps").read_text()
    assert "dimension       3" in prepare and "enforce2d" not in prepare.replace(
        "# 3D: no enforce2d", "")
    assert "nve/sphere\n" in prepare and "4.0/3.0*PI*radius^3" in prepare and "@" not in prepare
    assert params["wall_area"] == 36 and params["boundary"] == "p f p"
    lines = (tmp_path / "data.initial").read_text().splitlines()
    assert "0 6 zlo zhi" in lines


def test_chute_frames_follow_the_coarsegrain_mapping(tmp_path):
    p2 = render(load_case(DATA / "tiny_inclined_chute.yaml"), tmp_path / "2d")
    p3 = render(load_case(DATA / "tiny_inclined_chute_3d.yaml"), tmp_path / "3d")
    assert p2["n"] == "y" and p3["n"] == "z"
    assert "vector 0.0 -1.0 0.0" in (tmp_path / "2d" / "in.prepare.lammps").read_text()
    t = math.radians(22)
    assert f"vector {math.sin(t):.12g} {-math.cos(t):.12g} 0" in (
        tmp_path / "2d" / "in.shear.lammps").read_text()


def test_missing_run_time_for_a_chute_is_one_line_error(tmp_path):
    case = load_case(DATA / "tiny_inclined_chute.yaml")
    del case["run"]["time"]
    with pytest.raises(CaseError, match=r"run\.time"):
        render(case, tmp_path / "run")
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("change, message", [
    ({"loading": {"pressure": 1.0, "shear_stress": 0.4}}, r"'loading\.shear_stress' = 0\.4"),
    ({"domain": {"r_inner": 5, "r_outer": 8}}, r"'domain\.r_outer' = 8: the gap"),
    ({"domain": {"r_inner": 1.5, "r_outer": 8}}, r"'domain\.r_inner' = 1\.5"),
])
def test_annular_bad_input_is_one_line_error_before_rendering(tmp_path, change, message):
    case = load_case(DATA / "tiny_annular.yaml")
    case.update(change)
    with pytest.raises(CaseError, match=message) as err:
        render(case, tmp_path / "run")
    assert "\n" not in str(err.value) and str(err.value).startswith("case")
    assert not (tmp_path / "run").exists()


def test_stress_control_without_a_duration_is_refused(tmp_path):
    case = load_case(DATA / "tiny_plane_shear_stress.yaml")
    del case["run"]["time"], case["material"]
    case["run"]["strain"] = 2.0
    with pytest.raises(CaseError, match=r"'loading\.shear_stress' = 0\.35: give run\.time"):
        render(case, tmp_path / "run")
    assert not (tmp_path / "run").exists()
    case["engine"] = "liggghts"  # same refusal (both engines have stress control)
    with pytest.raises(CaseError, match=r"'loading\.shear_stress' = 0\.35: give run\.time"):
        render(case, tmp_path / "run")
    assert not (tmp_path / "run").exists()


def test_annular_decks_are_centred_and_rotate_the_inner_ring(tmp_path):
    params = render(load_case(DATA / "tiny_annular.yaml"), tmp_path)
    shear = (tmp_path / "in.shear.lammps").read_text()
    prepare = (tmp_path / "in.prepare.lammps").read_text()
    assert "@" not in shear + prepare and "boundary        f f p" in prepare
    assert f"move rotate 0.0 0.0 0.0 0.0 0.0 1.0 {2 * math.pi / 0.1:.12g}" in shear
    lines = (tmp_path / "data.initial").read_text().splitlines()
    xlo, xhi = map(float, next(ln for ln in lines if ln.endswith("xlo xhi")).split()[:2])
    assert xlo == -xhi and params["R_initial"] >= 12
    assert params["n_wall"]["inner"] >= 2 * math.pi * 5 / 1.2


# ---- annular shear ---------------------------------------------------------------------------

def _polar(atoms):
    x, y = atoms["x"].to_numpy(), atoms["y"].to_numpy()
    return np.hypot(x, y), x, y


@pytest.mark.dem
def test_annular_rings_are_rigid(geometry_run):
    """Inner ring: every grain at r_inner, angular velocity and spin = wall_omega (roundoff);
    outer ring: one radius R(t) for all its grains, at fixed angles (no rotation)."""
    case, m, out = geometry_run("tiny_annular")
    omega, r_in = case["loading"]["wall_omega"], case["domain"]["r_inner"]
    angles0 = None
    for _, atoms in frames(out, "atoms"):
        inner = atoms[atoms["type"] == 2]
        r, x, y = _polar(inner)
        np.testing.assert_allclose(r, r_in, rtol=0, atol=1e-10)  # %.12g dumps
        np.testing.assert_allclose((x * inner["vy"] - y * inner["vx"]) / r**2, omega,
                                   rtol=1e-10)  # %.12g dumps
        np.testing.assert_allclose(inner["omegaz"], omega, rtol=1e-10)  # %.12g dumps
        outer = atoms[atoms["type"] == 3].sort_values("id")
        R, X, Y = _polar(outer)
        assert np.ptp(R) < 1e-9 and (outer["omegaz"] == 0).all()
        angles = np.arctan2(Y, X)
        assert angles0 is None or np.abs(angles - angles0).max() < 1e-9
        angles0 = angles
        flow_r = _polar(atoms[atoms["type"] == 1])[0]
        assert (flow_r > r_in).all() and (flow_r < R[0]).all()


@pytest.mark.dem
def test_annular_torque_and_pressure_balance(geometry_run):
    """Exact: change of the flowing grains' angular momentum = angular impulse of the rings (the
    dumps against thermo.csv, whose outer torque comes from the flow's angular momentum at the
    records); that outer torque also equals its samples at the records (compute reduce) within 4
    standard errors. Time means: outer pressure = P (servo, 3 %), T_inner = -T_outer within a few
    % and within 3 block standard errors, tau(r) = T / (2 pi r^2) on both rings."""
    from dem_inputs.steady_state import block_standard_error

    case, m, out = geometry_run("tiny_annular")
    meas = m["measured"]
    print("annular measured:", meas, m["checks"]["torque_outer_sampled"])
    thermo = pd.read_csv(out / "thermo.csv")
    assert m["checks"]["torque_outer_sampled"]["value"] < 4
    assert_matches_sampled(thermo, "torque_outer", "torque_outer_now")
    # angular momentum (orbital + spin) of the flowing grains in the dumps
    L = {}
    for header, atoms in frames(out, "atoms"):
        f = atoms[atoms["type"] == 1]
        L[header["step"]] = (f["mass"] * (f["x"] * f["vy"] - f["y"] * f["vx"])
                             + 0.5 * f["mass"] * f["radius"]**2 * f["omegaz"]).sum()
    s1, s2 = min(L), max(L)
    rows = thermo[(thermo["step"] > s1) & (thermo["step"] <= s2)]
    impulse = -(rows["torque_inner"] + rows["torque_outer"]).sum() * m["thermo_every"] * m["dt"]
    scale = rows["torque_inner"].abs().sum() * m["thermo_every"] * m["dt"]
    assert L[s2] - L[s1] == pytest.approx(impulse, abs=1e-4 * scale)
    P = case["loading"]["pressure"]
    assert meas["pressure_outer"] == pytest.approx(P, rel=0.03)
    T_in, T_out = meas["torque_inner"], meas["torque_outer"]
    total = thermo["torque_inner"] + thermo["torque_outer"]
    error = block_standard_error(total.to_numpy())
    print(f"T_inner {T_in:.3f} T_outer {T_out:.3f} sum {T_in + T_out:.3f} +- {error:.3f}")
    assert T_in < 0 < T_out  # the grains hold the inner ring back and drag the outer one
    assert abs(T_in + T_out) < 0.05 * abs(T_in) and abs(T_in + T_out) < 3 * error
    r_in, R = case["domain"]["r_inner"], meas["R_mean"]
    assert meas["shear_stress_inner"] == pytest.approx(-T_in / (2 * math.pi * r_in**2))
    assert meas["shear_stress_inner"] / meas["shear_stress_outer"] == pytest.approx(
        (R / r_in)**2, rel=0.05)
    assert meas["mu_wall"] == pytest.approx(
        -T_in / (2 * math.pi * r_in**2 * meas["pressure_outer"]))
    assert R == pytest.approx(case["domain"]["r_outer"], rel=0.05)
    assert m["wall_velocity"] == pytest.approx(case["loading"]["wall_omega"] * r_in)


@pytest.mark.dem
def test_annular_3d_is_a_periodic_annulus(geometry_run):
    case, m, out = geometry_run("tiny_annular_3d")
    print("annular 3D measured:", m["measured"])
    Lz = case["domain"]["L"]
    _, atoms = frames(out, "atoms")[-1]
    assert atoms["z"].between(0, Lz).all() and np.ptp(atoms.loc[atoms["type"] == 2, "z"]) > 0.5
    assert m["measured"]["pressure_outer"] == pytest.approx(1.0, rel=0.05)
    assert m["L"] == Lz and m["checks"]["torque_outer_sampled"]["pass"]


# ---- plane shear under stress control --------------------------------------------------------

@pytest.mark.dem
def test_plane_shear_stress_control(geometry_run):
    """The grains' mean shear stress on the top wall = the imposed one (3 %) and, exactly, = tau
    less the wall's momentum change per area and time; the wall velocity is measured and written
    as the manifest's wall_velocity; the wall stays rigid."""
    case, m, out = geometry_run("tiny_plane_shear_stress")
    meas = m["measured"]
    tau = case["loading"]["shear_stress"]
    print("plane shear stress control:", meas, "V", m["wall_velocity"])
    assert meas["shear_stress_top"] == pytest.approx(tau, rel=0.03)
    thermo = pd.read_csv(out / "thermo.csv")
    assert m["wall_velocity"] == pytest.approx(thermo["top_vx"].mean(), rel=1e-12)
    assert m["control"] == "stress" and m["wall_velocity"] > 0.2
    assert m["strain_rate_nominal"] == pytest.approx(m["wall_velocity"] / case["domain"]["H"])
    _, atoms = frames(out, "atoms")[-1]
    top = atoms[atoms["type"] == 3]
    assert np.ptp(top["vx"]) < 1e-9 and np.ptp(top["y"]) < 1e-9
    L, t = case["domain"]["L"], m["steps"]["shear"] * m["dt"]
    wall_momentum = top["mass"].sum() * (top["vx"].iloc[0] - m["wall_velocity_initial"])
    # sum over the records of the averaged force = the impulse over the phase
    mean_force = -thermo["top_fx_per_length"].mean() * L
    assert tau * L - mean_force == pytest.approx(wall_momentum / t, abs=2e-3 * tau * L)
    # the strain is the wall's displacement / H: mean velocity x time / H
    assert meas["strain"] == pytest.approx(m["wall_velocity"] * t / case["domain"]["H"],
                                           rel=1e-3)


# ---- annular shear under stress control -------------------------------------------------------

@pytest.mark.dem
def test_annular_stress_control(geometry_run):
    """Torque-driven inner ring: one rigid body about the axis (every grain at r_inner, one
    angular velocity = its spin), the grains' mean shear stress on it = the imposed tau (3 %)
    and, exactly, (applied - grains' torque) x time = the ring's angular momentum change; the
    measured rotation rate is the manifest's wall_omega, the strain its integral."""
    case, m, out = geometry_run("tiny_annular_stress")
    tau, r_in = case["loading"]["shear_stress"], case["domain"]["r_inner"]
    gap = case["domain"]["r_outer"] - r_in
    meas, body = m["measured"], m["inner_body"]
    print("annular stress control:", meas, "Omega", m["wall_omega"], "Omega_0",
          m["wall_omega_initial"])
    assert meas["shear_stress_inner"] == pytest.approx(tau, rel=0.03)
    assert m["control"] == "stress" and m["wall_omega"] > 0
    assert body["torque"] == pytest.approx(2 * math.pi * r_in**2 * tau)
    for _, atoms in frames(out, "atoms"):
        ring = atoms[atoms["type"] == 2]
        r, x, y = _polar(ring)
        np.testing.assert_allclose(r, r_in, rtol=0, atol=1e-10)
        spin = (x * ring["vy"] - y * ring["vx"]) / r**2
        assert np.ptp(spin) < 1e-9 * abs(spin.mean())
        np.testing.assert_allclose(ring["omegaz"], spin.mean(), rtol=1e-9)
    thermo = pd.read_csv(out / "thermo.csv")
    t = m["steps"]["shear"] * m["dt"]
    omega_end = thermo["inner_omega_max"].iloc[-1]  # instantaneous, at the last record
    impulse = (body["torque"] + meas["torque_inner"]) * t  # torque_inner: mean, every step
    assert impulse == pytest.approx(body["I_zz"] * (omega_end - m["wall_omega_initial"]),
                                    abs=2e-3 * body["torque"] * t)
    assert m["wall_omega"] == pytest.approx(thermo["inner_omega_mean"].mean(), rel=1e-12)
    assert m["wall_velocity"] == pytest.approx(m["wall_omega"] * r_in)
    assert m["measured_phase"]["strain"] == pytest.approx(m["wall_omega"] * t * r_in / gap,
                                                          rel=1e-9)
    assert np.all(np.diff(thermo["strain"]) > 0)
    # the local law's starting rate is the right size (the measured one within a factor 2)
    assert 0.5 < m["wall_omega"] / m["wall_omega_initial"] < 2


@pytest.mark.dem
def test_annular_stress_control_continues_from_its_restart(geometry_run, tmp_path):
    """A kill after frame 16 (restart at frame 10 with the rigid body's state beside it): --continue
    redoes frames 11..20 from shear.restart.<step> and shear.restart.<step>.rigid; the ring goes
    on at the rotation rate it had (continuous across the junction, the same as the uninterrupted
    run to round-off at the first record) and the strain is continuous."""
    import shutil

    from dem_inputs.runner import restart_files

    case, m, ref = geometry_run("tiny_annular_stress")
    every = m["dump_every"]
    assert [s for s, _ in restart_files(ref)] == [20 * every, 10 * every]
    assert (ref / f"shear.restart.{10 * every}.rigid").is_file()
    out = tmp_path / "killed"
    shutil.copytree(ref, out)
    (out / "manifest.json").unlink()
    for suffix in ("", ".rigid"):
        (out / f"shear.restart.{20 * every}{suffix}").unlink()
    for path in frame_paths(out / "dumps", "atoms") + frame_paths(out / "dumps", "contacts"):
        if int(path.name.split(".")[1]) > 16 * every:
            path.unlink()
    thermo = pd.read_csv(ref / "thermo.csv")
    thermo[thermo["step"] <= 16 * every].to_csv(out / "thermo.raw.csv", index=False)
    (out / "thermo.csv").unlink()
    manifest = run_case(case, out, say=lambda line: None, resume=True)
    assert manifest["status"] == "complete" and all(c["pass"] for c in manifest["checks"].values())
    assert manifest["continued_from"]["step"] == 10 * every
    assert f"infile shear.restart.{10 * every}.rigid" in (out / "in.continue.lammps").read_text()
    assert len(frame_paths(out / "dumps", "atoms")) == 20
    new = pd.read_csv(out / "thermo.csv")
    assert (new["step"] == thermo["step"]).all()
    junction = int(np.flatnonzero(new["step"] == 10 * every)[0])
    first, old_first = new.iloc[junction + 1], thermo.iloc[junction + 1]
    for column in ("inner_omega_mean", "torque_inner", "outer_r"):
        assert first[column] == pytest.approx(old_first[column], rel=1e-6), column
    np.testing.assert_allclose(new["strain"].iloc[:junction + 2],
                               thermo["strain"].iloc[:junction + 2], rtol=1e-6)
    assert manifest["measured_phase"]["strain"] == pytest.approx(
        m["measured_phase"]["strain"], rel=0.05)
