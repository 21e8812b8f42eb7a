"""Direct extraction of the cooperativity length xi and the nonlocal amplitude A from DEM fields.

The steady NGF equation  g - g_loc = xi^2 lap(g)  is read pointwise off each field table (see
docs/calibration.md, "Direct extraction"):

* lap(g) in the geometry's own coordinate (Cartesian d^2g/dy^2; annular (1/r) d/dr(r dg/dr) =
  g'' + g'/r) from a local weighted quadratic fit g(x) ~ c0 + c1 (x - x_i) + c2 (x - x_i)^2 around
  every bin x_i, over the bins within ``window`` kernel widths w, weighted by
  exp(-(x - x_i)^2 / (2 w^2)) / g_err^2. The fit is linear in the table's g, c = L_i g, so
  lap g = 2 c2 (+ c1 / r) and the smoothed g = c0 are linear maps of g whose covariance follows
  exactly from the table's covariance.
* The table's covariance: coarse-grained noise is white noise smoothed by the Gaussian kernel,
  so bins k, l are correlated as R_kl = exp(-(x_k - x_l)^2 / (4 w^2)): C_g = diag(g_err) R
  diag(g_err); the same for mu and p (each independent of the others).
* xi^2 = (c0 - g_loc(mu, p)) / lap g, with g_loc of the calibrated local law; its error by
  linear propagation, with the covariance of numerator and denominator.

A is fitted to the multiplied-through form of the model (the solver's form, no division by a
noisy Laplacian):  a(mu) (g - g_loc) = A^2 d^2 lap g  with  a = |mu - mu_s| / shape(mu), shape = 1
(xi = A d / sqrt|mu - mu_s|) or (mu_2 - mu) / (mu_2 - mu_s) for Jop's law
(xi = A d sqrt((mu_2 - mu_s) / ((mu_2 - mu) |mu - mu_s|))), by weighted least squares over the
used points of all tables, weights 1 / var(r_i) of the residuals r_i = a_i M_i - A^2 D_i
(effective variance, iterated), and its variance by the sandwich c^T V_r c with the full
covariance V_r of the residuals (neighbouring points share data: they are not independent). The
local law's parameter errors are added by propagation (numerical dA/d(mu_s, b, ...)).

The free exponent: xi = C d |mu - mu_s|^(-nu) sqrt(shape) <=> |mu - mu_s|^(2 nu) (g - g_loc) /
shape = C^2 d^2 lap g, fitted the same way (two parameters, sandwich covariance).

Tables with time blocks (``coarse_graining.block_values``; FieldProfile.blocks): the sandwich's
meat uses their empirical covariance instead of the kernel model, as the inverse fit does
(continuum.xi_inverse, module docstring: the linearised block jackknife). The residuals r are
linear in the table's g, mu and p to first order, dr = J_g dg + J_mu dmu + J_p dp, so block b's
deviations from the blocks' mean (dg_b, dmu_b, dp_b) give dr_b, and

    B = sum_tables sum_b (J^T W dr_b)(J^T W dr_b)^T / (nb (nb - 1)),

which also holds the correlation between g, mu and p (g = gamma_dot / mu: strongly correlated
with mu) that the kernel model leaves out. The masks (significance of g - g_loc and lap g) and
xi_err use the same blocks' variances per bin (:func:`point_variances`); ``noise_covariance``
per case says which covariance each table got and ``error_statistical_kernel`` is A's error with
the kernel model for every table.

Biases (docs/calibration.md, "Kernel-width bias"): the kernel smooths xi's variation, which
biases A high as w^2; :func:`kernel_bias` measures it on the model's noise-free tables and
:func:`extract` iterates A to the value whose model tables read as the data do. The noise adds
a bias of its own (selection on noisy significance, a ratio of noisy quantities), measured by
:func:`noise_bias` on noisy copies of the model's tables, whose spread also bounds A's and nu's
statistical errors from below (the sandwich understates nu's: its linearisation holds the used
points fixed).
"""

from __future__ import annotations

import copy
import dataclasses
import math
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np
import pandas as pd
from scipy.optimize import least_squares

from continuum.field_profiles import ERROR_POOL_WIDTHS, FieldProfile
from continuum.noise_correlation import (
    effective_dof,
    error_with_known_part,
    pooled_block_covariance,
)
from continuum.options import (
    XI_KERNEL_CORRECTION,
    XI_NOISE_REPLICAS,
    XI_SIGNIFICANCE,
    XI_WALL_MARGIN,
    XI_WINDOW,
)
from continuum.rheology import JopLaw, LinearLaw


class DirectExtractionError(ValueError):
    """The tables do not determine xi (one line naming why)."""


@dataclass(frozen=True)
class DirectOptions:
    window: float = XI_WINDOW  # half-width of the local fit, in kernel widths
    wall_margin: float = XI_WALL_MARGIN  # bins closer to a wall (kernel widths) are masked
    z: float = XI_SIGNIFICANCE  # significance (in standard errors) of g - g_loc and mu - mu_s
    z_lap: float = 2.0  # significance of lap g
    min_points: int = 5  # bins in a local fit (>= 4 for a quadratic with one spare)
    kernel_shift: float = math.inf  # mask points whose estimated kernel bias of xi^2 exceeds it
    kernel_correction: bool = XI_KERNEL_CORRECTION  # correct A and nu for the kernel's bias
    noise_replicas: int = XI_NOISE_REPLICAS  # noisy model tables for the noise's bias (0: none)
    replica_seed: int = 0  # their random numbers (fixed: the result is reproducible)


def make_law(law: str, params: dict):
    """The rheology law object of ``params`` (no validity check, for trial parameters)."""
    if law == "linear":
        return LinearLaw(mu_s=params["mu_s"], b=params["b"])
    cls = JopLaw
    obj = SimpleNamespace(mu_s=params["mu_s"], mu_2=params["mu_2"], I_0=params["I_0"])
    return SimpleNamespace(
        mu_s=params["mu_s"], name="jop",
        inertial_number=lambda mu: cls.inertial_number(obj, np.minimum(
            mu, params["mu_2"] - 1e-12)),
        cooperativity_shape=lambda mu: cls.cooperativity_shape(obj, mu),
        friction=lambda i: cls.friction(obj, i))


