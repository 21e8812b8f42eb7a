"""Wall layers and wall slip of plane shear from a coarse-grained DEM field table.

Rough walls perturb plane shear over a few grain diameters: the shear rate is higher near each
wall and the flowing layer slips on it. In the kinetic-elasto-plastic / fluidity picture (Rognon
et al., JFM 2015; the nonlocal granular fluidity model of Kamrin & Koval, PRL 2012, is the same
equation) the fluidity obeys g - g_loc = l^2 g'' with uniform stress, so with g = g_w at both walls

    gamma_dot(y) = gamma_dot_b + (gamma_dot_w - gamma_dot_b) cosh((y - H/2)/l) / cosh(H/(2 l))   (1)

(walls at y = 0 and y = H: the wall grains' centre lines, docs/contracts.md), gamma_dot_b the
far-bulk rate, gamma_dot_w the value of (1) at the walls, l the layer's decay length. In NGF,
l = xi = A d / sqrt(mu - mu_s) (:func:`rognon_scaling` uses this).

**The kernel.** The table's gamma_dot is the true profile convolved with the coarse-graining
kernel psi. cosh is an eigenfunction of convolution with an even kernel:
(psi * cosh(./l))(y) = M(l) cosh(y/l), M(l) = int psi(u) cosh(u/l) du (Gaussian of standard
deviation w: M = exp(w^2 / (2 l^2))), and a constant is unchanged, so the table is fitted with
gamma_dot_b [1 + M(l) (R - 1) cosh((y - H/2)/l) / cosh(H/(2 l))], R = gamma_dot_w/gamma_dot_b:
l and R are those of the underlying (deconvolved) profile. This holds where the kernel does not
reach past the flowing grains; the bins within ``wall_margin`` of a wall, where the wall truncates
the kernel (phi, rho and gamma_dot drop), are left out.

**Fit.** Weighted least squares on (gamma_dot_b, R, l) with sigma = gamma_dot_err. Neighbouring
bins are correlated by the kernel: of n bins spanning a length L, about
n_eff = min(n, L / (2 sqrt(pi) w) + 1) are independent (as continuum.calibration), so the
covariance (J^T J)^-1 is inflated by n / n_eff, and by the Birge ratio chi2_eff / dof_eff when that
exceeds 1 (chi2_eff = chi2 n_eff / n, dof_eff = n_eff - 3): errors that do not pretend the model
fits better than it does.

**Slip.** The flowing layer's velocity is extrapolated to each wall by a weighted linear fit of v
over the bins from ``wall_margin`` to ``wall_margin + slip_span`` from that wall, evaluated at the
wall's centre line (y = 0, y = H). The low wall (type 2) is fixed (velocity 0); the high wall's
velocity is ``geometry_measured.wall_velocity`` (the window mean of the wall grains' velocity),
else the case's ``loading.wall_velocity``. Slip velocity: low v_ext(0) - 0, high
V - v_ext(H); slip fraction: slip velocity / V (positive when the layer lags the wall).

See docs/calibration.md "Wall layers".
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd
from scipy.optimize import least_squares

from continuum.field_profiles import (
    FieldTableError,
    grain_diameter,
    kernel_from_meta,
    source_name,
)

WALL_LAYER_MODEL = ("gamma_dot(y) = gamma_dot_b + (gamma_dot_w - gamma_dot_b) cosh((y - H/2)/l) / "
                    "cosh(H/(2 l)), fitted through the coarse-graining kernel (M(l) factor)")
SLIP_METHOD = ("weighted linear fit of v over the bins wall_margin .. wall_margin + slip_span from "
               "each wall, evaluated at the wall's centre line (y = 0, y = H)")


class WallLayerError(ValueError):
    """A table or metadata that cannot be fitted (file/key/value named in the message)."""


# ---------------------------------------------------------------------------------------------
# shared helpers for field tables (also used by continuum.kinematic; the metadata's readers:
# continuum.field_profiles)


def kernel_variance(kernel) -> float:
    """int u^2 psi(u) du of a coarsegrain kernel (Gaussian: ~w^2, truncated at 3 w)."""
    u = np.linspace(-kernel.cutoff, kernel.cutoff, 4001)
    psi = kernel.value(u)
    return float(np.trapezoid(u * u * psi, u) / np.trapezoid(psi, u))


def cosh_moment(kernel, ell: float) -> float:
    """M(l) = int psi(u) cosh(u / l) du: the factor by which the kernel multiplies cosh(y / l)."""
    u = np.linspace(-kernel.cutoff, kernel.cutoff, 801)
    psi = kernel.value(u)
    x = np.minimum(np.abs(u) / ell, 700.0)
    return float(np.trapezoid(psi * np.cosh(x), u) / np.trapezoid(psi, u))


def independent_samples(n: int, length: float, width: float | None) -> float:
    """Independent samples among n kernel-correlated bins spanning ``length``: a kernel of
    standard deviation w correlates noise over 2 sqrt(pi) w (as continuum.calibration)."""
    if width is None or not width > 0:
        return float(n)
    return float(min(n, max(1.0, length / (2.0 * math.sqrt(math.pi) * width) + 1.0)))


def require_table_columns(table: pd.DataFrame, columns: Sequence[str], meta: Mapping,
                          error=WallLayerError) -> None:
    for column in columns:
        if column not in table.columns:
            raise error(f"{source_name(meta)}: field table has no column '{column}' "
                        f"(columns: {', '.join(map(str, table.columns))})")


def _number(value) -> float | None:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        return None
    return float(value)


# ---------------------------------------------------------------------------------------------
# the wall-layer fit


def _cosh_ratio(y: np.ndarray, centre: float, half: float, ell: float) -> np.ndarray:
    """cosh((y - centre)/l) / cosh(half/l), without overflow for small l."""
    a = np.abs(y - centre) / ell
    b = half / ell
    return np.exp(a - b) * (1.0 + np.exp(-2.0 * a)) / (1.0 + np.exp(-2.0 * b))


def wall_layer_profile(y, gamma_dot_b: float, ratio: float, ell: float, height: float,
                       kernel=None) -> np.ndarray:
    """Model (1) at y (ratio = gamma_dot_w / gamma_dot_b), convolved with ``kernel`` if given."""
    m = 1.0 if kernel is None else cosh_moment(kernel, ell)
    y = np.asarray(y, float)
    return gamma_dot_b * (1.0 + m * (ratio - 1.0) * _cosh_ratio(y, height / 2, height / 2, ell))


def _plane_shear_inputs(table: pd.DataFrame, meta: Mapping) -> tuple[dict, float, float]:
    """(case, H, V) of a plane-shear table, with clear errors."""
    if not isinstance(meta, Mapping) or not isinstance(meta.get("case"), Mapping):
        raise WallLayerError(f"{source_name(meta)}: metadata has no 'case' mapping (fields.json "
                             "'case'): the geometry and the wall velocity come from it")
    case = meta["case"]
    geometry = case.get("geometry")
    if geometry != "plane_shear":
        raise WallLayerError(f"{source_name(meta)}: case.geometry = {geometry!r}: wall layers "
                             "are fitted on plane_shear tables only")
    measured = meta.get("geometry_measured") or {}
    height = _number(measured.get("H"))
    if height is None:
        height = _number((case.get("domain") or {}).get("H"))
    if height is None or not height > 0:
        raise WallLayerError(f"{source_name(meta)}: geometry_measured.H (else case.domain.H) = "
                             f"{measured.get('H')!r}: need the gap H > 0")
    velocity = _number(measured.get("wall_velocity"))
    if velocity is None:
        velocity = _number((case.get("loading") or {}).get("wall_velocity"))
    if velocity is None or velocity == 0:
        raise WallLayerError(f"{source_name(meta)}: geometry_measured.wall_velocity (else "
                             "case.loading.wall_velocity) is missing or 0: need the driving "
                             "wall's velocity")
    return case, height, velocity


def _weighted_linear(x: np.ndarray, yv: np.ndarray, sig: np.ndarray):
    """(coefficients [c0, c1] of y = c0 + c1 x, covariance) of a weighted linear fit."""
    a = np.stack([np.ones_like(x), x], axis=1) / sig[:, None]
    cov = np.linalg.inv(a.T @ a)
    coef = cov @ (a.T @ (yv / sig))
    return coef, cov


def _slip(y, v, v_err, height, velocity, margin, span, width) -> dict:
    out = {"method": SLIP_METHOD, "wall_margin": margin, "slip_span": span}
    for wall, y_wall, v_wall in (("low", 0.0, 0.0), ("high", height, velocity)):
        dist = y - y_wall if wall == "low" else y_wall - y
        sel = (dist >= margin) & (dist <= margin + span) & np.isfinite(v) & (v_err > 0)
        if sel.sum() < 3:
            out[wall] = {"wall_velocity": v_wall, "note": f"only {int(sel.sum())} bins with "
                         f"finite v and v_err > 0 within {margin:g} .. {margin + span:g} of the "
                         "wall: no extrapolation"}
            continue
        coef, cov = _weighted_linear(y[sel] - y_wall, v[sel], v_err[sel])
        n = int(sel.sum())
        n_eff = independent_samples(n, float(np.ptp(y[sel])), width)
        v_ext, v_ext_err = float(coef[0]), float(math.sqrt(cov[0, 0] * n / n_eff))
        slip = v_ext - v_wall if wall == "low" else v_wall - v_ext
        out[wall] = {"wall_velocity": v_wall, "extrapolated_velocity": v_ext,
                     "extrapolated_velocity_err": v_ext_err, "slip_velocity": slip,
                     "slip_velocity_err": v_ext_err, "slip_fraction": slip / velocity,
                     "slip_fraction_err": v_ext_err / abs(velocity),
                     "velocity_gradient": float(coef[1]),
                     "bins": n, "range": [float(y[sel].min()), float(y[sel].max())]}
    if "slip_fraction" in out["low"] and "slip_fraction" in out["high"]:
        out["total_slip_fraction"] = out["low"]["slip_fraction"] + out["high"]["slip_fraction"]
        out["total_slip_fraction_err"] = math.hypot(out["low"]["slip_fraction_err"],
                                                    out["high"]["slip_fraction_err"])
    return out


def fit_wall_layer(table: pd.DataFrame, meta: Mapping, *, wall_margin: float | None = None,
                   slip_span: float = 3.0, deconvolve: bool = True) -> dict:
    """Fit the wall-layer profile (1) and the wall slip of one plane-shear field table.

    ``table``: fields.csv as a DataFrame (columns y, gamma_dot, gamma_dot_err, v, v_err; I, p,
    mu and their errors if present); ``meta``: fields.json (``case``, ``geometry_measured``,
    ``coarse_graining``). ``wall_margin`` (grain diameters): bins closer to a wall are left out;
    default d + 1.5 w (the first flowing grains' centres lie about d from the wall grains' centre
    line; the kernel's truncation by the wall reaches about 1.5 w past them: on the long test run,
    phi is within 2 % of its bulk there). ``slip_span``: length (d) of the near-wall bins of the
    slip extrapolation. ``deconvolve``: fit through the kernel (module docstring); False fits the
    smoothed profile as it is.

    Returns a dict (lengths in d, rates in the table's units): ``model``, ``ell`` (l/d),
    ``ell_err``, ``gamma_dot_b``, ``gamma_dot_b_err``, ``gamma_dot_w``, ``gamma_dot_w_err``,
    ``ratio`` (gamma_dot_w/gamma_dot_b), ``ratio_err``, ``covariance`` (params, matrix),
    ``chi2``, ``dof``, ``n_bins``, ``n_eff``, ``error_scale``, ``range``, ``wall_margin``,
    ``deconvolved`` (kernel name and width or None), ``kernel_factor`` (M(l)), ``I_bulk``
    (gamma_dot_b d sqrt(rho_s / p)), ``I_bulk_err``, ``p_mean``, ``mu_bulk``, ``mu_bulk_err``,
    ``I_centre[_err]`` (the table's I over the central bins, model-free: the bulk I to use when
    the fit is not determined), ``near_wall_ratio[_err]`` (model-free: mean gamma_dot over the
    first 2 d of fitted bins at both walls over its mean in the central third of the gap),
    ``H``, ``wall_velocity``,
    ``slip`` (per wall: ``low``/``high`` with ``wall_velocity``, ``extrapolated_velocity[_err]``,
    ``slip_velocity[_err]``, ``slip_fraction[_err]``, ``bins``, ``range``;
    ``total_slip_fraction[_err]``, ``method``), ``determined`` (bool) and ``notes``.
    A run whose wall layer is not resolved (R - 1 within 2 sigma of 0, l at a bound or l_err > l)
    gets ``determined: False`` and a note, not an error; bad tables raise WallLayerError.
    """
    case, height, velocity = _plane_shear_inputs(table, meta)
    require_table_columns(table, ("y", "gamma_dot", "gamma_dot_err", "v", "v_err"), meta)
    d = grain_diameter(meta)
    try:
        kernel = kernel_from_meta(meta)
    except FieldTableError as exc:
        raise WallLayerError(str(exc)) from None
    width = kernel.width if kernel is not None else None
    if wall_margin is None:
        wall_margin = 1.0 + 1.5 * (width / d if width else 1.0)
    if not (wall_margin >= 0 and slip_span > 0):
        raise WallLayerError(f"wall_margin {wall_margin!r} must be >= 0 and slip_span "
                             f"{slip_span!r} > 0 (grain diameters)")
    margin = wall_margin * d
    y = table["y"].to_numpy(float)
    rate = table["gamma_dot"].to_numpy(float)
    rate_err = table["gamma_dot_err"].to_numpy(float)
    use = ((y >= margin) & (y <= height - margin) & np.isfinite(rate) & np.isfinite(rate_err)
           & (rate_err > 0))
    n = int(use.sum())
    if n < 6:
        raise WallLayerError(
            f"{source_name(meta)}: only {n} bins with finite gamma_dot and gamma_dot_err > 0 "
            f"between y = {margin:g} and {height - margin:g} (H = {height:g}, wall margin "
            f"{wall_margin:g} d); need at least 6: a wider gap or a smaller wall_margin")
    yu, ru, su = y[use], rate[use], rate_err[use]
    use_kernel = kernel if deconvolve else None
    notes: list[str] = []
    if kernel is None and deconvolve:
        notes.append("fields.json gives no coarse_graining kernel/width: the smoothed profile "
                     "is fitted as it is (not deconvolved)")

    ell_lo, ell_hi = 0.05 * d, 50.0 * height

    def residuals(x):
        gb, ratio, log_ell = x
        return (wall_layer_profile(yu, gb, ratio, math.exp(log_ell), height, use_kernel)
                - ru) / su

    centre = np.abs(yu - height / 2) < height / 6
    gb0 = float(np.median(ru[centre])) if centre.any() else float(np.median(ru))
    edge = float(max(ru[0], ru[-1]))
    best = None
    for ell0 in (0.5 * d, 1.5 * d, 4.0 * d, 0.25 * height):  # a few starts: l can be small
        start = [gb0, max(edge / gb0, 1.0 + 1e-3) if gb0 > 0 else 1.5, math.log(ell0)]
        res = least_squares(residuals, start, method="trf", x_scale="jac",
                            bounds=([-np.inf, -np.inf, math.log(ell_lo)],
                                    [np.inf, np.inf, math.log(ell_hi)]))
        if best is None or res.cost < best.cost:
            best = res
    gb, ratio, log_ell = best.x
    ell = math.exp(log_ell)
    chi2 = float(2.0 * best.cost)
    n_eff = independent_samples(n, float(np.ptp(yu)), width)
    dof_eff = n_eff - 3.0
    chi2_eff = chi2 * n_eff / n
    birge = chi2_eff / dof_eff if dof_eff > 0 else float("nan")
    scale = (n / n_eff) * (max(1.0, birge) if math.isfinite(birge) else 1.0)
    jac = best.jac
    try:
        cov_log = np.linalg.inv(jac.T @ jac) * scale
    except np.linalg.LinAlgError:
        cov_log = np.full((3, 3), np.nan)
        notes.append("singular fit: the profile does not determine gamma_dot_b, R and l")
    # parameters (gamma_dot_b, R, l): d l = l d(log l)
    jl = np.diag([1.0, 1.0, ell])
    cov = jl @ cov_log @ jl
    err = np.sqrt(np.maximum(np.diag(cov), 0.0))
    gw = gb * ratio
    # gamma_dot_w = gb R: gradient (R, gb, 0)
    grad_w = np.array([ratio, gb, 0.0])
    gw_err = float(math.sqrt(max(grad_w @ cov @ grad_w, 0.0)))
    at_bound = bool(np.isclose(log_ell, math.log(ell_lo), atol=1e-6)
                    or np.isclose(log_ell, math.log(ell_hi), atol=1e-6))
    determined = True
    if not np.all(np.isfinite(err)):
        determined = False
    if abs(ratio - 1.0) < 2.0 * err[1]:
        determined = False
        notes.append(f"no significant wall layer: gamma_dot_w/gamma_dot_b - 1 = {ratio - 1:.3g} "
                     f"+- {err[1]:.2g}")
    if at_bound or not err[2] < ell:
        determined = False
        notes.append(f"l/d = {ell / d:.3g} +- {err[2] / d:.2g} is not determined (at a search "
                     f"bound [{ell_lo / d:g}, {ell_hi / d:g}] or error > value)")
    if width and ell < width:
        notes.append(f"l = {ell / d:.3g} d is below the kernel width {width / d:g} d: the "
                     "deconvolution factor M(l) is large; coarse-grain with a narrower kernel")
    # bulk I from the fitted bulk rate and the mean pressure over the fitted bins
    out_bulk: dict = {}
    if "p" in table.columns:
        p = table["p"].to_numpy(float)[use]
        p_mean = float(np.nanmean(p))
        rho_s = _number((meta.get("coarse_graining") or {}).get("rho_s")) or float(
            (case.get("material") or {}).get("rho_s", 1.0))
        if p_mean > 0:
            i_bulk = abs(gb) * d * math.sqrt(rho_s / p_mean)
            p_err = None
            if "p_err" in table.columns:
                pe = table["p_err"].to_numpy(float)[use]
                p_err = math.sqrt(float(np.nanmean(pe**2)) / n_eff)
            rel = math.hypot(err[0] / gb if gb else float("nan"),
                             0.5 * (p_err or 0.0) / p_mean)
            out_bulk.update({"p_mean": p_mean, "p_mean_err": p_err, "I_bulk": i_bulk,
                             "I_bulk_err": i_bulk * rel})
    else:
        notes.append("no column 'p': I_bulk left out")
    if "mu" in table.columns:
        centre_bins = use & (np.abs(y - height / 2) <= max(height / 2 - margin - 2.0 * ell, 0.0))
        if centre_bins.sum() < 2:
            centre_bins = use
            notes.append("the wall layers fill the gap: mu_bulk is the mean over all fitted bins")
        mu = table["mu"].to_numpy(float)[centre_bins]
        n_mu = independent_samples(int(centre_bins.sum()), float(np.ptp(y[centre_bins])), width)
        mu_err = (math.sqrt(float(np.nanmean(table["mu_err"].to_numpy(float)[centre_bins] ** 2))
                            / n_mu) if "mu_err" in table.columns
                  else float(np.nanstd(mu, ddof=1)) / math.sqrt(n_mu))
        out_bulk.update({"mu_bulk": float(np.nanmean(mu)), "mu_bulk_err": mu_err})
        if "I" in table.columns:  # model-free bulk I: the table's I over the same central bins
            i_c = table["I"].to_numpy(float)[centre_bins]
            i_c_err = (math.sqrt(float(np.nanmean(table["I_err"].to_numpy(float)[centre_bins]
                                                  ** 2)) / n_mu) if "I_err" in table.columns
                       else float(np.nanstd(i_c, ddof=1)) / math.sqrt(n_mu))
            out_bulk.update({"I_centre": float(np.nanmean(i_c)), "I_centre_err": i_c_err})
    # model-free: mean gamma_dot over the first 2 d of fitted bins at both walls / central third
    near = use & ((y <= margin + 2.0 * d) | (y >= height - margin - 2.0 * d))
    mid = use & (np.abs(y - height / 2) <= height / 6)
    if near.sum() >= 2 and mid.sum() >= 2:
        def mean_err(sel):
            m = float(np.mean(rate[sel]))
            n_s = independent_samples(int(sel.sum()), float(np.ptp(y[sel])) / (
                2.0 if sel is near else 1.0), width)
            return m, math.sqrt(float(np.mean(rate_err[sel] ** 2)) / n_s)
        (m_near, e_near), (m_mid, e_mid) = mean_err(near), mean_err(mid)
        out_bulk["near_wall_ratio"] = m_near / m_mid
        out_bulk["near_wall_ratio_err"] = m_near / m_mid * math.hypot(e_near / m_near,
                                                                      e_mid / m_mid)
    slip = _slip(y, table["v"].to_numpy(float), table["v_err"].to_numpy(float), height,
                 velocity, margin, slip_span * d, width)
    return {
        "case": case.get("name"),
        "model": WALL_LAYER_MODEL,
        "ell": ell / d, "ell_err": float(err[2]) / d,
        "gamma_dot_b": float(gb), "gamma_dot_b_err": float(err[0]),
        "gamma_dot_w": float(gw), "gamma_dot_w_err": gw_err,
        "ratio": float(ratio), "ratio_err": float(err[1]),
        "covariance": {"params": ["gamma_dot_b", "ratio", "ell"],
                       "matrix": (cov / np.array([1.0, 1.0, d])[:, None]
                                  / np.array([1.0, 1.0, d])[None, :]).tolist()},
        "chi2": chi2, "dof": n - 3, "n_bins": n, "n_eff": n_eff, "error_scale": math.sqrt(scale),
        "range": [float(yu.min()), float(yu.max())], "wall_margin": wall_margin,
        "deconvolved": ({"kernel": kernel.name, "width": kernel.width}
                        if use_kernel is not None else None),
        "kernel_factor": cosh_moment(use_kernel, ell) if use_kernel is not None else 1.0,
        **out_bulk,
        "H": height, "wall_velocity": velocity,
        "slip": slip,
        "determined": determined,
        "notes": notes,
    }


# ---------------------------------------------------------------------------------------------
# scaling with I


def _power_law(x: np.ndarray, yv: np.ndarray, y_err: np.ndarray) -> dict:
    """y = c x^(-alpha) by weighted linear least squares on log y = log c - alpha log x."""
    lx, ly, sl = np.log(x), np.log(yv), y_err / yv
    coef, cov = _weighted_linear(lx, ly, sl)
    resid = (ly - coef[0] - coef[1] * lx) / sl
    chi2 = float(resid @ resid)
    dof = len(x) - 2
    if dof > 0 and chi2 / dof > 1:
        cov = cov * chi2 / dof  # Birge: a scatter larger than the errors widens the interval
    return {"c": float(math.exp(coef[0])), "c_err": float(math.exp(coef[0])
                                                          * math.sqrt(cov[0, 0])),
            "alpha": float(-coef[1]), "alpha_err": float(math.sqrt(cov[1, 1])),
            "chi2": chi2, "dof": dof}


def rognon_scaling(results: Sequence[Mapping] | Mapping[str, Mapping], *,
                   mu_s: float | None = None, mu_s_err: float = 0.0) -> dict:
    """l/d and gamma_dot_w/gamma_dot_b of several runs (:func:`fit_wall_layer` results, a list or
    a mapping case -> result) against the bulk inertial number I.

    Fits, over the runs whose wall layer is ``determined``: l/d = c_l I^(-alpha_l) and
    gamma_dot_w/gamma_dot_b - 1 = c_R I^(-alpha_R) (weighted in log space, Birge-scaled errors).
    Rognon et al.'s own scaling could not be retrieved here (docs/calibration.md says so): the
    comparison point written is the NGF one, l = xi = A d / sqrt(mu - mu_s) with the linear
    local law mu - mu_s = b I, i.e. alpha_l = 1/2 (``alpha_ngf``, and whether alpha_l is within
    2 sigma of it). With ``mu_s`` given, each run also gets A_wall = (l/d) sqrt(mu_bulk - mu_s)
    (the NGF amplitude that its wall layer implies) and their weighted mean ``A_wall``.

    Returns ``runs`` (case, I, I_err, ell, ell_err, ratio, ratio_err[, A_wall, A_wall_err]),
    ``n_runs``, ``ell_law`` and ``ratio_law`` (c, c_err, alpha, alpha_err, chi2, dof) when at
    least 2 runs at distinct I are determined, ``alpha_ngf``, ``alpha_consistent_with_ngf``,
    [``A_wall``, ``A_wall_err``], ``skipped`` (case: reason) and ``notes``.
    """
    items = list(results.values()) if isinstance(results, Mapping) else list(results)
    runs, skipped, notes = [], {}, []
    for k, r in enumerate(items):
        name = r.get("case") or f"run {k}"
        need = ("I_bulk", "I_bulk_err", "ell", "ell_err", "ratio", "ratio_err")
        if not r.get("determined"):
            skipped[name] = "wall layer not determined: " + "; ".join(r.get("notes", []))
            continue
        if any(_number(r.get(key)) is None for key in need) or not r["I_bulk"] > 0:
            skipped[name] = "missing I_bulk (no pressure column?) or fit values"
            continue
        run = {"case": name, **{key: float(r[key]) for key in need}}
        if mu_s is not None and _number(r.get("mu_bulk")) is not None:
            excess = r["mu_bulk"] - mu_s
            if excess > 0:
                a = run["ell"] * math.sqrt(excess)
                de = math.hypot(r.get("mu_bulk_err") or 0.0, mu_s_err)
                run["A_wall"] = a
                run["A_wall_err"] = a * math.hypot(run["ell_err"] / run["ell"],
                                                   0.5 * de / excess)
            else:
                notes.append(f"{name}: mu_bulk = {r['mu_bulk']:.4g} <= mu_s = {mu_s:.4g}: no "
                             "A_wall")
        runs.append(run)
    out: dict = {"runs": runs, "n_runs": len(runs), "skipped": skipped, "alpha_ngf": 0.5,
                 "notes": notes}
    distinct = len({round(r["I_bulk"], 12) for r in runs})
    if distinct >= 2:
        x = np.array([r["I_bulk"] for r in runs])
        out["ell_law"] = _power_law(x, np.array([r["ell"] for r in runs]),
                                    np.array([r["ell_err"] for r in runs]))
        excess = np.array([r["ratio"] - 1.0 for r in runs])
        if np.all(excess > 0):
            out["ratio_law"] = _power_law(x, excess, np.array([r["ratio_err"] for r in runs]))
        else:
            notes.append("some runs have gamma_dot_w <= gamma_dot_b: no power law for R - 1")
        law = out["ell_law"]
        out["alpha_consistent_with_ngf"] = bool(abs(law["alpha"] - 0.5) <= 2 * law["alpha_err"])
        if law["dof"] == 0:
            notes.append("2 runs: the power laws pass through both points (no dof; errors from "
                         "the runs' errors only)")
    else:
        notes.append(f"{distinct} run(s) at distinct I with a determined wall layer: need 2 for "
                     "the power laws in I")
    with_a = [r for r in runs if "A_wall" in r]
    if with_a:
        w = np.array([1.0 / r["A_wall_err"] ** 2 for r in with_a])
        a = np.array([r["A_wall"] for r in with_a])
        out["A_wall"] = float(np.sum(w * a) / np.sum(w))
        out["A_wall_err"] = float(1.0 / math.sqrt(np.sum(w)))
    return out
