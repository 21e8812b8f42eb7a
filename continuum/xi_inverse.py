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

The drive (``InverseOptions.drive``, ``--inverse-drive``). DEM walls slip: the flowing layer
takes up only part of the moving wall's speed (25-30 % is lost in the default campaign's runs),
and NGF's wall conditions hold no slip, so a case solved at the measured wall speed reads the
missing velocity as nonlocal spreading of the flow and returns a far smaller A (synthetic
tables with 30 % slip: A = 0.31 for the true 0.55; the default campaign: 0.11 against the
direct method's 0.49). With ``fitted`` (the default) each wall-driven case is solved at s times
its measured wall drive, s (``drive_scale``, the flowing layer's share; 1 - s its slip) a
nuisance parameter of that case fitted with A, and the fixed wall's slip, an additive v (the
annulus: a rigid rotation, Omega r), is profiled out of each case's v residuals by weighted
least squares; the shape of v and the log rate then decide A (synthetic slip 0.3: A within
1 %, s = 0.70). ``wall`` / ``stress`` / ``near_wall`` solve each case as ``continuum solve
--drive`` does (near_wall imposes the velocities of the bins nearest the walls, which the
kernel smooths: biased high, 0.65 for the true 0.55).

theta = (A [, mu_s, b | mu_2, I_0] [, g_w per case and boundary] [, log s per wall-driven case
with drive ``fitted``]). The objective is scanned over
A on a grid (others at their best values) and refined by a bounded minimisation, then (fitted
drives or several free parameters) by least squares of all of theta, the drives' columns of the
Jacobian sparse (a case's s enters only its own residuals). Errors: the n_eff / n factor only
weights the cases; the kernel-correlated bins are accounted for by the sandwich (robust)
covariance of the least-squares estimate,

    cov(theta) = (J^T J)^-1 J^T C J (J^T J)^-1,

J the Jacobian of the residuals (each case's factor sqrt(n_eff / n) included), C their covariance:
per case (n_eff / n) times the correlation of its error-weighted residuals [v; ln gamma_dot]
between bins, taken from the coarse-graining kernel (continuum.noise_correlation: the kernel's
autocorrelation for v; for the shear rate, the derivative structure of coarsegrain's
gamma_dot = |dv/dq|, or independent fields for tables that declare
``coarse_graining.noise_model: independent_fields``), cases independent. For independent bins
(C = identity, factor 1) it is the Gauss-Newton (J^T J)^-1.

Where a table carries its time blocks (``coarse_graining.block_values``, read into
FieldProfile.blocks), C is instead their empirical covariance -- the real noise of a DEM table is
correlated over a longer distance than the kernel (docs/calibration.md, Uncertainty), which the
kernel model cannot see. Derivation (the linearised block jackknife): the table's fields are
time means over nb blocks, f = (1/nb) sum_b f_b (up to the ratio-of-means and the trailing
partial block), and its errors err = sd_b(f_b) / sqrt(nb). The error-weighted residuals depend
on the data through e = [(v_m - v) / v_err; (ln max(gd_m, f) - ln max(gd, f)) gd / gd_err]; to
first order in the data's noise de = -u with u = [dv / v_err; dgd / gd_err] (the log-rate term
d ln gd x gd / gd_err = dgd / gd_err where the rate is above the floor f; below it the residual
does not depend on the data: 0). Block b's deviation from the blocks' mean,
u_b = [(v_b - <v_b>) / v_err; (gd_b - <gd_b>) / gd_err], is one draw of nb times the noise of
the mean's contribution, so cov(e) = sum_b u_b u_b^T / (nb (nb - 1)) (the jackknife/
standard-error estimate: its diagonal is exactly 1, the table's own errors), and the meat of
a case with the scale s = sqrt(n_eff / n) in its rows of J is

    s^2 J_c^T cov(e) J_c = s^2 sum_b (J_c^T u_b)(J_c^T u_b)^T / (nb (nb - 1)),

a p x p sum that needs no n x n matrix (cov(e) has rank nb - 1 < n; the sandwich needs only its
projection on the p columns of J). Estimating C from nb blocks makes the variance itself
uncertain by about sqrt(2 / (nb - 1)) (25 % for 33 blocks). Cases without blocks (or with fewer
than MIN_BLOCKS, or blocks with a non-finite value at a used bin) keep the kernel model; each
case's ``noise_correlation`` says which C it got, and ``error_statistical_kernel`` is A's
sandwich error with the kernel model for every case, for comparison. ``error_curvature`` beside
it is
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

from continuum.__main__ import (
    INVERSE_DRIVES,
    VELOCITY_DRIVE,
    near_wall_drive,
    near_wall_shift,
)
from continuum.calibration_synthetic import gaussian_smooth
from continuum.case import GEOMETRIES, CaseError
from continuum.field_profiles import FieldProfile, solver_case, solver_material
from continuum.noise_correlation import (
    KERNELS,
    NOISE_MODELS,
    effective_dof,
    error_with_known_part,
    velocity_rate_correlation,
)
from continuum.options import A_BOUNDS, INVERSE_DRIVE, RATE_FLOOR, XI_WALL_MARGIN
from continuum.steady import solve

MIN_BLOCKS = 5  # time blocks below which a table's empirical covariance is not used


class InverseFitError(ValueError):
    """The inverse fit is not posed (one line naming why)."""


@dataclass(frozen=True)
class InverseOptions:
    A_bounds: tuple[float, float] = A_BOUNDS
    scan_points: int = 41
    nodes: int = 401
    wall_margin: float = XI_WALL_MARGIN  # kernel widths
    rate_floor: float = RATE_FLOOR  # times the median shear-rate error of a case
    # what drives each solved case: "fitted" (the flowing layer's drive and the fixed wall's
    # slip fitted per case, so that wall slip, which NGF's wall conditions do not hold, is not
    # read as nonlocality) or one of continuum.__main__.DRIVES (docs/calibration.md, "Drive")
    drive: str = INVERSE_DRIVE
    drive_scale_bounds: tuple[float, float] = (0.02, 1.5)  # fitted drive / measured wall drive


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
    drive_scale: float = 1.0  # drive "fitted": the solved drive / the measured wall drive
    shift: float = 0.0  # drive "fitted": the fixed wall's slip (v, or Omega for the annulus)
    drive_key: str | None = None  # the loading key scaled by drive_scale (None: no wall drive)
    # the time blocks' deviations u_b of the error-weighted data [v; gamma_dot] (nb, 2n), or
    # None: C from the kernel model (module docstring)
    block_deviations: np.ndarray | None = None
    kernel_correlation: str = ""  # what the kernel model's corr is


def prepare_case(profile: FieldProfile, opts: InverseOptions) -> CaseData:
    if opts.drive not in INVERSE_DRIVES:
        raise InverseFitError(f"--inverse-drive {opts.drive!r}: must be one of "
                              f"{', '.join(INVERSE_DRIVES)}")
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
    drive_key = VELOCITY_DRIVE.get(profile.geometry) if opts.drive == "fitted" else None
    deviations, blocks_what = block_deviations(profile, used, floor)
    return CaseData(profile, used, floor, math.sqrt(n_eff / used.sum()), corr,
                    blocks_what or what, drive_key=drive_key, block_deviations=deviations,
                    kernel_correlation=what)


def block_deviations(profile: FieldProfile, used: np.ndarray, floor: float
                     ) -> tuple[np.ndarray | None, str]:
    """(u_b for every time block, (nb, 2n): [(v_b - <v_b>) / v_err; (gd_b - <gd_b>) / gd_err,
    0 where the table's rate is below ``floor``] at the ``used`` bins; what C it gives), or
    (None, "") where the table has no usable blocks (module docstring)."""
    dv = profile.block_deviations("v")
    dg = profile.block_deviations("gamma_dot")
    nb = profile.n_blocks
    if dv is None or dg is None or nb < MIN_BLOCKS:
        return None, ""
    dv, dg = dv[:, used], dg[:, used]
    if not (np.isfinite(dv).all() and np.isfinite(dg).all()):
        return None, ""
    above = profile.values["gamma_dot"][used] > floor
    u = np.concatenate([dv / profile.errors["v"][used],
                        np.where(above, dg / profile.errors["gamma_dot"][used], 0.0)], axis=1)
    return u, (f"empirical covariance of the table's {nb} time blocks (linearised block "
               "jackknife; coarse_graining.block_values)")


def rate_sign(profile: FieldProfile, used: np.ndarray) -> np.ndarray:
    """Sign of the signed shear rate at the used bins (the table's gamma_dot is its modulus):
    of dv/dq, annular r d(v/r)/dr, from the table's v."""
    x, v = profile.x[used], profile.values["v"][used]
    if x.size < 2:
        return np.ones(x.size)
    slope = x * np.gradient(v / x, x) if profile.polar else np.gradient(v, x)
    return np.where(slope < 0, -1.0, 1.0)


def sandwich(J: np.ndarray, cases: list[CaseData], noise: str = "auto") -> np.ndarray:
    """(J^T J)^-1 J^T C J (J^T J)^-1 for residuals ordered case by case as
    :meth:`Problem.case_residuals` writes them (module docstring); LinAlgError when J^T J is
    singular. ``noise``: ``auto`` (C of a case with time blocks their empirical covariance,
    else the kernel model) or ``kernel`` (the kernel model for every case)."""
    return sum(sandwich_parts(J, cases, noise)[0])


def sandwich_parts(J: np.ndarray, cases: list[CaseData], noise: str = "auto"
                   ) -> tuple[list[np.ndarray], list[float]]:
    """Each case's part of :func:`sandwich`, bread J_c^T C_c J_c bread (the cases are
    independent: the covariance is their sum), and the degrees of freedom of its meat: nb - 1
    where C_c is the empirical covariance of nb time blocks, inf for the kernel model
    (noise_correlation.effective_dof combines them)."""
    if noise not in ("auto", "kernel"):
        raise ValueError(f"noise {noise!r}: must be auto or kernel")
    bread = np.linalg.inv(J.T @ J)
    parts, dofs = [], []
    start = 0
    for c in cases:
        rows = J[start:start + c.corr.shape[0]]
        u = c.block_deviations
        if noise == "auto" and u is not None:
            nb = u.shape[0]
            projected = u @ rows  # (nb, p): J_c^T u_b per block
            meat = c.scale**2 * projected.T @ projected / (nb * (nb - 1))
            dofs.append(float(nb - 1))
        else:
            meat = c.scale**2 * rows.T @ c.corr @ rows
            dofs.append(math.inf)
        parts.append(bread @ meat @ bread)
        start += c.corr.shape[0]
    if start != J.shape[0]:
        raise ValueError(f"sandwich: {J.shape[0]} residuals, the cases hold {start}")
    return parts, dofs


class Problem:
    """Residuals of all cases as a function of the free parameters."""

    def __init__(self, cases: list[CaseData], law: str, params: dict, free: list[str],
                 opts: InverseOptions):
        self.cases, self.law, self.params, self.free, self.opts = cases, law, params, free, opts
        self.evaluations = 0

    def material(self, values: dict) -> dict:
        return solver_material(self.law, values, values["A"])

    def case_residuals(self, data: CaseData, values: dict) -> np.ndarray:
        prof = data.profile
        drive = "wall" if self.opts.drive == "fitted" else self.opts.drive
        case, source, drive_used = solver_case(prof, self.material(values), drive)
        if data.drive_key and data.drive_key in case["loading"]:
            case["loading"][data.drive_key] *= data.drive_scale
            source += "; drive and fixed-wall slip fitted"
        data.loading_source = source
        for boundary in GEOMETRIES[case["geometry"]].boundaries:
            key = f"g_w:{prof.name}:{boundary}"
            if key in values:
                case["fluidity_bc"][boundary] = {"value": max(float(values[key]), 0.0)}
        x_bins = prof.x[data.used]
        try:
            table = solve(case, "nonlocal", self.opts.nodes).table
            if drive_used == "near_wall":  # v of the fixed wall(s): the DEM's near-wall v
                near_wall_shift(table, case["geometry"], prof.coordinate, prof.measured,
                                prof.path.with_suffix(".json"))
            x = table[prof.coordinate].to_numpy()
            v_m = gaussian_smooth(x, table["v"].to_numpy(), x_bins, prof.width)
            rate_m = gaussian_smooth(x, table["gamma_dot"].to_numpy(), x_bins, prof.width)
        except CaseError:  # static, or beyond Jop's mu_2: a plug everywhere
            v_m = np.zeros_like(x_bins)
            rate_m = np.zeros_like(x_bins)
        self.evaluations += 1
        v, v_err = prof.values["v"][data.used], prof.errors["v"][data.used]
        if self.opts.drive == "fitted":
            # the fixed wall's slip: v + c (the annulus: a rigid rotation, v + c r), c by
            # weighted least squares -- linear, so profiled out exactly
            basis = x_bins if prof.geometry == "annular_shear" else np.ones_like(x_bins)
            w = 1.0 / v_err**2
            data.shift = float(np.sum(w * basis * (v - v_m)) / np.sum(w * basis**2))
            v_m = v_m + data.shift * basis
        rate = prof.values["gamma_dot"][data.used]
        rate_err = prof.errors["gamma_dot"][data.used]
        f = data.floor
        r_v = (v_m - v) / v_err
        r_l = (np.log(np.maximum(rate_m, f)) - np.log(np.maximum(rate, f))) / (
            rate_err / np.maximum(rate, f))
        return data.scale * np.concatenate([r_v, r_l])

    def initial_drive_scales(self) -> None:
        """Drive "fitted": start each wall-driven case at the drive its near-wall DEM velocities
        give (continuum.__main__.near_wall_drive) over the measured wall drive, else at 1."""
        for data in self.cases:
            if not data.drive_key:
                continue
            measured = data.profile.measured
            try:
                near = near_wall_drive(data.profile.geometry, measured,
                                       data.profile.path.with_suffix(".json"))
                wall = float(measured[data.drive_key])
                data.drive_scale = float(np.clip(near / wall, *self.opts.drive_scale_bounds))
            except (CaseError, KeyError, TypeError, ZeroDivisionError):
                data.drive_scale = 1.0

    def joint_fit(self, theta, lower, upper) -> tuple[np.ndarray, np.ndarray]:
        """Least squares of the free parameters and, with drive "fitted", of every wall-driven
        case's log drive scale (a case's scale enters only its own residuals: a sparse
        Jacobian, differenced in two groups)."""
        driven = [c for c in self.cases if c.drive_key]
        n = len(self.free)
        rows = [2 * int(c.used.sum()) for c in self.cases]
        sparsity = np.zeros((sum(rows), n + len(driven)), dtype=int)
        sparsity[:, :n] = 1
        start = np.cumsum([0, *rows])
        for j, data in enumerate(driven):
            k = self.cases.index(data)
            sparsity[start[k]:start[k + 1], n + j] = 1

        def residuals(full):
            for data, log_s in zip(driven, full[n:], strict=True):
                data.drive_scale = math.exp(log_s)
            return self.residuals(full[:n])

        s_low, s_high = (math.log(v) for v in self.opts.drive_scale_bounds)
        x0 = np.concatenate([np.clip(theta, lower + 1e-12, upper - 1e-12),
                             [math.log(c.drive_scale) for c in driven]])
        result = least_squares(residuals, x0, jac_sparsity=sparsity if driven else None,
                               bounds=(np.concatenate([lower, [s_low] * len(driven)]),
                                       np.concatenate([upper, [s_high] * len(driven)])),
                               x_scale="jac", diff_step=1e-4)
        residuals(result.x)
        return result.x[:n], result.jac.toarray() if hasattr(result.jac, "toarray") \
            else np.asarray(result.jac)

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


def refine(problem: Problem, grid: np.ndarray, phi: np.ndarray, others: list, lower, upper):
    """The minimum of the objective from its scan ``phi`` over ``grid``: bounded minimisation of
    A between the scan's neighbours of its smallest value (A alone), or least squares of all
    free parameters from there."""
    k = int(np.argmin(phi))
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]
    if len(problem.free) == 1:
        best = minimize_scalar(lambda a: problem.objective([a]), bounds=(lo, hi),
                               method="bounded", options={"xatol": 1e-6 * grid[k]})
        return np.array([best.x])
    x0 = np.clip([grid[k], *others], lower + 1e-12, upper - 1e-12)
    result = least_squares(problem.residuals, x0, bounds=(lower, upper), x_scale="jac",
                           diff_step=1e-4)
    return result.x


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

    fitted_drive = any(c.drive_key for c in cases)
    if fitted_drive:
        problem.initial_drive_scales()
    phi = scan(others)
    theta = refine(problem, grid, phi, others, lower, upper)
    if fitted_drive:  # A (and the others) jointly with the drives, from the scan's minimum
        theta, J_joint = problem.joint_fit(theta, lower, upper)
    if fitted_drive or len(free) > 1:
        phi = scan(list(theta[1:]))  # the scan at the other parameters' best values
    A = float(theta[0])
    h = 0.01 * A
    f0 = problem.objective(theta)
    fp = problem.objective([A + h, *theta[1:]])
    fm = problem.objective([A - h, *theta[1:]])
    curvature = (fp - 2 * f0 + fm) / h**2
    error_curvature = math.sqrt(2.0 / curvature) if curvature > 0 else math.inf
    # Jacobian for the joint covariance and the local law's propagation: with the drives
    # fitted, the joint least squares' own (at its solution; the drives' columns d r / d log s),
    # else forward differences
    r0 = problem.residuals(theta)
    if fitted_drive:
        J_all = J_joint
    else:
        jac = []
        for i in range(theta.size):
            step = 1e-4 * max(abs(theta[i]), 1e-3)
            trial = theta.copy()
            trial[i] += step
            jac.append((problem.residuals(trial) - r0) / step)
        J_all = np.array(jac).T
    J = J_all[:, :theta.size]
    try:
        gauss_newton = np.linalg.inv(J.T @ J)
        # the sandwich over A, the other free parameters and the fitted drives: A's error
        # marginal over the drives
        parts, dofs = sandwich_parts(J_all, cases)
        cov = sum(parts)[:theta.size, :theta.size]
        error = math.sqrt(cov[0, 0]) if cov[0, 0] > 0 else math.inf
        dof_statistical = effective_dof([part[0, 0] for part in parts], dofs)
        kernel_var = sandwich(J_all, cases, "kernel")[0, 0]
        error_kernel = math.sqrt(kernel_var) if kernel_var > 0 else math.inf
    except np.linalg.LinAlgError:
        gauss_newton, cov, error, error_kernel = None, None, math.inf, math.inf
        dof_statistical = math.inf
    law_var = 0.0
    law_fixed = [n for n in (param_cov or {}).get("params", []) if n not in free]
    grads = np.zeros(0)
    if law_fixed and gauss_newton is not None:
        names = param_cov["params"]
        cov_l = np.asarray(param_cov["matrix"], float)
        sel = [names.index(n) for n in law_fixed]
        # every fitted parameter's total derivative in the held law (its error passed on to
        # g_w where the wall fluidities are fitted jointly with A)
        G_law = held_gradients(problem, start, law_fixed, theta, r0, J_all)[:, :theta.size]
        law_cov = G_law.T @ cov_l[np.ix_(sel, sel)] @ G_law
        grads = G_law[:, 0]
        law_var = float(law_cov[0, 0])
    total, dof, interval = error_with_known_part(A, error**2, law_var, dof_statistical)
    minima = [float(grid[i]) for i in range(1, grid.size - 1)
              if phi[i] < phi[i - 1] and phi[i] < phi[i + 1]]
    n_bins = int(sum(c.used.sum() for c in cases))
    out = {
        "value": A,
        "error": total,
        "error_statistical": error,
        "error_curvature": error_curvature,
        "error_from_local_law": math.sqrt(law_var),
        "dof": dof,
        "dof_statistical": dof_statistical,
        "interval_95": interval,
        "dA_dlaw": {n: float(g) for n, g in zip(law_fixed, grads, strict=False)},
        "error_statistical_kernel": error_kernel,
        "error_method": ("sandwich covariance (J^T J)^-1 J^T C J (J^T J)^-1, C per case the "
                         "empirical covariance of its time blocks where the table has them "
                         "(linearised block jackknife), else the residuals' kernel correlation "
                         "(cases.<case>.noise_correlation; continuum.xi_inverse); "
                         "error_statistical_kernel: the same with the kernel model for every "
                         "case; error_curvature: Delta Phi = 1 of the n_eff-scaled objective"),
        "objective_min": f0,
        "n_bins": n_bins,
        "objective_scan": {"A": [float(a) for a in grid], "objective": [float(p) for p in phi],
                           "note": "other free parameters held at their best values"},
        "free": free,
        "fitted": {name: float(v) for name, v in zip(free, theta, strict=True)},
        "cases": {c.profile.name: {"rate_floor": c.floor, "n_bins": int(c.used.sum()),
                                   "independent_fraction": c.scale**2,
                                   "noise_correlation": c.correlation,
                                   "noise_covariance": ("blocks" if c.block_deviations
                                                        is not None else "kernel"),
                                   "n_blocks": c.profile.n_blocks,
                                   "loading": c.loading_source}
                  | ({"drive_scale": c.drive_scale, "slip_fraction": 1.0 - c.drive_scale}
                     if c.drive_key else {})
                  | ({"fixed_wall_slip": c.shift} if opts.drive == "fitted" else {})
                  for c in cases},
        "bounds": list(opts.A_bounds),
        "solver_nodes": opts.nodes,
        "drive": opts.drive,
        "evaluations": problem.evaluations,
        "informative_cases": [c.profile.name for c in informative],
    }
    if cov is not None and theta.size > 1:
        out["covariance"] = {"params": free, "matrix": cov.tolist()}
        if grads.size:
            out["covariance_from_local_law"] = {"params": free, "matrix": law_cov.tolist(),
                                                "held": law_fixed}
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


def law_covariance_by_refits(profiles: list[FieldProfile], law: str, params: dict,
                             fit: dict, free_extra=(), wall_fluidity: tuple[str, ...] = (),
                             param_cov: dict | None = None,
                             opts: InverseOptions = InverseOptions()) -> dict | None:
    """The held law's covariance of every parameter of an inverse fit ``fit``, by re-fits:
    the law moved +-1 sigma along each eigenvector e_i of its covariance (eigenvalue l_i),
    D_i = (theta(q + sqrt(l_i) e_i) - theta(q - sqrt(l_i) e_i)) / 2, covariance sum_i D_i D_i^T.

    Used where wall fluidities are fitted jointly with A: there the fit's linearised total
    derivative (held_gradients) can be far off, as (J^T J)^-1 amplifies a near-null direction
    of a run whose drive and two wall values trade off (wall-layer campaign, wl_V2: tangent
    5.0 against a re-fit reading of 0.002). Each side is also read alone (``one_sided``: the
    up and down moves in quadrature over the directions); ``linear`` per parameter where both
    are within half of the symmetric reading (held_linearity). Costs two fits per law
    parameter. Returns None
    without held law parameters; raises InverseFitError where a re-fit fails."""
    names = [n for n in (param_cov or {}).get("params", []) if n in params
             and n not in ("A", *free_extra)]
    if not names:
        return None
    full = list(param_cov["params"])
    sel = [full.index(n) for n in names]
    cov_l = np.asarray(param_cov["matrix"], float)[np.ix_(sel, sel)]
    eigenvalues, vectors = np.linalg.eigh(cov_l)
    free = fit["free"]
    theta = np.array([fit["fitted"][k] for k in free])
    cov = np.zeros((len(free), len(free)))
    up_var, down_var = np.zeros(len(free)), np.zeros(len(free))
    steps = []
    for lam, vec in zip(eigenvalues, vectors.T, strict=True):
        if lam <= 0:
            continue
        ends = []
        for sign in (1.0, -1.0):
            moved = dict(params) | {n: params[n] + sign * math.sqrt(lam) * float(v)
                                    for n, v in zip(names, vec, strict=True)}
            refit = fit_inverse(profiles, law, moved, free_extra, wall_fluidity, None, opts)
            ends.append(np.array([refit["fitted"][k] for k in free]))
        delta = (ends[0] - ends[1]) / 2.0
        cov += np.outer(delta, delta)
        up_var += (ends[0] - theta) ** 2
        down_var += (theta - ends[1]) ** 2
        steps.append({"direction": dict(zip(names, map(float, vec), strict=True)),
                      "sigma": math.sqrt(lam)})
    up, down = np.sqrt(up_var), np.sqrt(down_var)
    linear = [held_linearity([u, d], s)[1]
              for u, d, s in zip(up, down, np.sqrt(np.diag(cov)), strict=True)]
    return {"params": free, "matrix": cov.tolist(), "held": names, "steps": steps,
            "one_sided": {"up": up.tolist(), "down": down.tolist()}, "linear": linear,
            "method": "re-fits at +-1 sigma along the held law covariance's eigenvectors"}


def held_gradients(problem: Problem, params: dict, names: list[str], theta: np.ndarray,
                   r0: np.ndarray, J: np.ndarray) -> np.ndarray:
    """d theta / d q for each held parameter q of ``names`` (rows; columns those of J): the
    implicit derivative of the least-squares solution of ``problem`` at theta (residuals r0),
    -(J^T J)^-1 J^T dr/dq, dr/dq by a forward difference of the residuals with q moved in
    ``params``. J: the Jacobian of every fitted column, the drives' too where they are fitted
    (drive "fitted"), so that the derivative is the fit's total one: a drive refitted with q
    moves g_w or A as much as q itself does (at fixed drives g_w's dependence on A is several
    times smaller)."""
    gauss_newton = np.linalg.pinv(J.T @ J)
    rows = []
    for name in names:
        step = 1e-4 * max(abs(params[name]), 1e-3)
        shifted = Problem(problem.cases, problem.law, dict(params, **{name: params[name] + step}),
                          problem.free, problem.opts)
        rows.append(-(gauss_newton @ (J.T @ ((shifted.residuals(theta) - r0) / step))))
    return np.array(rows).reshape(len(names), J.shape[1])


def held_linearity(sides: list[float], tangent: float) -> tuple[float, bool]:
    """Whether a fitted value is linear in its held parameters: ``sides``, one-sided readings
    of its held error from re-fits with the held parameters moved each way (per sigma), against
    the linear reading ``tangent``. Returns (the wider side, linear): linear when both sides are
    within half a tangent of it, so that a branch jump on one side, or a curvature that makes
    the interval lopsided (a quarter of the span can still match the tangent), is caught."""
    return max(sides), all(abs(side - tangent) <= 0.5 * tangent for side in sides)


NOT_LINEAR_ADVICE = ("its held error is the wider side's, and a block bootstrap (--bootstrap) "
                     "is the better interval")


def fit_wall_fluidity(profile: FieldProfile, law: str, params: dict,
                      boundaries: tuple[str, ...] | None = None,
                      opts: InverseOptions = InverseOptions(),
                      held_cov: dict | None = None) -> dict:
    """The NGF reading of one run's wall layers: the wall fluidity g_w (``fluidity_bc:
    {<boundary>: {value: g_w}}``) at each of ``boundaries`` (default: all of the geometry's)
    that makes the steady solver's profiles fit this run's, with the law and A held at
    ``params`` (mu_s, b | mu_2, I_0, A: the calibrated values). Same misfit as
    :func:`fit_inverse` on this case alone; errors from the same sandwich covariance
    (:func:`sandwich`: C the empirical covariance of the table's time blocks where it has
    them, else the residuals' kernel correlation, module docstring).

    ``held_cov``: {"params": [names], "matrix": covariance} of the held parameters (the law's
    and A, jointly: A's error depends on the law's), propagated into g_w's error by the
    implicit derivative of the fit (:func:`held_gradients`): g_w moves with A and mu_s much
    more than its statistical error (default campaign: up to 5 times, block bootstrap).

    The linearisation is checked (the default campaign's plane_V0.6 top wall jumps to another
    branch of the fit at A - 2 sigma): g_w is re-fitted at the held parameters moved by +-2
    sigma along the direction that moves it most, q +- 2 Sigma G / sqrt(G^T Sigma G) (G its
    gradient), where the linear prediction is g_w +- 2 error_from_held. ``held_excursion``
    holds the two re-fits (+2 sigma, -2 sigma); each side's half-excursion |g_w(q +- 2 sigma)
    - g_w| / 2 is a one-sided reading of the held error, and ``error_from_held_refit`` the
    larger of the two. Where either side is off the tangent by more than half of it (a branch
    jump, or a curvature that makes the interval lopsided), ``held_linear`` is false, a
    ``note`` says so and the larger of tangent and re-fit reading enters ``error``.

    Returns {boundary: {"value", "error" (statistical and held in quadrature),
    "error_statistical", "error_from_held", "error_kernel" (the kernel model's C, statistical),
    "at_bound", ["held_excursion", "error_from_held_refit", "held_linear", "note"]}},
    ``objective_min``, ``n_bins``, ``A`` (held), ``held`` (the propagated names), ``rate_floor``,
    ``noise_correlation`` (which C: the table's time blocks where it has them).
    Raises InverseFitError when the case has too few bins or an unknown boundary is named.
    """
    if "A" not in params:
        raise InverseFitError("fit_wall_fluidity needs A among the parameters (held fixed)")
    names = GEOMETRIES[profile.geometry].boundaries
    boundaries = tuple(names if boundaries is None else boundaries)
    unknown = [b for b in boundaries if b not in names]
    if unknown:
        raise InverseFitError(f"{profile.path}: boundary {unknown[0]!r} unknown for "
                              f"{profile.geometry} (boundaries: {', '.join(names)})")
    free = [f"g_w:{profile.name}:{b}" for b in boundaries]

    def fit(values: dict):
        """The fit at held ``values``, from the same start every time: (problem, theta, J)."""
        data = prepare_case(profile, opts)
        g = profile.values["g"][data.used]
        x = profile.x[data.used]
        start = [float(g[np.argmin(x)] if b == names[0] else g[np.argmax(x)])
                 for b in boundaries]
        problem = Problem([data], law, dict(values), free, opts)
        lower, upper = _bounds(free, values, law, opts, [data])
        x0 = np.clip(np.maximum(start, 1e-6), lower + 1e-12, upper - 1e-12)
        problem.initial_drive_scales()
        theta, jac = problem.joint_fit(x0, lower, upper)  # with drive "fitted": the drive too
        return problem, theta, jac, lower, upper

    problem, theta, jac, lower, upper = fit(params)
    data = problem.cases[0]
    try:
        cov = sandwich(jac, [data])  # marginal over the fitted drive
        errors = np.sqrt(np.maximum(np.diag(cov)[:len(free)], 0.0))
        kernel = np.sqrt(np.maximum(np.diag(sandwich(jac, [data], "kernel"))[:len(free)], 0.0))
    except np.linalg.LinAlgError:
        errors = kernel = np.full(len(free), math.inf)
    held = [n for n in (held_cov or {}).get("params", []) if n in params]
    held_var = np.zeros(len(free))
    if held and np.all(np.isfinite(errors)):
        names_h = held_cov["params"]
        sel = [names_h.index(n) for n in held]
        cov_h = np.asarray(held_cov["matrix"], float)[np.ix_(sel, sel)]
        try:
            G = held_gradients(problem, params, held, theta, problem.residuals(theta),
                               jac)[:, :len(free)]
            held_var = np.einsum("hi,hk,ki->i", G, cov_h, G)
        except np.linalg.LinAlgError:
            held_var = np.full(len(free), math.inf)
    out: dict = {}
    for k, boundary in enumerate(boundaries):
        value = float(theta[k])
        tangent = math.sqrt(max(held_var[k], 0.0))
        out[boundary] = {"value": value,
                         "error_statistical": float(errors[k]),
                         "error_from_held": tangent,
                         "error_kernel": float(kernel[k]),
                         "at_bound": bool(value <= lower[k] * 1.0001 + 1e-12
                                          or value >= upper[k] * 0.9999)}
        if held and math.isfinite(tangent) and tangent > 0:
            # the linearisation checked: re-fits at the held parameters moved 2 sigma along the
            # direction that moves this g_w most, q +- 2 Sigma G_k / sqrt(G_k^T Sigma G_k)
            # (their linear prediction: g_w +- 2 tangent)
            step = 2.0 * (cov_h @ G[:, k]) / tangent
            ends = []
            for sign in (1.0, -1.0):  # each held parameter kept positive (A, mu_s, b > 0)
                shifted = dict(params) | {
                    n: max(params[n] + sign * float(dq), 0.05 * abs(params[n]))
                    for n, dq in zip(held, step, strict=True)}
                try:
                    ends.append(float(fit(shifted)[1][k]))
                except (CaseError, InverseFitError, ValueError) as exc:
                    out[boundary]["held_linear"] = None
                    out[boundary]["note"] = f"linearity of the held errors not checked: {exc}"
                    break
            if len(ends) < 2:
                out[boundary]["error"] = float(math.hypot(errors[k], tangent))
                continue
            refit, linear = held_linearity([abs(end - value) / 2.0 for end in ends], tangent)
            out[boundary] |= {"held_excursion": ends, "error_from_held_refit": refit,
                              "held_linear": linear}
            if not linear:
                out[boundary]["note"] = (
                    f"g_w is not linear in the held parameters over their 2 sigma: re-fits give "
                    f"{ends[0]:.4g} (+2 sigma) and {ends[1]:.4g} (-2 sigma) around {value:.4g} "
                    f"(linear: +- {2 * tangent:.2g}); {NOT_LINEAR_ADVICE}")
        held_error = (tangent if out[boundary].get("held_linear") is not False
                      else max(tangent, out[boundary]["error_from_held_refit"]))
        out[boundary]["error"] = float(math.sqrt(errors[k] ** 2 + held_error**2))
    out.update({"objective_min": problem.objective(theta), "n_bins": int(data.used.sum()),
                "A": float(params["A"]), "held": held, "rate_floor": data.floor,
                "noise_correlation": data.correlation})
    if data.drive_key:
        out["drive_scale"] = data.drive_scale
    if opts.drive == "fitted":
        out["fixed_wall_slip"] = data.shift
    return out