def local_fluidity(law_obj, mu, p, d, rho_s):
    """g_loc = sqrt(p/rho_s)/d I(mu)/mu (the Material's formula, for trial law objects)."""
    inertial = law_obj.inertial_number(mu)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.sqrt(np.maximum(p, 0.0) / rho_s) / d * inertial / mu
    return np.where(inertial > 0, out, 0.0)


def correlation(x: np.ndarray, width: float) -> np.ndarray:
    """Correlation of kernel-smoothed noise between bins: exp(-(x_k - x_l)^2 / (4 w^2))."""
    return np.exp(-((x[:, None] - x[None, :]) ** 2) / (4.0 * width**2))


def local_quadratic_maps(x, g_err, usable, width, opts: DirectOptions):
    """Rows G0, G1, G2 (n, n) with c_j(x_i) = G_j[i] @ g, and a mask of the bins fitted."""
    n = x.size
    maps = np.zeros((3, n, n))
    fitted = np.zeros(n, bool)
    for i in range(n):
        if not usable[i]:
            continue
        near = usable & (np.abs(x - x[i]) <= opts.window * width)
        idx = np.flatnonzero(near)
        if idx.size < opts.min_points or np.all(x[idx] >= x[i]) or np.all(x[idx] <= x[i]):
            continue
        dx = x[idx] - x[i]
        weight = np.exp(-0.5 * (dx / width) ** 2) / g_err[idx] ** 2
        design = np.vander(dx, 3, increasing=True)
        normal = design.T @ (weight[:, None] * design)
        try:
            solve = np.linalg.solve(normal, design.T * weight)  # (3, |idx|)
        except np.linalg.LinAlgError:
            continue
        maps[:, i, idx] = solve
        fitted[i] = True
    return maps[0], maps[1], maps[2], fitted


@dataclass
class TableExtraction:
    """One table's linear maps and masks (independent of the local law's parameters)."""

    profile: FieldProfile
    ghat: np.ndarray  # smoothed g (c0)
    lap: np.ndarray  # lap g (1/length^2)
    G0: np.ndarray
    Glap: np.ndarray
    cov_g: np.ndarray
    cov_mu: np.ndarray
    cov_p: np.ndarray
    base_reason: np.ndarray  # object array: "" where the bin may be used
    dlng_dx: np.ndarray  # g'/g from the local fit
    dmu_dx: np.ndarray  # mu' from the same local fit applied to mu
    # time blocks' deviations from their mean of g, mu, p ((nb, n) each; 0 at invalid bins),
    # or None: the kernel model's covariance (module docstring)
    block_dev: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
    G1: np.ndarray | None = None  # the local fit's slope map
    # the kernel model's var(G0 g), var(Glap g), cov(G0 g, Glap g) per bin, and the blocks'
    # (G0 dg_b, Glap dg_b) ((nb, n) each, None without blocks): the maps' noise, computed once
    g_map_variances: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
    block_maps: tuple[np.ndarray, np.ndarray] | None = None

    def with_values(self, profile: FieldProfile) -> TableExtraction:
        """This table with ``profile``'s values of g and mu (same bins, errors and masks): the
        same maps, covariances, blocks and masks, the fitted quantities recomputed."""
        valid = self.base_reason != "empty_or_nan"
        g = np.where(valid, profile.values["g"], 0.0)
        mu = np.where(valid, profile.values["mu"], 0.0)
        ghat = self.G0 @ g
        with np.errstate(divide="ignore", invalid="ignore"):
            dlng = (self.G1 @ g) / ghat
        return dataclasses.replace(self, profile=profile, ghat=ghat, lap=self.Glap @ g,
                                   dlng_dx=dlng, dmu_dx=self.G1 @ mu)


MIN_BLOCKS = 5  # time blocks below which a table's empirical covariance is not used
NOISE_BIAS_FLAG = 0.10  # a noise bias of the direct A beyond this fraction is flagged


def block_deviations(profile: FieldProfile, valid: np.ndarray):
    """(dg_b, dmu_b, dp_b), (nb, n) each, zero at the bins that are not ``valid``; None without
    usable blocks (fewer than MIN_BLOCKS, a field missing, or a non-finite value at a valid
    bin)."""
    devs = [profile.block_deviations(name) for name in ("g", "mu", "p")]
    if any(d is None for d in devs) or profile.n_blocks < MIN_BLOCKS:
        return None
    if not all(np.isfinite(d[:, valid]).all() for d in devs):
        return None
    return tuple(np.where(valid[None, :], d, 0.0) for d in devs)


def prepare_table(profile: FieldProfile, opts: DirectOptions) -> TableExtraction:
    x = profile.x
    valid = profile.valid()
    reason = np.full(x.size, "", dtype=object)
    reason[~valid] = "empty_or_nan"
    if profile.steady is False:
        reason[valid] = "unsteady_window"
    near_wall = profile.wall_distance() < opts.wall_margin * profile.width
    reason[(reason == "") & near_wall] = "near_wall"
    usable_for_fit = valid & ~near_wall
    g_err = profile.errors["g"]
    G0, G1, G2, fitted = local_quadratic_maps(x, np.where(valid, g_err, 1.0), usable_for_fit,
                                              profile.width, opts)
    reason[(reason == "") & ~fitted] = "too_few_bins_for_fit"
    Glap = 2.0 * G2 + (G1 / x[:, None] if profile.polar else 0.0)
    g = np.where(valid, profile.values["g"], 0.0)
    R = correlation(x, profile.width)

    def cov(name):
        err = np.where(valid, profile.errors[name], 0.0)
        return err[:, None] * R * err[None, :]

    mu = np.where(valid, profile.values["mu"], 0.0)
    ghat = G0 @ g
    with np.errstate(divide="ignore", invalid="ignore"):
        dlng = (G1 @ g) / ghat
    cov_g = cov("g")
    G0C = G0 @ cov_g
    blocks = block_deviations(profile, valid)
    return TableExtraction(
        profile, ghat, Glap @ g, G0, Glap, cov_g, cov("mu"), cov("p"), reason, dlng, G1 @ mu,
        blocks, G1, (_rowdot(G0C, G0), _rowdot(Glap @ cov_g, Glap), _rowdot(G0C, Glap)),
        None if blocks is None else (blocks[0] @ G0.T, blocks[0] @ Glap.T))


