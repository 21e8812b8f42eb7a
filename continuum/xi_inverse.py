"""Inverse fit of the nonlocal amplitude A: continuum profiles against DEM profiles, jointly.

Every field table (case) is solved by the steady NGF solver (:func:`continuum.steady.solve`) under
its own measured loading (:func:`continuum.field_profiles.solver_case`), the solver's v and shear
rate are smoothed by the table's Gaussian kernel (width w) onto the table's bins -- so the model
is compared with what the coarse graining would have measured, and the kernel puts no bias on A
-- and the misfit is

    Phi(theta) = sum_cases (n_eff / n) sum_bins [ ((v_m - v) / v_err)^2
                 + ((ln max(gd_m, f) - ln max(gd, f)) / (gd_err / max(gd, f)))^2 ]

over the bins farther than ``wall_margin`` kernel widths from the walls, with f the declared rate
floor of the case (``rate_floor`` times the median shear-rate error of its bins): where the flow
creeps the log rate is compared (a plug prediction, gd_m = 0 < gd, costs (ln f - ln gd)^2 / ...),
not only v. Kernel-correlated bins hold about n_eff = span / (2 sqrt(pi) w) + 1 independent
samples of n (calibration.independent_bins); the factor n_eff / n weights each case by its
independent samples (and makes Phi roughly a chi^2, for the scan).

theta = (A [, mu_s, b | mu_2, I_0] [, g_w per case and boundary]). The objective is scanned over
A on a grid (others at their best values) and refined by a bounded minimisation (all free
parameters: least squares). Errors: the n_eff / n factor only weights the cases; the
kernel-correlated bins are accounted for by the sandwich (robust) covariance of the least-squares
estimate,

    cov(theta) = (J^T J)^-1 J^T C J (J^T J)^-1,

J the Jacobian of the residuals (each case's factor sqrt(n_eff / n) included), C their covariance:
per case (n_eff / n) times the correlation of its error-weighted residuals [v; ln gamma_dot]
between bins, taken from the coarse-graining kernel (continuum.noise_correlation: the kernel's
autocorrelation for v; for the shear rate, the derivative structure of coarsegrain's
gamma_dot = |dv/dq|, or independent fields for tables that declare
``coarse_graining.noise_model: independent_fields``), cases independent. For independent bins
(C = identity, factor 1) it is the Gauss-Newton (J^T J)^-1. ``error_curvature`` beside it is
sqrt(2 / Phi''(A)) of the n_eff-scaled objective (its Delta Phi = 1 interval), which
under-covers: the n_eff count is a rough stand-in for the correlation (docs/calibration.md,
Uncertainty). Errors of the local law's parameters when they are held fixed (taken from the
plane-shear fit) are propagated by the implicit derivative of the minimum,
dtheta/dtheta_l = -(J^T J)^-1 J^T J_l.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares, minimize_scalar

from continuum.calibration_synthetic import gaussian_smooth
from continuum.case import GEOMETRIES, CaseError
from continuum.field_profiles import FieldProfile, solver_case
from continuum.noise_correlation import KERNELS, NOISE_MODELS, velocity_rate_correlation
from continuum.steady import solve


class InverseFitError(ValueError):
    """The inverse fit is not posed (one line naming why)."""


@dataclass(frozen=True)
class InverseOptions:
    A_bounds: tuple[float, float] = (0.02, 3.0)
    scan_points: int = 41
    nodes: int = 401
    wall_margin: float = 2.0  # kernel widths
    rate_floor: float = 1.0  # times the median shear-rate error of a case


def _independent(n: int, span: float, width: float) -> float:
    from continuum.calibration import independent_bins

    return independent_bins(n, span, width)


@dataclass
class CaseData:
    profile: FieldProfile
    used: np.ndarray
    floor: float
    scale: float  # sqrt(n_eff / n)
    corr: np.ndarray  # correlation of the error-weighted residuals [v; ln rate] (2n x 2n)
    correlation: str  # what corr is (continuum.noise_correlation)
    loading_source: str = ""


def prepare_case(profile: FieldProfile, opts: InverseOptions) -> CaseData:
    needed = ("v", "gamma_dot")
    for name in needed:
        if name not in profile.values:
            raise InverseFitError(f"{profile.path}: missing column '{name}' (and {name}_err): "
                                  "the inverse fit compares v and the shear rate")
    if profile.steady is False:
        raise InverseFitError(f"{profile.path.with_suffix('.json')}: window.steady is false (the "
                              "averaging window is not a steady state): not fitted")
    used = profile.valid(needed) & (profile.wall_distance() >= opts.wall_margin * profile.width)
    if used.sum() < 3:
        raise InverseFitError(f"{profile.path}: {int(used.sum())} bins with finite v, "
                              "gamma_dot and errors away from the walls; need >= 3")
    rate_err = profile.errors["gamma_dot"][used]
    floor = opts.rate_floor * float(np.median(rate_err))
    x = profile.x[used]
    n_eff = _independent(int(used.sum()), float(x.max() - x.min()), profile.width)
    meta = profile.path.with_suffix(".json")
    if profile.kernel not in KERNELS:
        raise InverseFitError(f"{meta}: coarse_graining.kernel = {profile.kernel!r}: the "
                              f"noise correlation knows {', '.join(KERNELS)}")
    if profile.noise_model not in NOISE_MODELS:
        raise InverseFitError(f"{meta}: coarse_graining.noise_model = {profile.noise_model!r}: "
                              f"must be one of {', '.join(NOISE_MODELS)}")
    corr, what = velocity_rate_correlation(x, profile.kernel, profile.width, profile.noise_model,
                                           rate_sign(profile, used), profile.polar)
    return CaseData(profile, used, floor, math.sqrt(n_eff / used.sum()), corr, what)


def rate_sign(profile: FieldProfile, used: np.ndarray) -> np.ndarray:
    """Sign of the signed shear rate at the used bins (the table's gamma_dot is its modulus):
    of dv/dq, annular r d(v/r)/dr, from the table's v."""
    x, v = profile.x[used], profile.values["v"][used]
    if x.size < 2:
        return np.ones(x.size)
    slope = x * np.gradient(v / x, x) if profile.polar else np.gradient(v, x)
    return np.where(slope < 0, -1.0, 1.0)


def sandwich(J: np.ndarray, cases: list[CaseData]) -> np.ndarray:
    """(J^T J)^-1 J^T C J (J^T J)^-1 for residuals ordered case by case as
    :meth:`Problem.case_residuals` writes them (module docstring); LinAlgError when J^T J is
    singular."""
    bread = np.linalg.inv(J.T @ J)
    meat = np.zeros_like(bread)
    start = 0
    for c in cases:
        rows = J[start:start + c.corr.shape[0]]
        meat += c.scale**2 * rows.T @ c.corr @ rows
        start += c.corr.shape[0]
    if start != J.shape[0]:
        raise ValueError(f"sandwich: {J.shape[0]} residuals, the cases hold {start}")
    return bread @ meat @ bread


class Problem:
    """Residuals of all cases as a function of the free parameters."""

    def __init__(self, cases: list[CaseData], law: str, params: dict, free: list[str],
                 opts: InverseOptions):
        self.cases, self.law, self.params, self.free, self.opts = cases, law, params, free, opts
        self.evaluations = 0

    def material(self, values: dict) -> dict:
        keys = ("mu_s", "b") if self.law == "linear" else ("mu_s", "mu_2", "I_0")
        return {k: float(values[k]) for k in keys} | {"A": float(values["A"])}

    def case_residuals(self, data: CaseData, values: dict) -> np.ndarray:
        prof = data.profile
        case, source = solver_case(prof, self.material(values))
        data.loading_source = source
        for boundary in GEOMETRIES[case["geometry"]].boundaries:
            key = f"g_w:{prof.name}:{boundary}"
            if key in values:
                case["fluidity_bc"][boundary] = {"value": max(float(values[key]), 0.0)}
        x_bins = prof.x[data.used]
        try:
            table = solve(case, "nonlocal", self.opts.nodes).table
            x = table[prof.coordinate].to_numpy()
            v_m = gaussian_smooth(x, table["v"].to_numpy(), x_bins, prof.width)
            rate_m = gaussian_smooth(x, table["gamma_dot"].to_numpy(), x_bins, prof.width)
        except CaseError:  # static, or beyond Jop's mu_2: a plug everywhere
            v_m = np.zeros_like(x_bins)
            rate_m = np.zeros_like(x_bins)
        self.evaluations += 1
        v, v_err = prof.values["v"][data.used], prof.errors["v"][data.used]
        rate = prof.values["gamma_dot"][data.used]
        rate_err = prof.errors["gamma_dot"][data.used]
        f = data.floor
        r_v = (v_m - v) / v_err
        r_l = (np.log(np.maximum(rate_m, f)) - np.log(np.maximum(rate, f))) / (
            rate_err / np.maximum(rate, f))
        return data.scale * np.concatenate([r_v, r_l])

    def values(self, theta) -> dict:
        return dict(self.params) | dict(zip(self.free, map(float, theta), strict=True))

    def residuals(self, theta) -> np.ndarray:
        values = self.values(theta)
        return np.concatenate([self.case_residuals(c, values) for c in self.cases])

    def objective(self, theta) -> float:
        return float(np.sum(self.residuals(theta) ** 2))


def _bounds(free: list[str], params: dict, law: str, opts: InverseOptions, cases):
    lower, upper = [], []
    gmax = max(float(np.nanmax(c.profile.values["g"][c.used])) for c in cases)
    for name in free:
        if name == "A":
            lower.append(opts.A_bounds[0])
            upper.append(opts.A_bounds[1])
        elif name.startswith("g_w:"):
            lower.append(0.0)
            upper.append(10.0 * gmax)
        elif name == "mu_2":
            lower.append(params["mu_s"] + 1e-3)
            upper.append(5.0)
        else:
            lower.append(1e-4)
            upper.append(10.0)
    return np.array(lower), np.array(upper)


def fit_inverse(profiles: list[FieldProfile], law: str, params: dict, free_extra=(),
                wall_fluidity: tuple[str, ...] = (), param_cov: dict | None = None,
                opts: InverseOptions = InverseOptions()) -> dict:
    """The inverse fit (module docstring); ``free_extra``: law parameters also fitted here,
    ``wall_fluidity``: boundary names whose g_w is fitted per case that has them."""
    cases = [prepare_case(p, opts) for p in profiles]
    informative = [c for c in cases if c.profile.geometry != "plane_shear"
                   or any(v != "neumann" for v in c.profile.case["fluidity_bc"].values())
                   or set(wall_fluidity) & set(GEOMETRIES["plane_shear"].boundaries)]
    free = ["A", *free_extra]
    start = dict(params)
    for boundary in wall_fluidity:
        hits = [c for c in cases if boundary in GEOMETRIES[c.profile.geometry].boundaries]
        if not hits:
            raise InverseFitError(f"--fit-wall-fluidity {boundary}: no nonlocal case has a "
                                  f"boundary named '{boundary}'")
        for c in hits:
            key = f"g_w:{c.profile.name}:{boundary}"
            free.append(key)
            g = c.profile.values["g"][c.used]
            low_end = boundary == GEOMETRIES[c.profile.geometry].boundaries[0]
            x = c.profile.x[c.used]
            start[key] = float(g[np.argmin(x)] if low_end else g[np.argmax(x)])
    if len(free) > 1 and len(cases) < 2:
        raise InverseFitError(
            f"a joint fit of {', '.join(free)} needs at least 2 cases, got 1 "
            f"({cases[0].profile.name}); fit A alone or add cases")
    lower, upper = _bounds(free, start, law, opts, cases)
    others = [start[k] if k in start else params[k] for k in free[1:]]
    problem = Problem(cases, law, start, free, opts)
    grid = np.geomspace(opts.A_bounds[0], opts.A_bounds[1], opts.scan_points)

    def scan(rest):
        return np.array([problem.objective([a, *rest]) for a in grid])

    phi = scan(others)
    k = int(np.argmin(phi))
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]
    if len(free) == 1:
        best = minimize_scalar(lambda a: problem.objective([a]), bounds=(lo, hi),
                               method="bounded", options={"xatol": 1e-6 * grid[k]})
        theta = np.array([best.x])
    else:
        x0 = np.clip([grid[k], *others], lower + 1e-12, upper - 1e-12)
        result = least_squares(problem.residuals, x0, bounds=(lower, upper), x_scale="jac",
                               diff_step=1e-4)
        theta = result.x
        phi = scan(list(theta[1:]))  # the scan at the other parameters' best values
    A = float(theta[0])
    h = 0.01 * A
    f0 = problem.objective(theta)
    fp = problem.objective([A + h, *theta[1:]])
    fm = problem.objective([A - h, *theta[1:]])
    curvature = (fp - 2 * f0 + fm) / h**2
    error_curvature = math.sqrt(2.0 / curvature) if curvature > 0 else math.inf
    # Jacobian (forward differences) for the joint covariance and the local law's propagation
    r0 = problem.residuals(theta)
    jac = []
    for i in range(theta.size):
        step = 1e-4 * max(abs(theta[i]), 1e-3)
        trial = theta.copy()
        trial[i] += step
        jac.append((problem.residuals(trial) - r0) / step)
    J = np.array(jac).T
    try:
        gauss_newton = np.linalg.inv(J.T @ J)
        cov = sandwich(J, cases)
        error = math.sqrt(cov[0, 0]) if cov[0, 0] > 0 else math.inf
    except np.linalg.LinAlgError:
        gauss_newton, cov, error = None, None, math.inf
    law_var = 0.0
    law_fixed = [n for n in (param_cov or {}).get("params", []) if n not in free]
    if law_fixed and gauss_newton is not None:
        names = param_cov["params"]
        cov_l = np.asarray(param_cov["matrix"], float)
        sel = [names.index(n) for n in law_fixed]
        grads = []
        for n in law_fixed:
            step = 1e-4 * max(abs(params[n]), 1e-3)
            shifted = Problem(cases, law, dict(start, **{n: params[n] + step}), free, opts)
            j_l = (shifted.residuals(theta) - r0) / step
            grads.append(-float((gauss_newton @ (J.T @ j_l))[0]))
        grads = np.array(grads)
        law_var = float(grads @ cov_l[np.ix_(sel, sel)] @ grads)
    total = math.sqrt(error**2 + law_var) if math.isfinite(error) else math.inf
    minima = [float(grid[i]) for i in range(1, grid.size - 1)
              if phi[i] < phi[i - 1] and phi[i] < phi[i + 1]]
    n_bins = int(sum(c.used.sum() for c in cases))
    out = {
        "value": A,
        "error": total,
        "error_statistical": error,
        "error_curvature": error_curvature,
        "error_from_local_law": math.sqrt(law_var),
        "error_method": ("sandwich covariance (J^T J)^-1 J^T C J (J^T J)^-1, C the residuals' "
                         "kernel correlation per case (continuum.xi_inverse); error_curvature: "
                         "Delta Phi = 1 of the n_eff-scaled objective"),
        "objective_min": f0,
        "n_bins": n_bins,
        "objective_scan": {"A": [float(a) for a in grid], "objective": [float(p) for p in phi],
                           "note": "other free parameters held at their best values"},
        "free": free,
        "fitted": {name: float(v) for name, v in zip(free, theta, strict=True)},
        "cases": {c.profile.name: {"rate_floor": c.floor, "n_bins": int(c.used.sum()),
                                   "independent_fraction": c.scale**2,
                                   "noise_correlation": c.correlation,
                                   "loading": c.loading_source} for c in cases},
        "bounds": list(opts.A_bounds),
        "solver_nodes": opts.nodes,
        "evaluations": problem.evaluations,
        "informative_cases": [c.profile.name for c in informative],
    }
    if cov is not None and theta.size > 1:
        out["covariance"] = {"params": free, "matrix": cov.tolist()}
    flags = []
    if A <= opts.A_bounds[0] * 1.01 or A >= opts.A_bounds[1] * 0.99:
        flags.append(f"A = {A:.4g} at a bound of the search {list(opts.A_bounds)}: "
                     "not determined by these tables")
        out["at_bound"] = True
    if len(minima) > 1:
        flags.append(f"the objective has {len(minima)} local minima over A "
                     f"({', '.join(f'{m:.3g}' for m in minima)})")
    if len(informative) < 2:
        names = ", ".join(c.profile.name for c in informative) or "none"
        flags.append(f"single informative case ({names}): A rests on one geometry and loading")
        out["single_case"] = True
    if not math.isfinite(error):
        flags.append("flat objective: no curvature at the minimum, A not determined")
    out["flags"] = flags
    return out


