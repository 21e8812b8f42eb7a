"""Wall layers and wall slip of plane shear from a coarse-grained DEM field table.

Rough walls perturb plane shear over a few grain diameters: the shear rate is higher near each
wall and the flowing layer slips on it. In the kinetic-elasto-plastic / fluidity picture (Rognon
et al., JFM 2015; the nonlocal granular fluidity model of Kamrin & Koval, PRL 2012, is the same
equation) the fluidity obeys g - g_loc = l^2 g'' with uniform stress, so with g = g_w at both walls

    gamma_dot(y) = gamma_dot_b + (gamma_dot_w - gamma_dot_b) cosh((y - H/2)/l) / cosh(H/(2 l))   (1)

(walls at y = 0 and y = H: the wall grains' centre lines, docs/contracts.md), gamma_dot_b the
far-bulk rate, gamma_dot_w the value of (1) at the walls, l the layer's decay length. In NGF,
l = xi = A d / sqrt(mu - mu_s) (:func:`rognon_scaling` uses this).

**The two walls differ.** In the DEM the driven (top) wall, servo-controlled in y, fluidises
more than the fixed one (default campaign, V = 0.6: near-wall excess 2.27 +- 0.23 at the top
wall against 1.47 +- 0.14 at the bottom; the symmetric fit's chi2 129 for 57 bins, 31 for the
two-sided one). The same equation with g = g_w,low at y = 0 and g_w,high at y = H gives

    gamma_dot(y) = gamma_dot_b + (gamma_dot_w,low - gamma_dot_b) sinh((H - y)/l) / sinh(H/l)
                               + (gamma_dot_w,high - gamma_dot_b) sinh(y/l) / sinh(H/l)      (2)

((1) when the wall values are equal: sinh(a) + sinh(b) = 2 sinh((a+b)/2) cosh((a-b)/2)), the
default model ``two_sided``; ``independent`` (3) gives each wall's term its own l, as a check of
the shared l. ``symmetric`` is (1).

**The kernel.** The table's gamma_dot is the true profile convolved with the coarse-graining
kernel psi. cosh and sinh (e^{+-y/l}) are eigenfunctions of convolution with an even kernel:
(psi * cosh(./l))(y) = M(l) cosh(y/l), M(l) = int psi(u) cosh(u/l) du (Gaussian of standard
deviation w: M = exp(w^2 / (2 l^2))), and a constant is unchanged, so the table is fitted with
gamma_dot_b [1 + M(l) (R - 1) cosh((y - H/2)/l) / cosh(H/(2 l))], R = gamma_dot_w/gamma_dot_b:
l and R are those of the underlying (deconvolved) profile. This holds where the kernel does not
reach past the flowing grains; the bins within ``wall_margin`` of a wall, where the wall truncates
the kernel (phi, rho and gamma_dot drop), are left out.

**Fit.** Weighted least squares on (gamma_dot_b, R [per wall], l [per wall]) with
sigma = the RMS of gamma_dot_err over +-2.5 d (``error_smoothing``: the block errors scatter by
~30 % from bin to bin), from four starting l. Neighbouring
bins are correlated by the kernel: of n bins spanning a length L, about
n_eff = min(n, L / (2 sqrt(pi) w) + 1) are independent (as continuum.calibration), so the
covariance (J^T J)^-1 is inflated by n / n_eff, and by the Birge ratio chi2_eff / dof_eff when that
exceeds 1 (chi2_eff = chi2 n_eff / n, dof_eff = n_eff - number of parameters): errors that do
not pretend the model fits better than it does. **Determined** means, at 2 sigma: some wall's
R - 1 > 0, l > 0 and off its search bounds, gamma_dot_b > 0, and H >= 6 l (else the two layers
overlap, the gap holds no bulk, and gamma_dot_b trades off against the layers' amplitude: the
"pure cosh" branch gamma_dot_b -> 0, R -> infinity fits as well).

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


def _sinh_ratio(z: np.ndarray, height: float, ell: float) -> np.ndarray:
    """sinh(z/l) / sinh(H/l) for 0 <= z (<= H), without overflow for small l: 1 at z = H,
    0 at z = 0, decaying as exp(-(H - z)/l) away from z = H."""
    z = np.asarray(z, float)
    return (np.exp((z - height) / ell) * -np.expm1(-2.0 * z / ell)
            / -np.expm1(-2.0 * height / ell))


def wall_layer_profile(y, gamma_dot_b: float, ratio: float, ell: float, height: float,
                       kernel=None, *, ratio_high: float | None = None,
                       ell_high: float | None = None) -> np.ndarray:
    """Model (1) at y (ratio = gamma_dot_w / gamma_dot_b), convolved with ``kernel`` if given.

    With ``ratio_high`` the two walls have their own wall values, model (2): ``ratio`` is the low
    wall's (y = 0), ``ratio_high`` the high wall's (y = H); ``ell_high`` gives the high wall's
    layer its own decay length (model (3)); without it both walls share ``ell``."""
    y = np.asarray(y, float)
    if ratio_high is None and ell_high is None:
        m = 1.0 if kernel is None else cosh_moment(kernel, ell)
        return gamma_dot_b * (1.0 + m * (ratio - 1.0)
                              * _cosh_ratio(y, height / 2, height / 2, ell))
    r_hi = ratio if ratio_high is None else ratio_high
    l_hi = ell if ell_high is None else ell_high
    m_lo = 1.0 if kernel is None else cosh_moment(kernel, ell)
    m_hi = 1.0 if kernel is None else (m_lo if l_hi == ell else cosh_moment(kernel, l_hi))
    return gamma_dot_b * (1.0 + m_lo * (ratio - 1.0) * _sinh_ratio(height - y, height, ell)
                          + m_hi * (r_hi - 1.0) * _sinh_ratio(y, height, l_hi))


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


WALL_LAYER_MODELS = {
    "symmetric": "(1): one wall value and one l for both walls",
    "two_sided": "(2): a wall value per wall, one l (the NGF solution with g_w per wall)",
    "independent": "(3): a wall value and an l per wall (each wall's layer on its own)",
}
_MODEL_PARAMS = {
    "symmetric": ["gamma_dot_b", "ratio", "ell"],
    "two_sided": ["gamma_dot_b", "ratio_low", "ratio_high", "ell"],
    "independent": ["gamma_dot_b", "ratio_low", "ratio_high", "ell_low", "ell_high"],
}


def _fit_profile(yu, ru, su, height, d, kernel, model, n_eff, width) -> dict:
    """Weighted least squares of one model (WALL_LAYER_MODELS) on the fitted bins; parameters
    (gamma_dot_b, the walls' R, log l), several starts. Covariance (J^T J)^-1 n / n_eff, times
    the Birge ratio when above 1. Returns values, errors, the covariance, chi2 and the
    determination flags (notes say why not)."""
    names = _MODEL_PARAMS[model]
    n_ell = 2 if model == "independent" else 1
    ell_lo, ell_hi = 0.05 * d, 50.0 * height

    def unpack(x):
        if model == "symmetric":
            return x[0], x[1], x[1], math.exp(x[2]), math.exp(x[2])
        if model == "two_sided":
            return x[0], x[1], x[2], math.exp(x[3]), math.exp(x[3])
        return x[0], x[1], x[2], math.exp(x[3]), math.exp(x[4])

    def profile(x):
        gb, r_lo, r_hi, l_lo, l_hi = unpack(x)
        if model == "symmetric":
            return wall_layer_profile(yu, gb, r_lo, l_lo, height, kernel)
        return wall_layer_profile(yu, gb, r_lo, l_lo, height, kernel, ratio_high=r_hi,
                                  ell_high=l_hi if model == "independent" else None)

    centre = np.abs(yu - height / 2) < height / 6
    gb0 = float(np.median(ru[centre])) if centre.any() else float(np.median(ru))
    r0 = [max(ru[0] / gb0, 1.0 + 1e-3) if gb0 > 0 else 1.5,
          max(ru[-1] / gb0, 1.0 + 1e-3) if gb0 > 0 else 1.5]
    lower = [-np.inf] * (len(names) - n_ell) + [math.log(ell_lo)] * n_ell
    upper = [np.inf] * (len(names) - n_ell) + [math.log(ell_hi)] * n_ell
    best = None
    for ell0 in (0.5 * d, 1.5 * d, 4.0 * d, 0.25 * height):  # a few starts: l can be small
        rs = [0.5 * (r0[0] + r0[1])] if model == "symmetric" else r0
        start = [gb0, *rs] + [math.log(ell0)] * n_ell
        res = least_squares(lambda x: (profile(x) - ru) / su, start, method="trf",
                            x_scale="jac", bounds=(lower, upper))
        if best is None or res.cost < best.cost:
            best = res
    x = best.x
    n = len(yu)
    chi2 = float(2.0 * best.cost)
    dof_eff = n_eff - len(names)
    birge = chi2 * n_eff / n / dof_eff if dof_eff > 0 else float("nan")
    scale = (n / n_eff) * (max(1.0, birge) if math.isfinite(birge) else 1.0)
    notes: list[str] = []
    try:
        cov_log = np.linalg.inv(best.jac.T @ best.jac) * scale
    except np.linalg.LinAlgError:
        cov_log = np.full((len(names), len(names)), np.nan)
        notes.append(f"singular fit: the profile does not determine {', '.join(names)}")
    values = np.array(x, float)
    values[len(names) - n_ell:] = np.exp(x[len(names) - n_ell:])
    jl = np.diag([1.0] * (len(names) - n_ell) + list(values[len(names) - n_ell:]))
    cov = jl @ cov_log @ jl  # d l = l d(log l)
    err = np.sqrt(np.maximum(np.diag(cov), 0.0))
    if not np.all(np.isfinite(np.diag(cov))):
        err = np.full(len(names), np.nan)
    gb, r_lo, r_hi, l_lo, l_hi = unpack(x)
    # the walls' mean ratio (the symmetric model's R) and its error
    grad = np.zeros(len(names))
    if model == "symmetric":
        grad[1] = 1.0
    else:
        grad[1] = grad[2] = 0.5
    ratio = 0.5 * (r_lo + r_hi)
    ratio_err = float(math.sqrt(max(grad @ cov @ grad, 0.0))) if np.all(np.isfinite(err)) \
        else float("nan")
    out = {"model": model, "params": names, "values": values.tolist(),
           "covariance": cov / (np.where([nm.startswith("ell") for nm in names], d, 1.0)[:, None]
                                * np.where([nm.startswith("ell") for nm in names], d, 1.0)
                                [None, :]),
           "gamma_dot_b": float(gb), "gamma_dot_b_err": float(err[0]),
           "ratio": float(ratio), "ratio_err": ratio_err,
           "ratio_low": None, "ratio_low_err": None, "ratio_high": None,
           "ratio_high_err": None, "ratio_difference_err": float("nan"),
           "ell": l_lo, "ell_err": float(err[len(names) - n_ell]),
           "ell_low": None, "ell_high": None, "ell_low_err": None, "ell_high_err": None,
           "ell_difference_err": float("nan"),
           "chi2": chi2, "dof": n - len(names), "error_scale": math.sqrt(scale), "notes": notes}
    # wall rates gamma_dot_b R: gradients in (gamma_dot_b, R's, l's)
    def rate_err(g):
        return float(math.sqrt(max(g @ cov @ g, 0.0))) if np.all(np.isfinite(err)) \
            else float("nan")

    g_w = np.zeros(len(names))
    g_w[0] = ratio
    g_w[1:3 if model != "symmetric" else 2] = gb * grad[1:3 if model != "symmetric" else 2]
    out["gamma_dot_w"], out["gamma_dot_w_err"] = float(gb * ratio), rate_err(g_w)
    if model != "symmetric":
        for k, (wall, r) in enumerate((("low", r_lo), ("high", r_hi))):
            g = np.zeros(len(names))
            g[0], g[1 + k] = r, gb
            out[f"gamma_dot_w_{wall}"], out[f"gamma_dot_w_{wall}_err"] = float(gb * r), rate_err(g)
    if model != "symmetric":
        out.update({"ratio_low": float(r_lo), "ratio_low_err": float(err[1]),
                    "ratio_high": float(r_hi), "ratio_high_err": float(err[2]),
                    "ratio_difference_err": float(math.sqrt(max(
                        cov[1, 1] + cov[2, 2] - 2 * cov[1, 2], 0.0)))})
    if model == "independent":
        out.update({"ell_low": l_lo, "ell_low_err": float(err[3]), "ell_high": l_hi,
                    "ell_high_err": float(err[4]),
                    "ell_difference_err": float(math.sqrt(max(
                        cov[3, 3] + cov[4, 4] - 2 * cov[3, 4], 0.0)))})
        # the two l's combined (inverse-variance mean) as the run's l
        if err[3] > 0 and err[4] > 0 and np.isfinite(err[3]) and np.isfinite(err[4]):
            w_lo, w_hi = 1 / err[3] ** 2, 1 / err[4] ** 2
            out["ell"] = float((w_lo * l_lo + w_hi * l_hi) / (w_lo + w_hi))
            out["ell_err"] = float(1 / math.sqrt(w_lo + w_hi))
    # determination: every check at 2 sigma
    determined = bool(np.all(np.isfinite(err)))
    excess = ([(ratio - 1.0, ratio_err)] if model == "symmetric"
              else [(r_lo - 1.0, err[1]), (r_hi - 1.0, err[2])])
    if not any(e > 2.0 * s for e, s in excess):
        determined = False
        notes.append("no significant wall layer: gamma_dot_w/gamma_dot_b - 1 = "
                     + ", ".join(f"{e:.3g} +- {s:.2g}" for e, s in excess))
    ells = [(l_lo, err[len(names) - n_ell])] + ([(l_hi, err[-1])] if n_ell == 2 else [])
    for ell, e in ells:
        at_bound = bool(np.isclose(math.log(ell), math.log(ell_lo), atol=1e-6)
                        or np.isclose(math.log(ell), math.log(ell_hi), atol=1e-6))
        if at_bound or not ell > 2.0 * e:
            determined = False
            notes.append(f"l/d = {ell / d:.3g} +- {e / d:.2g} is not determined (at a search "
                         f"bound [{ell_lo / d:g}, {ell_hi / d:g}] or within 2 sigma of 0)")
        elif height < 6.0 * ell:
            determined = False
            notes.append(f"l = {ell / d:.3g} d > H/6: the wall layers overlap (their excess at "
                         "the centre is > 10 % of the wall's), the gap holds no bulk to fit "
                         "gamma_dot_b on: a wider gap")
    if not gb > 2.0 * err[0]:
        determined = False
        notes.append(f"no bulk rate resolved: gamma_dot_b = {gb:.3g} +- {err[0]:.2g}")
    if width and min(l_lo, l_hi) < width:
        notes.append(f"l = {min(l_lo, l_hi) / d:.3g} d is below the kernel width {width / d:g} "
                     "d: the deconvolution factor M(l) is large; coarse-grain with a narrower "
                     "kernel")
    out["determined"] = determined
    return out


def _check_summary(fit: dict) -> dict:
    keys = ("gamma_dot_b", "gamma_dot_b_err", "ratio", "ratio_err", "ratio_low",
            "ratio_low_err", "ratio_high", "ratio_high_err", "ell", "ell_err", "ell_low",
            "ell_low_err", "ell_high", "ell_high_err", "chi2", "dof", "determined", "notes")
    return {k: fit[k] for k in keys if fit.get(k) is not None}


def fit_wall_layer(table: pd.DataFrame, meta: Mapping, *, wall_margin: float | None = None,
                   slip_span: float = 3.0, deconvolve: bool = True,
                   model: str = "two_sided", error_smoothing: float = 2.5) -> dict:
    """Fit the wall-layer profile (2) (``model``: one of WALL_LAYER_MODELS) and the wall slip of
    one plane-shear field table.

    ``table``: fields.csv as a DataFrame (columns y, gamma_dot, gamma_dot_err, v, v_err; I, p,
    mu and their errors if present); ``meta``: fields.json (``case``, ``geometry_measured``,
    ``coarse_graining``). ``wall_margin`` (grain diameters): bins closer to a wall are left out;
    default d + 1.5 w (the first flowing grains' centres lie about d from the wall grains' centre
    line; the kernel's truncation by the wall reaches about 1.5 w past them: on the long test run,
    phi is within 2 % of its bulk there). ``slip_span``: length (d) of the near-wall bins of the
    slip extrapolation. ``deconvolve``: fit through the kernel (module docstring); False fits the
    smoothed profile as it is. ``error_smoothing`` (d): the weights' sigma is the RMS of
    ``gamma_dot_err`` over the fitted bins within this distance (0: each bin's own). The
    coarse-graining's errors come from 4-8 time blocks, so they scatter by ~30 % from bin to bin
    (1/sqrt(2 (blocks - 1))); weighted by them, the few bins whose error came out low carry the
    fit (on the campaign's runs l moved by up to 1.5 sigma). The RMS over +-2.5 d keeps the
    errors' variation across the gap and removes that scatter.

    Returns a dict (lengths in d, rates in the table's units): ``model``, ``fit_model``
    (``model`` argument) and ``fit_model_meaning``, ``ell`` (l/d; ``independent``: the
    inverse-variance mean of ``ell_low``, ``ell_high``), ``ell_err``, ``gamma_dot_b``,
    ``gamma_dot_b_err``, ``gamma_dot_w``, ``gamma_dot_w_err``, ``ratio`` (gamma_dot_w /
    gamma_dot_b; two walls: their mean), ``ratio_err``, per wall (not ``symmetric``)
    ``ratio_low[_err]``, ``ratio_high[_err]``, ``gamma_dot_w_low[_err]``,
    ``gamma_dot_w_high[_err]``, ``covariance`` (params, matrix; l's in d),
    ``chi2``, ``dof``, ``n_bins``, ``n_eff``, ``error_scale``, ``range``, ``wall_margin``,
    ``deconvolved`` (kernel name and width or None), ``kernel_factor`` (M(l)), ``I_bulk``
    (gamma_dot_b d sqrt(rho_s / p)), ``I_bulk_err``, ``p_mean``, ``mu_bulk``, ``mu_bulk_err``,
    ``I_centre[_err]`` (the table's I over the central bins, model-free: the bulk I to use when
    the fit is not determined), ``near_wall_ratio[_err]`` (model-free: mean gamma_dot over the
    first 2 d of fitted bins at both walls over its mean in the central third of the gap;
    ``near_wall_ratio_low/high[_err]`` each wall alone), ``H``, ``wall_velocity``,
    ``checks`` (the other models on the same bins: ``symmetric`` and ``independent``
    summaries, ``walls_differ`` (|R_high - R_low| > 2 sigma), ``ratio_difference[_err]``,
    ``ells_differ`` (the independent fit's l's differ by > 2 sigma)), ``steady``
    (fields.json ``window.steady``; false adds a note, the fit is kept),
    ``slip`` (per wall: ``low``/``high`` with ``wall_velocity``, ``extrapolated_velocity[_err]``,
    ``slip_velocity[_err]``, ``slip_fraction[_err]``, ``bins``, ``range``;
    ``total_slip_fraction[_err]``, ``method``), ``determined`` (bool) and ``notes``.
    A run whose wall layer is not resolved (module docstring, "Determined") gets
    ``determined: False`` and notes saying why, not an error; bad tables raise WallLayerError.
    """
    if model not in WALL_LAYER_MODELS:
        raise WallLayerError(f"wall-layer model {model!r}: need one of "
                             f"{', '.join(WALL_LAYER_MODELS)}")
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
    if not error_smoothing >= 0:
        raise WallLayerError(f"error_smoothing {error_smoothing!r} must be >= 0 (d)")
    yu, ru, su = y[use], rate[use], rate_err[use]
    if error_smoothing > 0:
        su = np.array([math.sqrt(float(np.mean(su[np.abs(yu - yk) <= error_smoothing * d] ** 2)))
                       for yk in yu])
    use_kernel = kernel if deconvolve else None
    notes: list[str] = []
    if kernel is None and deconvolve:
        notes.append("fields.json gives no coarse_graining kernel/width: the smoothed profile "
                     "is fitted as it is (not deconvolved)")

    window = meta.get("window") if isinstance(meta.get("window"), Mapping) else {}
    steady = window.get("steady")
    if steady is False:
        notes.append("the averaging window is not a steady state (fields.json window.steady "
                     f"false: {window.get('steady_reason', 'no reason given')}): the profile "
                     "may still drift")
    n_eff = independent_samples(n, float(np.ptp(yu)), width)
    main = _fit_profile(yu, ru, su, height, d, use_kernel, model, n_eff, width)
    notes += main["notes"]
    gb, ratio, ell = main["gamma_dot_b"], main["ratio"], main["ell"]
    err_gb, err_ratio, err_ell = main["gamma_dot_b_err"], main["ratio_err"], main["ell_err"]
    determined = main["determined"]
    # the other readings of the same bins, as checks on the model's assumptions
    checks: dict = {}
    if model != "symmetric":
        sym = _fit_profile(yu, ru, su, height, d, use_kernel, "symmetric", n_eff, width)
        checks["symmetric"] = _check_summary(sym)
        if main["ratio_low"] is not None:
            diff = main["ratio_high"] - main["ratio_low"]
            checks["walls_differ"] = bool(abs(diff) > 2.0 * main["ratio_difference_err"])
            checks["ratio_difference"] = diff
            checks["ratio_difference_err"] = main["ratio_difference_err"]
    if model != "independent":
        ind = _fit_profile(yu, ru, su, height, d, use_kernel, "independent", n_eff, width)
        checks["independent"] = _check_summary(ind)
        if ind["ell_high"] is not None and np.isfinite(ind["ell_difference_err"]):
            checks["ells_differ"] = bool(abs(ind["ell_high"] - ind["ell_low"])
                                         > 2.0 * ind["ell_difference_err"])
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
            rel = math.hypot(err_gb / gb if gb else float("nan"),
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
        for wall, sel in (("low", use & (y <= margin + 2.0 * d)),
                          ("high", use & (y >= height - margin - 2.0 * d))):
            if sel.sum() >= 2:
                m_w = float(np.mean(rate[sel]))
                e_w = math.sqrt(float(np.mean(rate_err[sel] ** 2))
                                / independent_samples(int(sel.sum()), float(np.ptp(y[sel])),
                                                      width))
                out_bulk[f"near_wall_ratio_{wall}"] = m_w / m_mid
                out_bulk[f"near_wall_ratio_{wall}_err"] = m_w / m_mid * math.hypot(
                    e_w / m_w, e_mid / m_mid)
    slip = _slip(y, table["v"].to_numpy(float), table["v_err"].to_numpy(float), height,
                 velocity, margin, slip_span * d, width)
    result = {
        "case": case.get("name"),
        "model": WALL_LAYER_MODEL,
        "fit_model": model, "fit_model_meaning": WALL_LAYER_MODELS[model],
        "ell": ell / d, "ell_err": err_ell / d,
        "gamma_dot_b": float(gb), "gamma_dot_b_err": float(err_gb),
        "gamma_dot_w": main["gamma_dot_w"], "gamma_dot_w_err": main["gamma_dot_w_err"],
        "ratio": float(ratio), "ratio_err": float(err_ratio),
    }
    for key in ("ratio_low", "ratio_low_err", "ratio_high", "ratio_high_err", "gamma_dot_w_low",
                "gamma_dot_w_low_err", "gamma_dot_w_high", "gamma_dot_w_high_err"):
        if main.get(key) is not None:
            result[key] = main[key]
    for key in ("ell_low", "ell_low_err", "ell_high", "ell_high_err"):
        if main.get(key) is not None:
            result[key] = main[key] / d
    result.update({
        "covariance": {"params": main["params"], "matrix": main["covariance"].tolist()},
        "chi2": main["chi2"], "dof": main["dof"], "n_bins": n, "n_eff": n_eff,
        "error_scale": main["error_scale"],
        "range": [float(yu.min()), float(yu.max())], "wall_margin": wall_margin,
        "error_smoothing": error_smoothing,
        "deconvolved": ({"kernel": kernel.name, "width": kernel.width}
                        if use_kernel is not None else None),
        "kernel_factor": cosh_moment(use_kernel, ell) if use_kernel is not None else 1.0,
        **out_bulk,
        "H": height, "wall_velocity": velocity,
        "slip": slip,
        "checks": checks,
        "steady": steady if isinstance(steady, bool) else None,
        "determined": determined,
        "notes": notes,
    })
    return result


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
                   mu_s: float | None = None, mu_s_err: float = 0.0, A: float | None = None,
                   A_err: float = 0.0) -> dict:
    """l/d and gamma_dot_w/gamma_dot_b of several runs (:func:`fit_wall_layer` results, a list or
    a mapping case -> result) against the bulk inertial number I.

    Fits, over the runs whose wall layer is ``determined``: l/d = c_l I^(-alpha_l) and
    gamma_dot_w/gamma_dot_b - 1 = c_R I^(-alpha_R) (weighted in log space, Birge-scaled errors).
    Rognon et al.'s own scaling could not be retrieved here (docs/calibration.md says so): the
    comparison point written is the NGF one, l = xi = A d / sqrt(mu - mu_s) with the linear
    local law mu - mu_s = b I, i.e. alpha_l = 1/2 (``alpha_ngf``, and whether alpha_l is within
    2 sigma of it). With ``mu_s`` given, each run also gets A_wall = (l/d) sqrt(mu_bulk - mu_s)
    (the NGF amplitude that its wall layer implies) and their weighted mean ``A_wall``; with
    ``A`` (the calibration's) too, each run gets NGF's expectation ``xi_ngf`` = A d /
    sqrt(mu_bulk - mu_s) (in d, with ``xi_ngf_err``) and ``ell_over_xi`` (l / xi_ngf).

    Returns ``runs`` (case, I, I_err, ell, ell_err, ratio, ratio_err[, A_wall, A_wall_err]),
    ``n_runs``, ``ell_law`` and ``ratio_law`` (c, c_err, alpha, alpha_err, chi2, dof) when at
    least 2 runs at distinct I are determined, ``alpha_ngf``, ``alpha_consistent_with_ngf``,
    ``alpha_tells_ngf_from_constant`` (false, with a note, when alpha is within 2 sigma of both 0
    and 1/2),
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
                if A is not None and A > 0:
                    xi = A / math.sqrt(excess)
                    run["mu_bulk"] = float(r["mu_bulk"])
                    run["xi_ngf"] = xi
                    run["xi_ngf_err"] = xi * math.hypot(A_err / A, 0.5 * de / excess)
                    run["ell_over_xi"] = run["ell"] / xi
                    run["ell_over_xi_err"] = run["ell_over_xi"] * math.hypot(
                        run["ell_err"] / run["ell"], run["xi_ngf_err"] / xi)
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
        # whether the runs can tell NGF's 1/2 from no I dependence at all
        out["alpha_tells_ngf_from_constant"] = not (
            abs(law["alpha"]) <= 2 * law["alpha_err"] and out["alpha_consistent_with_ngf"])
        if not out["alpha_tells_ngf_from_constant"]:
            notes.append(f"alpha = {law['alpha']:.2g} +- {law['alpha_err']:.2g}: within 2 sigma "
                         "of both 0 (l independent of I) and NGF's 1/2: the runs do not measure "
                         "the exponent")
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