@dataclass
class PointSet:
    """Per-point quantities of one table under given law parameters."""

    mu: np.ndarray
    p: np.ndarray
    g_loc: np.ndarray
    M: np.ndarray  # ghat - g_loc
    D: np.ndarray  # d^2 lap g
    dgl_dmu: np.ndarray
    dgl_dp: np.ndarray
    distance: np.ndarray  # mu - mu_s
    shape: np.ndarray
    dshape_dmu: np.ndarray


def point_set(t: TableExtraction, law: str, params: dict) -> PointSet:
    prof = t.profile
    mu = prof.values["mu"]
    p = prof.values["p"]
    obj = make_law(law, params)
    gl = local_fluidity(obj, mu, p, prof.d, prof.rho_s)
    h = 1e-6
    gl_mu = (local_fluidity(obj, mu + h, p, prof.d, prof.rho_s)
             - local_fluidity(obj, mu - h, p, prof.d, prof.rho_s)) / (2 * h)
    with np.errstate(divide="ignore", invalid="ignore"):
        gl_p = np.where(p > 0, 0.5 * gl / p, 0.0)
    shape = np.asarray(obj.cooperativity_shape(mu), float)
    dshape = (np.asarray(obj.cooperativity_shape(mu + h)) - np.asarray(
        obj.cooperativity_shape(mu - h))) / (2 * h)
    return PointSet(mu, p, gl, t.ghat - gl, prof.d**2 * t.lap, gl_mu, gl_p,
                    mu - params["mu_s"], shape, dshape)


def _rowdot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """sum_j a_ij b_ij: the diagonal of a b^T (with a = J C: of J C J^T) without forming it."""
    return np.sum(a * b, axis=1)


def point_variances(t: TableExtraction, ps: PointSet, noise: str = "auto"):
    """Per bin var(M), var(lap g) and cov(M, lap g), M = ghat - g_loc(mu, p).

    ``auto`` with time blocks (``t.block_dev``): the blocks' empirical variances of the mean,
    sum_b dM_b^2 / (nb (nb - 1)) with dM_b = G0 dg_b - g_loc,mu dmu_b - g_loc,p dp_b and
    dL_b = Glap dg_b (the linearised block jackknife of the module docstring: it holds the
    bins' real correlation and that between g, mu and p); else (``kernel``, or no blocks) the
    kernel model's covariances, g, mu and p independent."""
    if noise == "auto" and t.block_dev is not None:
        _, dmu, dp = t.block_dev
        dG0, dL = t.block_maps  # (nb, n)
        nb = dmu.shape[0]
        dM = dG0 - ps.dgl_dmu * dmu - ps.dgl_dp * dp
        norm = nb * (nb - 1)
        return (np.sum(dM**2, axis=0) / norm, np.sum(dL**2, axis=0) / norm,
                np.sum(dM * dL, axis=0) / norm)
    var_G0, var_L, cov_ML = t.g_map_variances
    var_M = var_G0 + ps.dgl_dmu**2 * np.diag(t.cov_mu) + ps.dgl_dp**2 * np.diag(t.cov_p)
    return var_M, var_L, cov_ML


def masks(t: TableExtraction, ps: PointSet, law: str, params: dict,
          opts: DirectOptions) -> tuple[np.ndarray, dict]:
    """Reasons per bin ("ok" where used) and the standard errors of M, D and xi (from the
    table's time blocks where it has them, else the kernel model: :func:`point_variances`)."""
    prof = t.profile
    reason = t.base_reason.copy()
    var_M, var_L, cov_ML = point_variances(t, ps)
    sig_M, sig_L = np.sqrt(np.maximum(var_M, 0)), np.sqrt(np.maximum(var_L, 0))
    open_ = reason == ""
    mu_err = prof.errors["mu"]
    reason[open_ & (np.abs(ps.distance) < opts.z * mu_err)] = "mu_near_mu_s"
    if law == "jop":
        reason[(reason == "") & (ps.mu >= params["mu_2"])] = "mu_above_mu_2"
    reason[(reason == "") & (np.abs(t.lap) < opts.z_lap * sig_L)] = "lap_g_not_significant"
    with np.errstate(divide="ignore", invalid="ignore"):
        shift = prof.width**2 * np.abs(t.dmu_dx / ps.distance) * np.abs(t.dlng_dx)
    reason[(reason == "") & ~(shift <= opts.kernel_shift)] = "kernel_bias"
    reason[(reason == "") & (np.abs(ps.M) < opts.z * sig_M)] = "g_minus_g_loc_not_significant"
    with np.errstate(divide="ignore", invalid="ignore"):
        xi2 = ps.M / t.lap
        rel2 = var_M / ps.M**2 + var_L / t.lap**2 - 2 * cov_ML / (ps.M * t.lap)
        xi = np.where(xi2 > 0, np.sqrt(np.abs(xi2)), np.nan)
        xi_err = np.where(xi2 > 0, 0.5 * xi * np.sqrt(np.maximum(rel2, 0)), np.nan)
    reason[(reason == "") & ~(xi2 > 0)] = "xi2_negative"
    reason[reason == ""] = "ok"
    return reason, {"xi": xi, "xi_err": xi_err, "lap_err": sig_L, "M_err": sig_M}


def _alpha(ps: PointSet, nu: float = 0.5):
    """a = |mu - mu_s|^(2 nu) / shape and d a / d mu."""
    dist = np.abs(ps.distance)
    sign = np.sign(ps.distance)
    with np.errstate(divide="ignore", invalid="ignore"):
        alpha = dist ** (2 * nu) / ps.shape
        dalpha = (2 * nu * dist ** (2 * nu - 1) * sign - alpha * ps.dshape_dmu) / ps.shape
    return np.nan_to_num(alpha), np.nan_to_num(dalpha)


