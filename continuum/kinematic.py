"""Kinematic granular fluidity (Zhang & Kamrin, PRL 2017): g = F(phi) delta_v / d.

Zhang & Kamrin found that the NGF fluidity g = gamma_dot / mu is a kinematic field, the velocity
fluctuation delta_v over the grain size times a function of the solid fraction alone, F(phi),
which decreases with phi in the dense range (F -> 0 towards jamming; in 2D roughly linear for
phi ~ 0.7-0.8). Calibrated where gamma_dot is resolved, the formula gives g where gamma_dot is
below its noise (creep zones) but the fluctuations are still measured.

**delta_v of the coarse-graining.** ``dv`` of coarsegrain (docs/coarsegrain.md "Definitions") is
dv^2 = tr sigma^k / rho with sigma^k_ab = <sum_i m_i v_ia v_ib psi>/A - <j_a><j_b>/<rho> per time
block: the rms of the full fluctuation vector (all components) about the block-averaged,
kernel-weighted mean velocity *at the bin centre*, V(y) = <j>/<rho>, not about the mean velocity
at each grain's own position (the definition of Zhang & Kamrin and of Artoni & Richard, PRE 2015).
A grain at y_i within the kernel of bin y has mean velocity u(y_i) = V(y) + u'(y) (y_i - y) + ...,
so the bin-mean definition adds the mean-flow spread across the kernel:

    dv^2 = delta_v^2 + (du_f/dq)^2 s^2,   s^2 = int u^2 psi(u) du   (linear u, uniform density)

with du_f/dq the gradient of the flow component: plane shear dv_x/dy (column ``dv_dy``); annular
d v_t/dr = omega + r d omega/dr = v/r + ``r_domega_dr`` (a rigid rotation has gamma_dot = 0 but
d v_t/dr = Omega). :func:`local_fluctuation` removes it: delta_v = sqrt(max(dv^2 - (u' s)^2, 0))
(``correct_kernel_spread``; Gaussian s = w). It is small in dense slow flow (dv >> gamma_dot w)
and vanishes where the flow creeps.

**Fit.** On resolved bins (gamma_dot > ``resolve_sigmas`` gamma_dot_err, finite g, dv, phi, not
within ``wall_margin`` of a wall), F_k = g_k d / delta_v_k with
F_err = F sqrt((g_err/g)^2 + (dv_err/dv)^2). The form is Zhang & Kamrin's linear dense branch,
F(phi) = a (phi_c - phi) (``linear``; phi_c = where F vanishes), fitted as F = c0 + c1 phi by
weighted least squares with effective variance F_err^2 + c1^2 phi_err^2; a = -c1,
phi_c = -c0/c1, their errors by the delta method. Kernel-correlated bins count as n_eff per table
(as continuum.wall_layers), the covariance is inflated by n / n_eff and by the Birge ratio when
chi2_eff/dof_eff > 1.

See docs/calibration.md "Kinematic fluidity".
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd

from continuum.field_profiles import (
    FieldTableError,
    boundaries,
    grain_diameter,
    kernel_from_meta,
    source_name,
)
from continuum.wall_layers import independent_samples, kernel_variance, require_table_columns
from granular_case.case import GEOMETRIES

FORM = "F(phi) = a (phi_c - phi), fitted as F = c0 + c1 phi (a = -c1, phi_c = -c0/c1)"
DV_DEFINITION = (
    "coarsegrain dv: rms of the full fluctuation vector about the block-averaged kernel-weighted "
    "mean velocity at the bin centre (not at each grain's position); the mean-flow spread across "
    "the kernel, (du_f/dq)^2 int u^2 psi, is subtracted when correct_kernel_spread")
COORDINATES = {name: spec.coordinate for name, spec in GEOMETRIES.items()}


class KinematicError(ValueError):
    """A table or fit that cannot be used (key/value named in the message)."""


def _geometry(meta: Mapping) -> str:
    case = meta.get("case") if isinstance(meta, Mapping) else None
    geometry = case.get("geometry") if isinstance(case, Mapping) else None
    if geometry not in COORDINATES:
        raise KinematicError(f"{source_name(meta)}: case.geometry = {geometry!r}: need one of "
                             f"{', '.join(COORDINATES)}")
    return geometry


def _walls(meta: Mapping, geometry: str) -> tuple[float | None, float | None]:
    """Coordinates of the walls (low, high; None for a free surface): field_profiles.boundaries."""
    try:
        low, high, high_is_wall = boundaries(meta)
    except FieldTableError as exc:
        raise KinematicError(f"{source_name(meta)}: {exc}") from None
    return low, (high if high_is_wall else None)


def flow_gradient(table: pd.DataFrame, geometry: str) -> np.ndarray | None:
    """d u_f / d q of the flow component in the basis of the kinetic stress, or None if the table
    lacks the signed-rate column (plane: dv_d<q>; annular: v/r + r_domega_dr)."""
    if geometry == "annular_shear":
        if "r_domega_dr" not in table.columns:
            return None
        r = table["r"].to_numpy(float)
        return table["v"].to_numpy(float) / r + table["r_domega_dr"].to_numpy(float)
    column = f"dv_d{COORDINATES[geometry]}"
    return table[column].to_numpy(float) if column in table.columns else None


def local_fluctuation(table: pd.DataFrame, meta: Mapping, correct_kernel_spread: bool = True
                      ) -> tuple[np.ndarray, np.ndarray, str]:
    """(delta_v, delta_v_err, note): the table's dv with the kernel's mean-flow spread removed
    (module docstring) if ``correct_kernel_spread`` and the kernel and signed rate are known."""
    geometry = _geometry(meta)
    dv = table["dv"].to_numpy(float)
    dv_err = (table["dv_err"].to_numpy(float) if "dv_err" in table.columns
              else np.full_like(dv, np.nan))
    if not correct_kernel_spread:
        return dv, dv_err, "dv as coarse-grained (bin-mean reference), not corrected"
    kernel = kernel_from_meta(meta)
    grad = flow_gradient(table, geometry)
    if kernel is None or grad is None:
        return dv, dv_err, ("dv not corrected for the kernel's mean-flow spread (fields.json has "
                            "no kernel, or the table no signed rate column)")
    spread2 = (grad**2) * kernel_variance(kernel)
    local = np.sqrt(np.maximum(dv**2 - spread2, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        err = np.where(local > 0, dv * dv_err / local, np.nan)  # d(local) = dv d(dv) / local
    return local, err, (f"dv corrected: delta_v^2 = dv^2 - (du_f/dq)^2 s^2, s^2 = "
                        f"{kernel_variance(kernel):.4g} ({kernel.name}, w = {kernel.width:g})")


def _selection(table: pd.DataFrame, meta: Mapping, wall_margin: float | None):
    geometry = _geometry(meta)
    coord = COORDINATES[geometry]
    require_table_columns(table, (coord, "phi", "gamma_dot", "gamma_dot_err", "g", "dv"), meta,
                          KinematicError)
    d = grain_diameter(meta)
    kernel = kernel_from_meta(meta)
    width = kernel.width if kernel is not None else None
    if wall_margin is None:
        wall_margin = 1.0 + 1.5 * (width / d if width else 1.0)
    if not wall_margin >= 0:
        raise KinematicError(f"wall_margin {wall_margin!r}: must be >= 0 (grain diameters)")
    q = table[coord].to_numpy(float)
    lo, hi = _walls(meta, geometry)
    inside = q >= lo + wall_margin * d
    if hi is not None:
        inside &= q <= hi - wall_margin * d
    return geometry, coord, q, inside, d, width, wall_margin


def _resolved(table: pd.DataFrame, sigmas: float) -> np.ndarray:
    rate = table["gamma_dot"].to_numpy(float)
    err = table["gamma_dot_err"].to_numpy(float)
    return np.isfinite(rate) & np.isfinite(err) & (rate > sigmas * err)


def fit_kinematic(tables: Sequence[tuple[pd.DataFrame, Mapping]], *,
                  resolve_sigmas: float = 2.0, wall_margin: float | None = None,
                  correct_kernel_spread: bool = True) -> dict:
    """Fit F(phi) = g d / delta_v on the resolved bins of ``tables`` ((table, meta) pairs:
    fields.csv as a DataFrame and fields.json) of any geometry.

    Tables without a ``dv`` column are skipped with a note (``skipped``), not an error; a table
    of unknown geometry or missing phi/gamma_dot/g columns is an error (KinematicError).

    Returns ``form``, ``a``, ``a_err``, ``phi_c``, ``phi_c_err``, ``c0``, ``c1``, ``covariance``
    (params [c0, c1], matrix), ``chi2``, ``dof``, ``n_points``, ``n_eff``, ``error_scale``,
    ``phi_range`` (of the points), ``resolve_sigmas``, ``wall_margin``, ``dv_definition``,
    ``dv_notes`` (per case), ``cases`` (used), ``skipped`` (case: reason), ``points`` (case,
    coordinate, phi, F, F_err), ``determined`` and ``notes``. Raises KinematicError when fewer
    than 3 points in total are resolved.
    """
    if not resolve_sigmas > 0:
        raise KinematicError(f"resolve_sigmas {resolve_sigmas!r}: must be > 0")
    phis, fs, ferrs, perrs, points, cases, dv_notes = [], [], [], [], [], [], {}
    skipped: dict[str, str] = {}
    n_total, n_eff_total = 0, 0.0
    margin_used = wall_margin
    for k, (table, meta) in enumerate(tables):
        name = ((meta.get("case") or {}).get("name") if isinstance(meta, Mapping) else None) \
            or f"table {k}"
        if "dv" not in table.columns:
            skipped[name] = "no column 'dv' (velocity fluctuation): not used for F(phi)"
            continue
        geometry, coord, q, inside, d, width, margin_used = _selection(table, meta, wall_margin)
        dv, dv_err, note = local_fluctuation(table, meta, correct_kernel_spread)
        dv_notes[name] = note
        g = table["g"].to_numpy(float)
        g_err = (table["g_err"].to_numpy(float) if "g_err" in table.columns
                 else np.full_like(g, np.nan))
        phi = table["phi"].to_numpy(float)
        phi_err = (table["phi_err"].to_numpy(float) if "phi_err" in table.columns
                   else np.zeros_like(phi))
        with np.errstate(divide="ignore", invalid="ignore"):
            f = g * d / dv
            f_err = np.abs(f) * np.sqrt((g_err / g) ** 2 + (dv_err / dv) ** 2)
        use = (inside & _resolved(table, resolve_sigmas) & np.isfinite(f) & np.isfinite(f_err)
               & (f_err > 0) & np.isfinite(phi) & (dv > 0))
        n = int(use.sum())
        if n == 0:
            skipped[name] = (f"no resolved bins (gamma_dot > {resolve_sigmas:g} gamma_dot_err, "
                             f"finite g and dv, {margin_used:g} d from the walls)")
            continue
        cases.append(name)
        spacing = float(np.median(np.diff(q))) if len(q) > 1 else 0.0
        n_total += n
        n_eff_total += independent_samples(n, n * spacing, width)
        phis.append(phi[use])
        fs.append(f[use])
        ferrs.append(f_err[use])
        perrs.append(np.nan_to_num(phi_err[use]))
        points += [{"case": name, coord: float(qq), "phi": float(pp), "F": float(ff),
                    "F_err": float(ee)} for qq, pp, ff, ee in zip(q[use], phi[use], f[use],
                                                                  f_err[use], strict=True)]
    if n_total < 3:
        raise KinematicError(
            f"kinematic fluidity: {n_total} resolved bins in all the tables (need 3 for the "
            f"linear F(phi)); skipped: {skipped or 'none'}")
    x, yv = np.concatenate(phis), np.concatenate(fs)
    sy, sx = np.concatenate(ferrs), np.concatenate(perrs)
    coef = np.polyfit(x, yv, 1, w=1.0 / sy)[::-1]  # (c0, c1)
    for _ in range(20):  # effective variance with the current slope
        sig = np.sqrt(sy**2 + (coef[1] * sx) ** 2)
        a_mat = np.stack([np.ones_like(x), x], axis=1) / sig[:, None]
        cov = np.linalg.inv(a_mat.T @ a_mat)
        new = cov @ (a_mat.T @ (yv / sig))
        if np.allclose(new, coef, rtol=1e-12, atol=1e-14):
            coef = new
            break
        coef = new
    resid = (yv - coef[0] - coef[1] * x) / sig
    chi2 = float(resid @ resid)
    dof_eff = n_eff_total - 2.0
    birge = (chi2 * n_eff_total / n_total) / dof_eff if dof_eff > 0 else float("nan")
    scale = (n_total / n_eff_total) * (max(1.0, birge) if math.isfinite(birge) else 1.0)
    cov = cov * scale
    c0, c1 = float(coef[0]), float(coef[1])
    notes: list[str] = []
    determined = True
    if not c1 < 0:
        determined = False
        notes.append(f"F(phi) does not decrease with phi (slope {c1:.3g}): phi_c is meaningless")
    phi_c = -c0 / c1 if c1 != 0 else float("nan")
    grad_pc = np.array([-1.0 / c1, c0 / c1**2]) if c1 != 0 else np.array([np.nan, np.nan])
    phi_c_err = float(math.sqrt(max(grad_pc @ cov @ grad_pc, 0.0)))
    a_err = float(math.sqrt(cov[1, 1]))
    if determined and not a_err < abs(c1):
        determined = False
        notes.append(f"slope a = {-c1:.3g} +- {a_err:.2g}: not significant")
    if np.ptp(x) < 0.01:
        notes.append(f"resolved phi spans only {x.min():.4f} .. {x.max():.4f}: F(phi) is "
                     "extrapolated beyond it")
    return {
        "form": FORM,
        "a": -c1, "a_err": a_err, "phi_c": phi_c, "phi_c_err": phi_c_err,
        "c0": c0, "c1": c1,
        "covariance": {"params": ["c0", "c1"], "matrix": cov.tolist()},
        "chi2": chi2, "dof": n_total - 2, "n_points": n_total, "n_eff": n_eff_total,
        "error_scale": math.sqrt(scale),
        "phi_range": [float(x.min()), float(x.max())],
        "resolve_sigmas": resolve_sigmas, "wall_margin": margin_used,
        "correct_kernel_spread": correct_kernel_spread,
        "dv_definition": DV_DEFINITION, "dv_notes": dv_notes,
        "cases": cases, "skipped": skipped, "points": points,
        "determined": determined, "notes": notes,
    }


def F_of_phi(fit: Mapping, phi) -> tuple[np.ndarray, np.ndarray]:
    """(F, F_err) of the fitted linear form at ``phi``, F clipped at 0 (jammed beyond phi_c);
    F_err from the parameter covariance."""
    phi = np.asarray(phi, float)
    c0, c1 = fit["c0"], fit["c1"]
    cov = np.asarray(fit["covariance"]["matrix"], float)
    f = c0 + c1 * phi
    var = cov[0, 0] + 2 * phi * cov[0, 1] + phi**2 * cov[1, 1]
    return np.maximum(f, 0.0), np.sqrt(np.maximum(var, 0.0))


def kinematic_fluidity(table: pd.DataFrame, fit: Mapping, meta: Mapping | None = None, *,
                       significance: float = 2.0
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(g_kin, g_kin_err, mask) on every bin of ``table``: g_kin = F(phi) delta_v / d with the
    fit of :func:`fit_kinematic` (delta_v as it defined it: ``correct_kernel_spread``, the wall
    margin), g_kin_err from F's covariance and dv_err; ``mask`` is True where g_kin extends g:
    gamma_dot not resolved (gamma_dot <= fit's resolve_sigmas gamma_dot_err) but g_kin >
    ``significance`` g_kin_err, F(phi) > 0, outside the wall margin. ``meta`` (fields.json) is
    needed for the geometry, kernel and walls. A table without ``dv`` raises KinematicError: call
    :func:`creep_extent` for the skip-with-a-note behaviour.
    """
    if meta is None:
        raise KinematicError("kinematic_fluidity needs the table's metadata (fields.json)")
    if "dv" not in table.columns:
        raise KinematicError(f"{source_name(meta)}: no column 'dv': no kinematic fluidity")
    _, _, _, inside, d, _, _ = _selection(table, meta, fit.get("wall_margin"))
    dv, dv_err, _ = local_fluctuation(table, meta, bool(fit.get("correct_kernel_spread", True)))
    phi = table["phi"].to_numpy(float)
    f, f_err = F_of_phi(fit, phi)
    g_kin = f * dv / d
    g_kin_err = np.sqrt((f_err * dv) ** 2 + (f * np.nan_to_num(dv_err)) ** 2) / d
    unresolved = ~_resolved(table, float(fit.get("resolve_sigmas", 2.0)))
    mask = (unresolved & inside & np.isfinite(g_kin) & (f > 0)
            & (g_kin > significance * g_kin_err))
    return g_kin, g_kin_err, mask


