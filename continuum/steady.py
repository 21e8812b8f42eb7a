"""Steady 1D solutions of the three models: nonlocal (NGF), local mu(I) and plasticity.

For a given load the stress field (mu, p) follows from momentum balance (the geometry module),
hence so do g_loc and the cooperativity length, and the steady NGF equation

    |mu - mu_s| (g - g_loc) = A^2 d^2 shape(mu) lap(g)

is a linear problem for g (operators.solve_screened_poisson). Then gamma_dot = mu g and v follows by
integrating gamma_dot from the no-slip walls. Velocity control finds the wall stress ratio by
Brent's method (:func:`continuum.roots.brent`) on the driven wall's speed, which grows
monotonically with it.

``solve(case, model, nodes)`` returns a :class:`Profile` (the contract's columns as numpy arrays,
a DataFrame of them on demand, and the metadata written beside it). Equations, units and signs:
docs/continuum.md. The module imports numpy only: pandas when a profile's ``table`` is asked for,
``scipy.linalg`` when the first nonlocal problem is solved (:mod:`continuum.operators`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from continuum.geometries import FlowGeometry, StressField, make_geometry
from continuum.operators import NEUMANN, BoundaryCondition, solve_screened_poisson
from continuum.options import DEFAULT_NODES, MODELS
from continuum.rheology import JopLaw, Material, material_from_case
from continuum.roots import RTOL_MIN, brent
from granular_case.case import CaseError, validate_case

_YIELD_TOLERANCE = 1e-12  # relative: a node with mu >= mu_s (1 - tol) is yielded (plasticity)

UNITS = ("the case's own consistent units: lengths as domain and material.d, density as "
         "material.rho_s, stress as loading.pressure (or rho_s g d); time from them "
         "(reduced DEM units: d = rho_s = 1)")


@dataclass
class Profile:
    """A steady profile: ``columns`` (name -> array, one value per node, in the contract's order)
    and ``meta`` (case, model, solver, units)."""

    columns: dict[str, np.ndarray]
    meta: dict = field(default_factory=dict)

    @property
    def table(self):
        """The columns as a new ``pandas.DataFrame`` (pandas is imported then); changes to it do
        not reach the profile: change ``columns``."""
        import pandas as pd

        return pd.DataFrame(self.columns)

    @property
    def solver(self) -> dict:
        return self.meta["solver"]

    def write(self, path) -> None:
        from continuum.io import write_profile

        write_profile(self, path)


@dataclass
class _State:
    stress: StressField
    g: np.ndarray
    g_loc: np.ndarray
    shear_rate: np.ndarray
    v: np.ndarray


# --- the fluidity problem ----------------------------------------------------------------------

def boundary_condition(spec, g_loc_at_wall: float) -> BoundaryCondition:
    """Map a case ``fluidity_bc`` entry (neumann | zero | gloc | {value: x}) to the operator's."""
    if isinstance(spec, dict):
        return BoundaryCondition("dirichlet", float(spec["value"]))
    if spec == "neumann":
        return NEUMANN
    if spec == "zero":
        return BoundaryCondition("dirichlet", 0.0)
    if spec == "gloc":
        return BoundaryCondition("dirichlet", float(g_loc_at_wall))
    raise CaseError(f"fluidity_bc = {spec!r}: must be neumann, zero, gloc or {{value: number}}")


def fluidity(geometry: FlowGeometry, material: Material, model: str, x: np.ndarray,
             stress: StressField) -> tuple[np.ndarray, np.ndarray]:
    """(g, g_loc) at the nodes for a known stress field."""
    g_loc = material.local_fluidity(stress.mu, stress.p)
    if model == "local" or material.A == 0.0:
        return g_loc, g_loc  # A = 0: the NGF equation is the local law (no boundary layer)
    bc = geometry.case["fluidity_bc"]
    low_name, high_name = geometry.boundaries
    g = solve_screened_poisson(
        x,
        a=np.abs(stress.mu - material.mu_s),
        k=material.stiffness(stress.mu),
        f=g_loc,
        low=boundary_condition(bc[low_name], g_loc[0]),
        high=boundary_condition(bc[high_name], g_loc[-1]),
        polar=geometry.polar,
    )
    return g, g_loc


def _state(geometry, material, model, x, wall_mu) -> _State:
    stress = geometry.stress(x, wall_mu)
    g, g_loc = fluidity(geometry, material, model, x, stress)
    shear_rate = stress.mu * g
    return _State(stress, g, g_loc, shear_rate, geometry.velocity(x, shear_rate))


def balance_walls(geometry: FlowGeometry, material: Material, model: str,
                  x: np.ndarray) -> None:
    """Geometries whose stress field depends on the flow (vertical_chute with unequal wall
    conditions: the plane of zero shear stress) set it here, by no slip at both walls."""
    if hasattr(geometry, "balance"):
        geometry.balance(x, lambda stress: stress.mu * fluidity(geometry, material, model, x,
                                                                stress)[0])


def check_below_mu_2(geometry: FlowGeometry, material: Material, x: np.ndarray,
                     wall_mu: float | None) -> None:
    """A fixed load reaching mu_2 of Jop's law has no steady flow: name the key that sets it."""
    mu_max = material.law.mu_max()
    top = float(np.max(geometry.stress(x, wall_mu).mu))
    if top >= mu_max:
        raise CaseError(
            f"case '{geometry.case['name']}': {geometry.drive_description()} gives mu = "
            f"{top:.6g} >= material.mu_2 = {mu_max}: Jop's law has no steady flow there "
            "(accelerating); lower the load or raise mu_2")


# --- velocity control --------------------------------------------------------------------------

def _find_wall_mu(geometry, material, model, x, speed: float) -> tuple[float, int]:
    """Wall stress ratio whose driven-wall speed equals ``speed`` (> 0); (wall_mu, evaluations)."""
    calls = 0

    def mismatch(wall_mu: float) -> float:
        nonlocal calls
        calls += 1
        v = _state(geometry, material, model, x, wall_mu).v
        return v[geometry.driven_end] / speed - 1.0

    mu_s = material.mu_s
    low = 0.0  # no stress, no shear rate: mismatch = -1
    if isinstance(material.law, JopLaw):
        gap = material.law.mu_2 - mu_s
        candidates = (mu_s + gap * (1.0 - 2.0**-k) for k in range(1, 60))
    else:
        candidates = (mu_s * (1.0 + 0.05 * 2.0**k) for k in range(60))
    for high in candidates:
        if mismatch(high) > 0.0:
            break
        low = high
    else:
        raise CaseError(f"case '{geometry.case['name']}': {geometry.drive_description()} is not "
                        "reached by any admissible wall stress of this material")
    wall_mu, _ = brent(mismatch, low, high, xtol=1e-15, rtol=RTOL_MIN, maxiter=200)
    return wall_mu, calls


def _signed_speed(geometry: FlowGeometry) -> float:
    speed = geometry.imposed_speed()
    if speed == 0.0:
        raise CaseError(f"case '{geometry.case['name']}': {geometry.drive_description()}: "
                        "must be nonzero (a still wall gives no flow to solve)")
    return speed


# --- plasticity --------------------------------------------------------------------------------

def _plasticity(geometry, material, x) -> tuple[_State, dict]:
    """The b -> 0 limit of the local law: flow only where mu = max mu = mu_s, spread uniformly."""
    name = geometry.case["name"]
    if not geometry.wall_driven:
        raise CaseError(
            f"case '{name}': --model plasticity has no steady flow on {geometry.name} "
            f"({geometry.drive_description()}): static if below material.mu_s = {material.mu_s}, "
            "accelerating if above; use --model local or nonlocal"
        )
    if "shear_stress" in geometry.loading:
        raise CaseError(
            f"case '{name}': --model plasticity under loading.shear_stress has no steady flow "
            "(static below mu_s, accelerating above, undetermined at mu_s); use "
            "loading.wall_velocity / wall_omega (velocity control)"
        )
    speed = _signed_speed(geometry)
    stress = geometry.stress(x, material.mu_s)
    yielded = stress.mu >= material.mu_s * (1.0 - _YIELD_TOLERANCE)
    unit_rate = yielded.astype(float)
    unit_v = geometry.velocity(x, unit_rate)
    shear_rate = unit_rate * abs(speed) / unit_v[geometry.driven_end]
    v = geometry.velocity(x, shear_rate) * math.copysign(1.0, speed)
    g = shear_rate / stress.mu
    info = {"yielded_nodes": int(yielded.sum()),
            "band": "resolved" if yielded.sum() > 1 else "subgrid (put in the wall cell)"}
    report = {**geometry.wall_report(material.mu_s), **info}
    return _State(stress, g, g.copy(), shear_rate, v), report


# --- the public entry point --------------------------------------------------------------------

def solve(case: dict, model: str = "nonlocal", nodes: int = DEFAULT_NODES,
          static_ok: bool = False) -> Profile:
    """Steady profile of ``case`` under ``model`` (nonlocal | local | plasticity).

    A stress- or gravity-loaded case that keeps mu <= mu_s everywhere (and imposes no boundary
    fluidity) has no flowing steady state: CaseError, or with ``static_ok`` the static profile
    (v = 0, g = gamma_dot = 0: the model's prediction that the material is at rest), its
    ``solver.static`` true and ``solver.note`` saying why."""
    if model not in MODELS:
        raise CaseError(f"model = {model!r}: must be one of {', '.join(MODELS)}")
    if isinstance(nodes, bool) or not isinstance(nodes, int | np.integer) or nodes < 3:
        raise CaseError(f"nodes = {nodes!r}: must be an integer >= 3")
    case = validate_case(case)
    material = material_from_case(case, model)
    geometry = make_geometry(case, material)
    x = geometry.coordinates(int(nodes))
    solver: dict = {"nodes": int(nodes), "grid": "uniform, nodes on both boundaries"}

    if model == "plasticity":
        state, report = _plasticity(geometry, material, x)
        solver.update(control="velocity", method="b -> 0 limit of the local law", **report)
    elif geometry.wall_driven and "shear_stress" not in geometry.loading:
        speed = _signed_speed(geometry)
        wall_mu, calls = _find_wall_mu(geometry, material, model, x, abs(speed))
        state = _state(geometry, material, model, x, wall_mu)
        mismatch = state.v[geometry.driven_end] / abs(speed) - 1.0
        state.v = state.v * math.copysign(1.0, speed)
        solver.update(control="velocity", root_finder="Brent's method on the wall stress ratio",
                      evaluations=calls, wall_speed_relative_error=mismatch,
                      **geometry.wall_report(wall_mu))
    else:
        wall_mu = geometry.wall_mu_from_shear_stress() if geometry.wall_driven else None
        balance_walls(geometry, material, model, x)
        check_below_mu_2(geometry, material, x, wall_mu)
        state = _state(geometry, material, model, x, wall_mu)
        static = not np.any(state.shear_rate > 0)
        if static:
            why = (f"case '{case['name']}': {geometry.drive_description()} keeps mu <= "
                   f"material.mu_s = {material.mu_s} everywhere (max mu = "
                   f"{state.stress.mu.max():.6g}) and no boundary fluidity is imposed: "
                   f"the {model} model has no steady flow (static)")
            if not static_ok:
                raise CaseError(why)
            state.v = np.zeros_like(x)
            solver.update(static=True, note=why)
        solver.update(control="stress" if geometry.wall_driven else "gravity",
                      **geometry.wall_report(wall_mu))
    if model == "nonlocal":
        solver["method"] = ("|mu - mu_s| (g - g_loc) = A^2 d^2 shape(mu) lap(g); second-order "
                            "conservative finite differences, tridiagonal banded LU; "
                            "v by the trapezoid rule")
    elif model == "local":
        solver["method"] = "g = g_loc(mu, p) pointwise; v by the trapezoid rule"
    return Profile(columns=_columns(geometry, material, model, x, state),
                   meta={"case": case, "model": {"name": model, **material.parameters()},
                         "solver": solver, "units": UNITS})


def _columns(geometry, material, model, x, state: _State) -> dict[str, np.ndarray]:
    """The profile's columns in the contract's order (docs/contracts.md, "Profiles")."""
    columns = {
        geometry.coordinate: x,
        "v": state.v,
        "g": state.g,
        "g_loc": state.g_loc,
    }
    if material.A is not None:
        columns["xi"] = material.cooperativity_length(state.stress.mu)
    columns.update({
        "gamma_dot": state.shear_rate,
        "mu": state.stress.mu,
        "p": state.stress.p,
        "tau": state.stress.tau,
        "I": material.inertial_number(state.shear_rate, state.stress.p),
    })
    if model == "local":  # the local law is exact where p = 0 too (limit of I(mu))
        columns["I"] = material.law.inertial_number(state.stress.mu)
    if material.phi is not None:
        columns["phi"] = np.full_like(x, material.phi)
    if model == "plasticity":
        columns["yielded"] = (state.shear_rate > 0).astype(int)
    return columns