def _residual_parts(t: TableExtraction, ps: PointSet, u: np.ndarray, nu: float, beta: float):
    """(r_k, J_g, J_mu, J_p, idx) of r_k = a_k M_k - beta D_k at the used points idx (a with
    exponent nu), the Jacobians mapping the table's g, mu and p onto r; J_g = a G0 - c Glap
    (rows idx) is given as (a, c = beta d^2)."""
    idx = np.flatnonzero(u)
    alpha, dalpha = _alpha(ps, nu)
    r = alpha[idx] * ps.M[idx] - beta * ps.D[idx]
    J_g = (alpha[idx], beta * t.profile.d ** 2)
    jm = dalpha[idx] * ps.M[idx] - alpha[idx] * ps.dgl_dmu[idx]
    jp = -alpha[idx] * ps.dgl_dp[idx]
    return r, J_g, jm, jp, idx


def _g_jacobian(t: TableExtraction, J_g, idx) -> np.ndarray:
    """The rows a_k G0_k - c Glap_k of J_g (:func:`_residual_parts`)."""
    a, c = J_g
    return a[:, None] * t.G0[idx] - c * t.Glap[idx]


def _variance_diag(t: TableExtraction, J_g, jm, jp, idx) -> np.ndarray:
    """var(r_k) of the kernel model: with J_g = a G0 - c Glap, J_g C J_g^T's diagonal is
    a^2 var(G0 g) - 2 a c cov(G0 g, Glap g) + c^2 var(Glap g)."""
    a, c = J_g
    var_G0, var_L, cov_G0L = (v[idx] for v in t.g_map_variances)
    return (a**2 * var_G0 - 2 * a * c * cov_G0L + c**2 * var_L
            + jm**2 * np.diag(t.cov_mu)[idx] + jp**2 * np.diag(t.cov_p)[idx])


def _full_covariance(t: TableExtraction, J_g, jm, jp, idx) -> np.ndarray:
    J_g = _g_jacobian(t, J_g, idx)
    return (J_g @ t.cov_g @ J_g.T + jm[:, None] * t.cov_mu[np.ix_(idx, idx)] * jm[None, :]
            + jp[:, None] * t.cov_p[np.ix_(idx, idx)] * jp[None, :])


def _standardised(theta, tables, sets, used, fit_nu: bool) -> np.ndarray:
    """r_k / sd(r_k) at parameters theta = (beta,) or (beta, nu): the effective-variance chi^2
    (errors in M and in D both enter, so the estimate is not attenuated by noise in lap g)."""
    beta, nu = theta[0], (theta[1] if fit_nu else 0.5)
    out = []
    for t, ps, u in zip(tables, sets, used, strict=True):
        if u.any():
            r, J_g, jm, jp, idx = _residual_parts(t, ps, u, nu, beta)
            out.append(r / np.sqrt(np.maximum(_variance_diag(t, J_g, jm, jp, idx), 1e-300)))
    return np.concatenate(out)


def _fit(tables, sets, used, fit_nu: bool, start, noise: str = "auto",
         covariance: bool = True):
    """Effective-variance fit of beta (= A^2 or C^2) [and nu]; sandwich covariance
    (:func:`_sandwich`; None without ``covariance``)."""
    lower = [0.0, 0.0] if fit_nu else [0.0]
    upper = [np.inf, 3.0] if fit_nu else [np.inf]
    result = least_squares(_standardised, start, bounds=(lower, upper), x_scale="jac",
                           args=(tables, sets, used, fit_nu), xtol=1e-12, ftol=1e-12)
    if not covariance:
        return result.x, None
    return result.x, _sandwich(result.x, tables, sets, used, fit_nu, noise)


def _sandwich(theta, tables, sets, used, fit_nu: bool, noise: str = "auto") -> np.ndarray:
    """H^-1 B H^-1 at ``theta``; B from each table's time blocks where it has them (``noise``
    ``auto``) or from the kernel model (``kernel``, or a table without blocks)."""
    return sum(_sandwich_parts(theta, tables, sets, used, fit_nu, noise)[0])


def _sandwich_parts(theta, tables, sets, used, fit_nu: bool, noise: str = "auto"
                    ) -> tuple[list[np.ndarray], list[float]]:
    """Each table's part H^-1 B_t H^-1 of :func:`_sandwich` and the degrees of freedom of its
    B_t (nb - 1 from nb time blocks, inf from the kernel model)."""
    beta, nu = theta[0], (theta[1] if fit_nu else 0.5)
    H = np.zeros((theta.size, theta.size))
    B_parts, dofs = [], []
    for t, ps, u in zip(tables, sets, used, strict=True):
        if not u.any():
            continue
        r, J_g, jm, jp, idx = _residual_parts(t, ps, u, nu, beta)
        W = 1.0 / np.maximum(_variance_diag(t, J_g, jm, jp, idx), 1e-300)
        alpha, _ = _alpha(ps, nu)
        cols = [-ps.D[idx]]
        if fit_nu:
            cols.append(2 * np.log(np.abs(ps.distance[idx])) * alpha[idx] * ps.M[idx])
        J = np.column_stack(cols)
        WJ = W[:, None] * J
        H += J.T @ WJ
        if noise == "auto" and t.block_dev is not None:
            _, dmu, dp = t.block_dev
            dG0, dL = t.block_maps
            a, c = J_g
            dr = a * dG0[:, idx] - c * dL[:, idx] + dmu[:, idx] * jm + dp[:, idx] * jp
            projected = dr @ WJ
            nb = dmu.shape[0]
            B_parts.append(projected.T @ projected / (nb * (nb - 1)))
            dofs.append(float(nb - 1))
        else:
            B_parts.append(WJ.T @ _full_covariance(t, J_g, jm, jp, idx) @ WJ)
            dofs.append(math.inf)
    Hinv = np.linalg.pinv(H)
    if not B_parts:
        return [np.zeros_like(H)], [math.inf]
    return [Hinv @ B @ Hinv for B in B_parts], dofs