def creep_extent(table: pd.DataFrame, meta: Mapping, fit: Mapping, *,
                 significance: float = 2.0) -> dict:
    """How far the kinematic fluidity reaches into the creep zone of one table.

    Returns ``available`` (False with a ``note`` for a table without dv: skipped, not an
    error), ``coordinate``, ``resolved_length`` (d: total length of bins where gamma_dot is
    resolved), ``extension_length`` (d: total length of bins where g_kin extends g,
    kinematic_fluidity's mask), ``tail`` (the masked bins next to the largest contiguous
    resolved zone, walking away from it over bins covered by g or g_kin: ``from``, ``to`` (the
    first and last masked bin), ``length`` (d, masked bins only), or None), ``phi_beyond_fit``
    (masked bins whose phi lies outside the fit's phi range: F extrapolated there),
    ``bin_spacing``.
    """
    geometry = _geometry(meta)
    coord = COORDINATES[geometry]
    if "dv" not in table.columns:
        return {"available": False, "coordinate": coord,
                "note": f"{source_name(meta)}: no column 'dv': kinematic fluidity skipped"}
    _, _, q, inside, d, _, _ = _selection(table, meta, fit.get("wall_margin"))
    g_kin, g_kin_err, mask = kinematic_fluidity(table, fit, meta, significance=significance)
    resolved = _resolved(table, float(fit.get("resolve_sigmas", 2.0))) & inside
    spacing = float(np.median(np.diff(q))) if len(q) > 1 else 0.0
    tail = None
    if resolved.any() and mask.any():
        # the largest contiguous resolved zone; from its edges walk outward over bins covered by
        # g (resolved, e.g. a chance 2-sigma bin) or g_kin (masked); keep the side with more
        # masked bins
        # (a single unresolved bin between two resolved ones, a 2-sigma chance, is closed)
        zone = resolved.copy()
        zone[1:-1] |= resolved[:-2] & resolved[2:]
        edges = np.flatnonzero(np.diff(np.concatenate([[0], zone.astype(int), [0]])))
        starts, ends = edges[::2], edges[1::2] - 1
        k = int(np.argmax(ends - starts))
        covered = resolved | mask
        best = None
        for i, step in ((ends[k] + 1, 1), (starts[k] - 1, -1)):
            run = []
            while 0 <= i < len(q) and covered[i]:
                if mask[i]:
                    run.append(i)
                i += step
            if run and (best is None or len(run) > len(best)):
                best = run
        if best is not None:
            tail = {"from": float(q[best[0]]), "to": float(q[best[-1]]),
                    "length": len(best) * spacing / d}
    lo, hi = fit.get("phi_range", [-np.inf, np.inf])
    phi = table["phi"].to_numpy(float)
    return {
        "available": True, "coordinate": coord, "bin_spacing": spacing / d,
        "resolved_length": float(resolved.sum() * spacing / d),
        "extension_length": float(mask.sum() * spacing / d),
        "tail": tail,
        "phi_beyond_fit": int(np.sum(mask & ((phi < lo) | (phi > hi)))),
    }
