"""Subcommands ``hstop`` and ``evolve`` of ``python -m continuum`` (their arguments and checks:
:mod:`continuum.__main__`).

    python -m continuum hstop CASE.yaml [--theta-deg T ...] [--nodes N]
    python -m continuum evolve CASE.yaml --out profile.csv [--form kh2015|steady_ngf]
           [--t-end T] [--t0 T0] [--dt DT] [--growth G] [--tol TOL] [--g0 gloc|steady] [--nodes N]

``hstop`` prints H_stop of an inclined_chute case for its own ``fluidity_bc`` (numerical, from the
linearised kh2015 operator, :func:`continuum.hstop.hstop_numeric`) and the closed form
(:func:`continuum.hstop.hstop_analytic_bc`). ``evolve`` integrates the dynamic fluidity
(:func:`continuum.dynamic.relax`: implicit steps growing from ``--dt`` by ``--growth``) up to
``--t-end`` or until the steady residual is below ``--tol``, and writes the same profile table as
``solve`` (+ JSON) at the final time; the JSON's ``solver`` records ``steady_state_reached`` and
``residual``. Velocity-controlled cases run at the wall stress of the steady nonlocal solution.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from continuum.dynamic import relax, setup_from_case
from continuum.hstop import hstop_analytic_bc, hstop_case, hstop_numeric
from continuum.steady import UNITS, Profile, _columns, _State, solve
from granular_case.case import CaseError, load_case

# --- hstop -------------------------------------------------------------------------------------

def run_hstop(args: argparse.Namespace) -> int:
    case = load_case(args.case)
    hstop_case(case, args.nodes)  # checks geometry and material keys
    thetas = args.theta_deg or [float(case["domain"].get("theta_deg", math.nan))]
    for theta in thetas:
        if not 0.0 < theta < 90.0:
            raise CaseError(f"--theta-deg = {theta}: must be in (0, 90) degrees")
    material, bc = case["material"], case["fluidity_bc"]
    mu_s, A, d = float(material["mu_s"]), float(material["A"]), float(material.get("d", 1.0))
    H = float(case["domain"]["H"])
    for theta in thetas:
        numeric = hstop_numeric(theta, mu_s, A, d, bc["base"], bc["surface"], args.nodes)
        analytic = hstop_analytic_bc(theta, mu_s, A, d, bc["base"], bc["surface"])
        if math.isfinite(analytic) and analytic > 0:
            diff = f", relative difference {numeric / analytic - 1.0:.2e}"
        else:
            diff = ""
        state = "flows" if H > numeric else "comes to rest"
        print(f"{case['name']}: theta_deg = {theta:.6g} (tan = {math.tan(math.radians(theta)):.6g},"
              f" mu_s = {mu_s:.6g}), fluidity_bc base = {bc['base']!r}, surface = "
              f"{bc['surface']!r}: H_stop_numeric = {numeric:.10g} ({args.nodes} nodes), "
              f"H_stop_analytic = {analytic:.10g}{diff}; H = {H:.6g} {state}")
    return 0


# --- evolve ------------------------------------------------------------------------------------

def run_evolve(args: argparse.Namespace) -> int:
    """(--t-end, --t0, --dt, --tol > 0, --growth >= 1, --nodes >= 3, --max-steps >= 1: checked by
    the parser)"""
    case = load_case(args.case)
    steady = None
    wall_mu = None
    speed = None
    spec_driven = case["geometry"] not in ("vertical_chute", "inclined_chute")
    if spec_driven and "shear_stress" not in case["loading"]:  # velocity control
        steady = solve(case, "nonlocal", args.nodes)
        wall_mu = steady.solver["wall_mu"]
    problem, geometry, wall_mu = setup_from_case(case, args.form, args.nodes, wall_mu)
    material, x = problem.material, problem.x
    if args.g0 == "steady":
        steady = steady or solve(case, "nonlocal", args.nodes)
        g0 = steady.columns["g"]
    else:
        g0 = material.local_fluidity(problem.mu, problem.p)
    result = relax(problem, g0, t0=args.t0, dt=args.dt, growth=args.growth, t_end=args.t_end,
                   tol=args.tol, max_steps=args.max_steps)
    stress = geometry.stress(x, wall_mu)
    shear_rate = stress.mu * result.g
    v = geometry.velocity(x, shear_rate)
    if geometry.wall_driven and "shear_stress" not in geometry.loading:
        speed = geometry.imposed_speed()
        v = v * math.copysign(1.0, speed)
    state = _State(stress, result.g, material.local_fluidity(stress.mu, stress.p), shear_rate, v)
    solver = {
        "nodes": int(args.nodes), "grid": "uniform, nodes on both boundaries",
        "control": ("velocity (run at the steady nonlocal wall stress)" if speed is not None
                    else "stress" if geometry.wall_driven else "gravity"),
        "method": ("dynamic fluidity, linearly implicit (Newton on g^2) steps growing "
                   "geometrically, tridiagonal banded LU"),
        "form": args.form, "t0": args.t0, "t_end": args.t_end, "t": result.t,
        "steps": result.steps, "dt_initial": args.dt, "growth": args.growth, "tol": args.tol,
        "g0": args.g0, "steady_state_reached": bool(result.converged),
        "residual": result.residual,
        **geometry.wall_report(wall_mu),
    }
    if speed is not None:
        solver["imposed_wall_speed"] = speed
        solver["wall_speed"] = float(v[geometry.driven_end])
    profile = Profile(columns=_columns(geometry, material, "nonlocal", x, state),
                      meta={"case": case,
                            "model": {"name": f"dynamic {args.form}", **material.parameters()},
                            "solver": solver, "units": UNITS})
    profile.write(args.out)
    reached = "yes" if result.converged else "no"
    print(f"{case['name']}: {args.form}, {args.nodes} nodes, t = {result.t:.6g} "
          f"({result.steps} steps), steady state reached: {reached} (residual "
          f"{result.residual:.3e}), max g = {float(np.max(result.g)):.6g} -> {args.out}")
    return 0