def _covariance_and_dof(theta, tables, sets, used, fit_nu: bool, k: int
                        ) -> tuple[np.ndarray, float]:
    """The sandwich covariance at ``theta`` and the degrees of freedom of parameter k's
    variance (noise_correlation.effective_dof over the tables' parts)."""
    parts, dofs = _sandwich_parts(theta, tables, sets, used, fit_nu)
    return sum(parts), effective_dof([part[k, k] for part in parts], dofs)


def _replicas_dof(var_sandwich: float, replicas_sd: float, dof_sandwich: float,
                  n_replicas: int) -> float:
    """Degrees of freedom of the statistical variance max(sandwich, replicas' spread^2) +
    spread^2 / N. The replicas' noise is drawn with the tables' covariance, so their spread
    carries its dof as well as its own N - 1: relative variances add,
    1 / dof = 1 / dof_sandwich + 1 / (N - 1); their mean's term has N - 1."""
    spread2 = replicas_sd**2
    dof_main = dof_sandwich if var_sandwich >= spread2 else 1.0 / (
        1.0 / dof_sandwich + 1.0 / max(n_replicas - 1, 1))
    return effective_dof([max(var_sandwich, spread2), spread2 / n_replicas],
                         [dof_main, float(n_replicas - 1)])


def _start_A2(sets, used) -> float:
    num = den = 0.0
    for ps, u in zip(sets, used, strict=True):
        alpha, _ = _alpha(ps)
        num += float(np.sum(alpha[u] * ps.M[u] * ps.D[u]))
        den += float(np.sum(ps.D[u] ** 2))
    return max(num / den, 1e-6) if den > 0 else 0.25


def model_profile(profile: FieldProfile, law: str, params: dict, A: float,
                  nodes: int = 2001) -> FieldProfile:
    """The table ``profile`` as the nonlocal model at (``params``, ``A``) would fill it without
    noise: its case solved under its own measured loading (field_profiles.solver_case, drive
    stress: the measured wall shear stress, so that the model's mu(x), on which xi depends, is
    the table's; where the table lacks it, or gravity drives the flow, the measured wall speed),
    tau, p and the shear rate smoothed with the table's kernel width at its bins
    (calibration_synthetic.gaussian_smooth, as the inverse fit smooths), mu = tau/p,
    g = gamma_dot/mu; the table's errors (the fit's weights) and masks kept, no time blocks.
    Raises continuum.case.CaseError where the model does not flow (a plug)."""
    from continuum.calibration_synthetic import gaussian_smooth
    from continuum.field_profiles import solver_case, solver_material
    from continuum.steady import solve

    case = solver_case(profile, solver_material(law, params, A), "stress").case
    solution = solve(case, "nonlocal", nodes).table
    x = solution[profile.coordinate].to_numpy()
    smooth = {name: gaussian_smooth(x, solution[name].to_numpy(), profile.x, profile.width)
              for name in ("tau", "p", "gamma_dot")}
    model = copy.copy(profile)
    model.values = dict(profile.values)
    with np.errstate(divide="ignore", invalid="ignore"):
        mu = smooth["tau"] / smooth["p"]
        model.values.update(mu=mu, p=smooth["p"], g=smooth["gamma_dot"] / mu)
    model.blocks = None
    return model


def _model_tables(tables, used, law: str, params: dict, A: float, opts: DirectOptions):
    """(model tables, the data's tables, used points, notes) for the data tables with used
    points, each paired with its :func:`model_profile` at (``params``, ``A``), prepared; the
    tables the model cannot solve (a plug) are left out with a note."""
    from continuum.case import CaseError

    model, data, kept_used, notes = [], [], [], {}
    for t, u in zip(tables, used, strict=True):
        if not u.any():
            continue
        try:
            model.append(prepare_table(model_profile(t.profile, law, params, A), opts))
        except CaseError as exc:
            notes[t.profile.name] = f"left out: {exc}"
            continue
        data.append(t)
        kept_used.append(u)
    return model, data, kept_used, notes


def kernel_bias(tables, used, law: str, params: dict, A: float, nu_theta,
                opts: DirectOptions) -> dict:
    """The kernel's bias of the direct A and nu at (``params``, ``A``), measured on the model.

    The kernel averages g over ~w around each bin while xi varies there (1/xi^2 ~ |mu - mu_s|,
    weighted by g, which grows over xi), so the extraction reads a xi shifted by ~w^2/xi: A is
    biased high as w^2 (docs/calibration.md, kernel-width bias). That bias is a property of the
    smoothing, not of the noise, so it is measured by running the same extraction (the same used
    points, the same weights) on noise-free tables that the nonlocal model at the extracted A
    fills (:func:`model_profile`): A_model there against the model's A, nu_model against its
    1/2. :func:`extract` corrects A multiplicatively (the bias is relative), iterating to the A
    whose model tables the extraction reads as the measured A, and nu additively
    (nu - (nu_model - 1/2) at that A). It assumes that the model's profiles have the DEM's
    shape near the used points (their creep decay); on tables the model made it removes the
    bias (tests/test_calibration_nonlocal.py). ``tables``: the data's :func:`prepare_table`
    results, ``used`` their used points. Tables the model cannot solve (a plug) are left out of
    it."""
    kept, _, kept_used, notes = _model_tables(tables, used, law, params, A, opts)
    if not kept:
        return {"applied": False, "notes": notes | {"all": "no table the model solves"}}
    sets = [point_set(t, law, params) for t in kept]
    # the model's tables must carry the information the data carry (a curvature of g at the
    # used points): plane shear between Neumann walls, e.g., is homogeneous in the model
    curvature_model = math.sqrt(sum(float(np.sum(t.lap[u] ** 2))
                                    for t, u in zip(kept, kept_used, strict=True)))
    curvature_data = math.sqrt(sum(float(np.sum(t.lap[u] ** 2))
                                   for t, u in zip(tables, used, strict=True)))
    if not curvature_model > 0.01 * curvature_data:
        return {"applied": False, "notes": notes | {"all": (
            f"the model's tables have almost no curvature of g at the used points "
            f"(|lap g| {curvature_model:.2g} against the data's {curvature_data:.2g}): the "
            "bias is not measured (e.g. plane shear between Neumann walls is homogeneous in "
            "the model)")}}
    a2_model = float(_fit(kept, sets, kept_used, False, np.array([A**2]))[0][0])
    nu_model = float(_fit(kept, sets, kept_used, True, np.asarray(nu_theta, float))[0][1])
    A_model = math.sqrt(max(a2_model, 0.0))
    return {"applied": A_model > 0, "A_model": A_model, "relative_bias_A": A_model / A - 1.0,
            "nu_model": nu_model, "bias_nu": nu_model - 0.5,
            "n_tables": len(kept), "notes": notes,
            "method": "the extraction's own fit (same points and weights) on noise-free "
                      "tables of the nonlocal model, smoothed with each table's kernel width: "
                      "A such that A_model(A) = the measured A; nu - (nu_model - 1/2)"}