def fit_wall_fluidity(profile: FieldProfile, law: str, params: dict,
                      boundaries: tuple[str, ...] | None = None,
                      opts: InverseOptions = InverseOptions()) -> dict:
    """The NGF reading of one run's wall layers: the wall fluidity g_w (``fluidity_bc:
    {<boundary>: {value: g_w}}``) at each of ``boundaries`` (default: all of the geometry's)
    that makes the steady solver's profiles fit this run's, with the law and A held at
    ``params`` (mu_s, b | mu_2, I_0, A: the calibrated values). Same misfit as
    :func:`fit_inverse` on this case alone; errors from the same sandwich covariance
    (:func:`sandwich`: the residuals' kernel correlation, module docstring).

    Returns {boundary: {"value", "error", "at_bound"}}, ``objective_min``, ``n_bins``,
    ``A`` (held), ``rate_floor``. Raises InverseFitError when the case has too few bins or an
    unknown boundary is named.
    """
    if "A" not in params:
        raise InverseFitError("fit_wall_fluidity needs A among the parameters (held fixed)")
    names = GEOMETRIES[profile.geometry].boundaries
    boundaries = tuple(names if boundaries is None else boundaries)
    unknown = [b for b in boundaries if b not in names]
    if unknown:
        raise InverseFitError(f"{profile.path}: boundary {unknown[0]!r} unknown for "
                              f"{profile.geometry} (boundaries: {', '.join(names)})")
    data = prepare_case(profile, opts)
    free = [f"g_w:{profile.name}:{b}" for b in boundaries]
    g = profile.values["g"][data.used]
    x = profile.x[data.used]
    start = [float(g[np.argmin(x)] if b == names[0] else g[np.argmax(x)]) for b in boundaries]
    problem = Problem([data], law, dict(params), free, opts)
    lower, upper = _bounds(free, params, law, opts, [data])
    x0 = np.clip(np.maximum(start, 1e-6), lower + 1e-12, upper - 1e-12)
    result = least_squares(problem.residuals, x0, bounds=(lower, upper), x_scale="jac",
                           diff_step=1e-4)
    try:
        cov = sandwich(np.asarray(result.jac), [data])
        errors = np.sqrt(np.maximum(np.diag(cov), 0.0))
    except np.linalg.LinAlgError:
        errors = np.full(len(free), math.inf)
    out: dict = {}
    for k, boundary in enumerate(boundaries):
        value = float(result.x[k])
        out[boundary] = {"value": value, "error": float(errors[k]),
                         "at_bound": bool(value <= lower[k] * 1.0001 + 1e-12
                                          or value >= upper[k] * 0.9999)}
    out.update({"objective_min": float(2.0 * result.cost), "n_bins": int(data.used.sum()),
                "A": float(params["A"]), "rate_floor": data.floor})
    return out