def noise_draws(t: TableExtraction, rng: np.random.Generator, n: int):
    """``n`` draws (n, bins) each of the noise of g, mu and p with table ``t``'s covariance.

    With time blocks: the blocks' covariance of the mean with each bin's own variance and the
    bins' and the fields' correlations (g = gamma_dot / mu: anticorrelated with mu) pooled
    along the profile over +-ERROR_POOL_WIDTHS kernel widths
    (noise_correlation.pooled_block_covariance): full rank, where the blocks' own covariance
    spans nb - 1 directions only (too few for the extraction's non-linear point selection;
    its draws sum_b z_b dF_b / sqrt(nb (nb - 1)) remain where the bins are not uniform);
    else the kernel model's, g, mu and p independent, each diag(err) R diag(err)."""
    if t.block_dev is not None:
        nbins = t.profile.x.size
        cov = pooled_block_covariance(t.block_dev, t.profile.valid(), t.profile.x,
                                      ERROR_POOL_WIDTHS * t.profile.width)
        if cov is None:
            nb = t.block_dev[0].shape[0]
            z = rng.standard_normal((n, nb)) / math.sqrt(nb * (nb - 1))
            return tuple(z @ dev for dev in t.block_dev)
        joint = _draw(cov, rng, n)
        return tuple(joint[:, k * nbins:(k + 1) * nbins] for k in range(3))
    return tuple(_draw(cov, rng, n) for cov in (t.cov_g, t.cov_mu, t.cov_p))


def _draw(cov: np.ndarray, rng: np.random.Generator, n: int) -> np.ndarray:
    """``n`` draws of Gaussian noise with covariance ``cov`` (positive semi-definite)."""
    lam, vec = np.linalg.eigh(cov)
    root = vec * np.sqrt(np.clip(lam, 0.0, None))
    return rng.standard_normal((n, cov.shape[0])) @ root.T


def noise_bias(tables, used, law: str, params: dict, A: float, opts: DirectOptions) -> dict:
    """The whole extraction's bias and spread under the data's noise, at (``params``, ``A``).

    :func:`kernel_bias` holds the data's used points, so it measures the smoothing's bias only.
    The noise adds one of its own: points are selected on the significance of a noisy lap g
    and g - g_loc (a point whose noise raised |lap g| is kept more often, and reads xi too
    short), and the fit's weights and the ratio of noisy M and lap g are not linear in the
    noise: on the synthetic tables of tests/test_calibration_nonlocal.py (w = 0.5 d) A is read
    1 % low, 0.7 of its standard error. It is measured by a parametric bootstrap: the whole
    extraction (masks, weights, fit of A and of nu) is run on ``opts.noise_replicas`` copies of
    the model's tables (:func:`model_profile`), each given noise with the data's covariance
    (:func:`noise_draws`), their masks reading the data's noise statistics. The replicas'
    mean A_rep contains the kernel's and the noise's bias together; :func:`extract` takes one
    more step of its fixed point with it, A <- A A_raw / A_rep, nu <- nu_raw - (nu_rep - 1/2).
    Their standard deviation is the extraction's spread under that noise, with what the
    sandwich's linearisation leaves out. Replicas with fewer than 3 used points are not
    counted (``n_failed``)."""
    model, data, kept_used, notes = _model_tables(tables, used, law, params, A, opts)
    if not model:
        return {"applied": False, "notes": notes | {"all": "no table the model solves"}}
    n = opts.noise_replicas
    rng = np.random.default_rng(opts.replica_seed)
    draws = [noise_draws(t, rng, n) for t in data]
    amplitudes, exponents = [], []
    for k in range(n):
        replicas = []
        for m, t, (dg, dmu, dp) in zip(model, data, draws, strict=True):
            prof = copy.copy(m.profile)
            prof.values = dict(prof.values, g=prof.values["g"] + dg[k],
                               mu=prof.values["mu"] + dmu[k], p=prof.values["p"] + dp[k])
            replicas.append(t.with_values(prof))
        sets = [point_set(t, law, params) for t in replicas]
        rep_used = [masks(t, ps, law, params, opts)[0] == "ok"
                    for t, ps in zip(replicas, sets, strict=True)]
        if sum(int(u.sum()) for u in rep_used) < 3:
            continue
        a2 = float(_fit(replicas, sets, rep_used, False, np.array([A**2]),
                        covariance=False)[0][0])
        nu = float(_fit(replicas, sets, rep_used, True, np.array([max(a2, 1e-6), 0.5]),
                        covariance=False)[0][1])
        if a2 > 0:
            amplitudes.append(math.sqrt(a2))
            exponents.append(nu)
    if len(amplitudes) < max(3, n // 2):
        return {"applied": False, "notes": notes | {"all": (
            f"{len(amplitudes)} of {n} noisy replicas had 3 or more used points")}}
    amplitudes, exponents = np.array(amplitudes), np.array(exponents)
    return {"applied": True, "A": A, "A_replicas_mean": float(amplitudes.mean()),
            "A_replicas_sd": float(amplitudes.std(ddof=1)),
            "nu_replicas_mean": float(exponents.mean()),
            "nu_replicas_sd": float(exponents.std(ddof=1)),
            "n_replicas": int(amplitudes.size), "n_failed": n - int(amplitudes.size),
            "seed": opts.replica_seed, "notes": notes,
            "method": "the whole extraction (masks, weights, fits) on noisy copies of the "
                      "nonlocal model's tables, the noise with each data table's covariance "
                      "(time blocks: their variances, correlations pooled along the profile; "
                      "else the kernel model)"}


def extract(profiles, law: str, params: dict, param_cov: dict | None = None,
            opts: DirectOptions = DirectOptions()) -> tuple[dict, pd.DataFrame]:
    """A, nu and the per-point table (``xi.csv``) from the field tables ``profiles``.

    ``param_cov``: {"params": [names], "matrix": covariance} of the local law's fitted
    parameters, propagated into A's error. Raises :class:`DirectExtractionError` when the tables
    do not determine A (no resolvable lap g, mu range not reaching mu_s).
    """
    tables = [prepare_table(p, opts) for p in profiles]
    sets = [point_set(t, law, params) for t in tables]
    mu_s = params["mu_s"]
    open_mu = np.concatenate([ps.mu[t.base_reason == ""] for t, ps in zip(tables, sets,
                                                                           strict=True)])
    if open_mu.size == 0:
        raise DirectExtractionError(
            "no bins left for the direct extraction in " + ", ".join(p.name for p in profiles)
            + " (all empty, unsteady or within the wall margin)")
    if not open_mu.min() <= mu_s <= open_mu.max():
        raise DirectExtractionError(
            f"mu range {open_mu.min():.4g} .. {open_mu.max():.4g} of the nonlocal tables "
            f"({', '.join(p.name for p in profiles)}) does not reach mu_s = {mu_s:.4g}: the "
            "cooperative (creeping) zone is not probed, A is not determined")
    rows, used, extra = [], [], []
    for t, ps in zip(tables, sets, strict=True):
        reason, info = masks(t, ps, law, params, opts)
        u = reason == "ok"
        used.append(u)
        extra.append(info)
        prof = t.profile
        rows.append(pd.DataFrame({
            "case": prof.name, "coordinate": prof.x, "mu": ps.mu, "p": ps.p,
            "g": prof.values["g"], "g_loc": ps.g_loc, "lap_g": t.lap, "lap_g_err": info["lap_err"],
            "xi": info["xi"], "xi_err": info["xi_err"], "used": u.astype(int), "reason": reason}))
    xi_table = pd.concat(rows, ignore_index=True)
    n_used = int(sum(u.sum() for u in used))
    if n_used < 3:
        counts = xi_table["reason"].value_counts().to_dict()
        raise DirectExtractionError(
            f"no resolvable lap g: {n_used} usable points in "
            f"{', '.join(p.name for p in profiles)} (reasons: "
            + ", ".join(f"{k} {v}" for k, v in counts.items()) + "); need >= 3")
    start = _start_A2(sets, used)
    theta, _ = _fit(tables, sets, used, False, np.array([start]), covariance=False)
    cov_a2, dof_A = _covariance_and_dof(theta, tables, sets, used, False, 0)
    a2, var_a2 = float(theta[0]), float(cov_a2[0, 0])
    if not a2 > 0:
        raise DirectExtractionError(f"direct fit gives A^2 = {a2:.3g} <= 0: the data "
                                    "contradict the model's sign (g - g_loc vs lap g)")
    A = math.sqrt(a2)
    var_A = var_a2 / (4 * a2)
    var_A_kernel = float(_sandwich(theta, tables, sets, used, False, "kernel")[0, 0]) / (4 * a2)
    theta, _ = _fit(tables, sets, used, True, np.array([a2, 0.5]), covariance=False)
    cov_nu, dof_nu = _covariance_and_dof(theta, tables, sets, used, True, 1)
    law_var = nu_law_var = 0.0
    dA_dlaw: dict[str, float] = {}
    if param_cov and param_cov.get("params"):
        # the local law's errors: numerical dA/dtheta_l and dnu/dtheta_l of the re-fits (the
        # used points held), propagated with the law's covariance
        names = param_cov["params"]
        cov = np.asarray(param_cov["matrix"], float)
        grad, grad_nu = [], []
        for name in names:
            h = max(1e-6, 1e-3 * math.sqrt(max(cov[names.index(name)][names.index(name)], 0)))
            vals, nus = [], []
            for sign in (1, -1):
                trial = dict(params, **{name: params[name] + sign * h})
                trial_sets = [point_set(t, law, trial) for t in tables]
                trial_fit = _fit(tables, trial_sets, used, False, np.array([a2]))[0]
                vals.append(math.sqrt(max(float(trial_fit[0]), 0.0)))
                nus.append(float(_fit(tables, trial_sets, used, True, theta)[0][1]))
            grad.append((vals[0] - vals[1]) / (2 * h))
            grad_nu.append((nus[0] - nus[1]) / (2 * h))
        grad, grad_nu = np.array(grad), np.array(grad_nu)
        dA_dlaw = {name: float(g) for name, g in zip(names, grad, strict=True)}
        law_var = float(grad @ cov @ grad)
        nu_law_var = float(grad_nu @ cov @ grad_nu)
    nu_stat = math.sqrt(max(cov_nu[1, 1], 0.0))
    A_raw, nu_raw = A, float(theta[1])
    bias = {"applied": False, "notes": {"all": "not asked"}}
    if opts.kernel_correction:
        # the A whose model tables the extraction reads as A_raw (fixed point: A <- A A_raw /
        # A_model(A); the first step is the first-order correction)
        for step in range(1, 11):
            bias = kernel_bias(tables, used, law, params, A, theta, opts)
            bias["iterations"] = step
            if not bias["applied"]:
                A = A_raw
                break
            A_next = A * A_raw / bias["A_model"]
            bias["converged"] = abs(A_next / A - 1.0) < 1e-3
            A = A_next
            if bias["converged"]:
                break
    # A's errors stay those of the value as read: the correction itself varies with the data
    # (the used points, the local law), so scaling them with it understates them (block
    # bootstrap of the default campaign: spread 1.56 times the scaled error, 1.08 the unscaled)
    if bias["applied"]:
        theta = np.array([theta[0], nu_raw - bias["bias_nu"]])
    noise = {"applied": False, "notes": {"all": "not asked" if opts.noise_replicas <= 0 else
                                         "no kernel-bias correction to refine"}}
    var_A_sandwich, nu_stat_sandwich = var_A, nu_stat
    if bias["applied"] and opts.noise_replicas > 0:
        noise = noise_bias(tables, used, law, params, A, opts)
    if noise["applied"]:
        # one more step of the fixed point with the noisy replicas' mean (noise_bias); the
        # errors: the replicas' spread where it exceeds the sandwich's, and their mean's own
        noise["relative_bias_A"] = noise["A_replicas_mean"] / A_raw - 1.0
        A = A * A_raw / noise["A_replicas_mean"]
        theta = np.array([theta[0], nu_raw - (noise["nu_replicas_mean"] - 0.5)])
        n_rep = noise["n_replicas"]
        root_n = math.sqrt(n_rep)
        dof_A = _replicas_dof(var_A, noise["A_replicas_sd"], dof_A, n_rep)
        dof_nu = _replicas_dof(nu_stat**2, noise["nu_replicas_sd"], dof_nu, n_rep)
        var_A = (max(var_A, noise["A_replicas_sd"] ** 2)
                 + (noise["A_replicas_sd"] / root_n) ** 2)
        nu_stat = math.hypot(max(nu_stat, noise["nu_replicas_sd"]),
                             noise["nu_replicas_sd"] / root_n)
    error_A, dof_A_total, interval_A = error_with_known_part(A, var_A, law_var, dof_A)
    nu_err, dof_nu_total, interval_nu = error_with_known_part(float(theta[1]), nu_stat**2,
                                                              nu_law_var, dof_nu)
    xi_used = xi_table.loc[xi_table["used"] == 1]
    widths = np.concatenate([np.full(u.sum(), t.profile.width) for t, u in zip(tables, used,
                                                                                strict=True)])
    xi_over_w = float(np.median(xi_used["xi"].to_numpy() / widths))
    result = {
        "value": A,
        "error": error_A,
        "error_statistical": math.sqrt(var_A),
        "error_from_local_law": math.sqrt(law_var),
        "dof": dof_A_total,
        "dof_statistical": dof_A,
        "interval_95": interval_A,
        "dA_dlaw": dA_dlaw,
        "error_statistical_sandwich": math.sqrt(var_A_sandwich),
        "error_statistical_kernel": math.sqrt(var_A_kernel),
        "value_uncorrected": A_raw,
        "kernel_bias": bias,
        "noise_bias": noise,
        "noise_covariance": {t.profile.name: ("blocks" if t.block_dev is not None else "kernel")
                             for t in tables},
        "n_points": n_used,
        "n_points_per_case": {t.profile.name: int(u.sum()) for t, u in zip(tables, used,
                                                                            strict=True)},
        "form": ("xi = A d sqrt((mu_2 - mu_s) / ((mu_2 - mu) |mu - mu_s|))" if law == "jop"
                 else "xi = A d / sqrt|mu - mu_s|"),
        "method": ("weighted least squares of |mu - mu_s| (g - g_loc) / shape = A^2 d^2 lap g "
                   "over the used points; lap g from local weighted quadratic fits over "
                   f"{opts.window:g} kernel widths; sandwich variance with the covariance of "
                   "the tables' time blocks (where they have them; noise_covariance) or "
                   "kernel-correlated bins (exp(-dx^2/4w^2)); local-law errors propagated; "
                   "corrected for the kernel's bias (kernel_bias) and the noise's "
                   "(noise_bias: the extraction re-run on noisy copies of the model's tables, "
                   "whose spread bounds the error from below)"),
        "masks": {"wall_margin_kernel_widths": opts.wall_margin, "significance_z": opts.z,
                  "window_kernel_widths": opts.window},
        "xi_over_kernel_width_median": xi_over_w,
    }
    if xi_over_w < 2.0:
        result["kernel_bias_flag"] = (
            f"median xi / w = {xi_over_w:.2g} < 2: the kernel smooths xi's variation; the "
            "direct A is biased high (docs/calibration.md, kernel-width bias)"
            + (f"; corrected by the model's own bias ({bias['relative_bias_A']:+.1%}), which "
               "assumes the model's profile shapes" if bias["applied"] else ""))
    if bias["applied"] and not bias["converged"]:
        result["kernel_correction_flag"] = (
            f"the kernel-bias correction did not converge in {bias['iterations']} steps (last "
            f"step {bias['A_model'] / A_raw - 1.0:+.2%} from the measured A): A_direct is its "
            "last iterate")
    if noise["applied"] and abs(noise["relative_bias_A"]) > NOISE_BIAS_FLAG:
        result["noise_bias_flag"] = (
            f"the noise biases the direct A by {noise['relative_bias_A']:+.1%} (noisy replicas "
            "of the model's tables): the correction rests on the tables' declared errors")
    elif bias["applied"] and opts.noise_replicas > 0 and not noise["applied"]:
        result["noise_bias_flag"] = ("the noise's bias of the direct A is not measured: "
                                     + "; ".join(noise["notes"].values()))
    nu = {"value": float(theta[1]), "value_uncorrected": nu_raw, "error": nu_err,
          "error_statistical": nu_stat, "error_statistical_sandwich": nu_stat_sandwich,
          "error_from_local_law": math.sqrt(nu_law_var),
          "interval_2sigma": [float(theta[1] - 2 * nu_err), float(theta[1] + 2 * nu_err)],
          "dof": dof_nu_total, "dof_statistical": dof_nu,
          "interval_95": interval_nu,
          "prefactor_C": math.sqrt(max(theta[0], 0.0)),
          "model": "xi = C d |mu - mu_s|^(-nu) sqrt(shape(mu)); Bouzid et al. PRL 2013: nu = 1/2"}
    if theta[1] <= 1e-6 or theta[1] >= 3.0 - 1e-6:
        nu["note"] = (f"nu = {theta[1]:.3g} at a bound of its search [0, 3]: the exponent is not "
                      "determined by these points (too narrow a range of |mu - mu_s|)")
        result["nu_flag"] = nu["note"]
    return {"A": result, "nu": nu}, xi_table
