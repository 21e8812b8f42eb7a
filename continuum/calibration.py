"""Calibration of the local law mu(I) from homogeneous (plane-shear) DEM field tables.

Each table is one run. Its *bulk* (bins farther than ``wall_margin`` grain diameters from both
walls) gives one point (I, mu) with standard errors; the points of all runs are fitted by
weighted least squares with errors in both variables (effective variance method):

    chi2(p) = sum_k (mu_k - f(I_k; p))^2 / (mu_err_k^2 + f'(I_k; p)^2 I_err_k^2)

The laws (dimensionless; I = gamma_dot d / sqrt(p / rho_s)):

* ``linear``: mu = mu_s + b I
* ``jop``:    mu = mu_s + (mu_2 - mu_s) / (I_0 / I + 1)

Parameter uncertainties come from the covariance (J^T J)^-1 of the weighted residuals at the
minimum, with the input errors taken as absolute (not rescaled by chi2/dof; chi2 and dof are
written so a user can judge the fit). The nonlocal amplitude A is measured on the tables of the
other geometries (every table may be given, of any geometry): by direct extraction of xi
(continuum.xi_direct, ``xi.csv``) and by an inverse fit with the steady solver
(continuum.xi_inverse); ``--fix A=...`` pins it instead. Beside them: the kinematic fluidity
F(phi) of Zhang & Kamrin (continuum.kinematic), whose g extends the direct extraction into
creeping zones; the wall layers of every plane-shear table (continuum.wall_layers) with their
NGF reading, a wall fluidity g_w per run (continuum.xi_inverse.fit_wall_fluidity); and, on
request, a bootstrap of all the errors (:func:`bootstrap_errors`: of the tables' time blocks,
:func:`block_bootstrap`, where every table has them, else :func:`parametric_bootstrap`). See
docs/calibration.md.
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import sys
import tempfile
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.optimize import least_squares

from continuum.calibration_synthetic import correlated_noise
from continuum.case import GEOMETRIES, CaseError, validate_case
from continuum.field_profiles import (
    FieldTableError,
    kernel_width,
    read_block_values,
    read_field_profile,
    read_table,
)
from continuum.kinematic import KinematicError, creep_extent, fit_kinematic, kinematic_fluidity
from continuum.noise_correlation import error_with_known_part
from continuum.options import (
    BULK_WALL_MARGIN,
    DEFAULT_LAW,
    DEFAULT_METHOD,
    LAWS,
    METHODS,
    NOT_FITTED,
)
from continuum.wall_layers import WallLayerError, fit_wall_layer, rognon_scaling
from continuum.xi_direct import (
    MIN_BLOCKS,
    DirectExtractionError,
    DirectOptions,
    extract,
    local_fluidity,
    make_law,
)
from continuum.xi_inverse import (
    NOT_LINEAR_ADVICE,
    InverseFitError,
    InverseOptions,
    fit_inverse,
    fit_wall_fluidity,
    law_covariance_by_refits,
    prepare_case,
)


class CalibrationError(ValueError):
    """Bad input to the calibration (file, key or value named in the message)."""


KINEMATIC_REASON = "kinematic g"  # xi.csv reason of a point whose g is F(phi) delta_v / d
METHOD = (
    "effective-variance weighted least squares (errors in mu and I) on per-run bulk means; "
    "parameter errors from the covariance with absolute input errors"
)


# ---------------------------------------------------------------------------------------------
# field tables


def read_field_table(path: str | Path) -> tuple[pd.DataFrame, dict]:
    """Read ``fields.csv`` and the ``fields.json`` beside it (empty dict if there is none;
    :func:`continuum.field_profiles.read_table`, CalibrationError naming the file)."""
    return read_table(path, CalibrationError)


def table_case(meta: dict, meta_path: Path) -> dict:
    """The validated case mapping from a table's metadata (``meta["case"]``)."""
    if "case" not in meta:
        raise CalibrationError(f"{meta_path}: missing key 'case' (the case mapping of the run)")
    try:
        return validate_case(meta["case"], str(meta_path))
    except CaseError as exc:
        raise CalibrationError(str(exc)) from None


def require_columns(table: pd.DataFrame, columns: Sequence[str], path: Path) -> None:
    """Fail naming the first missing column."""
    for column in columns:
        if column not in table.columns:
            raise CalibrationError(
                f"{path}: missing column '{column}' (columns: {', '.join(map(str, table.columns))})"
            )


# ---------------------------------------------------------------------------------------------
# bulk points


@dataclass
class BulkPoint:
    """One run's bulk mean of I and mu with standard errors (dimensionless)."""

    case: str
    file: str
    I: float  # noqa: E741 - the inertial number's usual name
    I_err: float
    mu: float
    mu_err: float
    n_bins: int  # bins in the bulk
    n_eff: float  # independent samples among them (kernel correlation, see correlated_bins)
    range: tuple[float, float]  # coordinate of the first and last bulk bin
    operating_point: tuple  # loading that distinguishes runs (pressure, drive, gap)
    # where the errors come from: "blocks" (the time blocks' bulk means) or "n_eff" (the bins'
    # errors over the independent bins); the blocks counted (0 for n_eff)
    error_source: str = "n_eff"
    n_blocks: int = 0


def independent_bins(n_bins: int, span: float, kernel_width: float | None) -> float:
    """Number of statistically independent bins among ``n_bins`` covering ``span`` (length).

    A Gaussian kernel of standard deviation w correlates the coarse-grained noise over an
    integral length 2 sqrt(pi) w, so the bulk holds about span / (2 sqrt(pi) w) independent
    samples (at least 1, at most n_bins). Without a kernel width the bins count as independent.
    """
    if kernel_width is None or kernel_width <= 0:
        return float(n_bins)
    length = 2.0 * math.sqrt(math.pi) * kernel_width
    return float(min(n_bins, max(1.0, span / length + 1.0)))


def _mean_and_error(values: np.ndarray, errors: np.ndarray | None, n_eff: float) -> tuple[float,
                                                                                         float]:
    mean = float(np.mean(values))
    if errors is not None:
        err = math.sqrt(float(np.mean(errors**2)) / n_eff)
    else:
        err = float(np.std(values, ddof=1)) / math.sqrt(n_eff)
    return mean, err


def block_bulk_errors(blocks: dict[str, np.ndarray] | None, bins: np.ndarray
                      ) -> tuple[float, float, int] | None:
    """(mu_err, I_err, nb) of the bulk means over ``bins`` from the table's time blocks: each
    block's mean of mu and of I over the bulk bins, their standard deviation over the nb
    blocks / sqrt(nb). The blocks hold the noise's real correlation along the profile, which
    the kernel's n_eff understates when the grains' fluctuations are correlated over more than
    the kernel (docs/calibration.md, "Real DEM noise is correlated beyond the kernel"). None
    without blocks of both fields, with fewer than MIN_BLOCKS, or a non-finite value there."""
    if not blocks or "mu" not in blocks or "I" not in blocks:
        return None
    mu, inertial = blocks["mu"][:, bins], blocks["I"][:, bins]
    nb = mu.shape[0]
    if nb < MIN_BLOCKS or not (np.isfinite(mu).all() and np.isfinite(inertial).all()):
        return None
    root = math.sqrt(nb)
    return (float(np.std(mu.mean(axis=1), ddof=1)) / root,
            float(np.std(inertial.mean(axis=1), ddof=1)) / root, nb)


def held_covariance(out: dict) -> dict | None:
    """The joint covariance of the law's fitted parameters and A in a calibration ``out``: the
    parameters that the per-run wall fluidity holds. Sigma_l of the law's fit;
    cov(theta_l, A) = Sigma_l a and var(A) = sigma_stat^2 + a^T Sigma_l a, a = dA/dtheta_l and
    sigma_stat A's statistical error from the method that gave A (``dA_dlaw``,
    ``error_statistical``); A fixed: the law's alone. None without a fitted law."""
    cov = out.get("covariance") or {}
    names = list(cov.get("params", []))
    if not names:
        return None
    sigma = np.asarray(cov["matrix"], float).reshape(len(names), len(names))
    method = out.get("A_method")
    source = out.get(f"A_{method}") if method in ("direct", "inverse") else None
    if not isinstance(source, dict) or not math.isfinite(source.get("error_statistical",
                                                                     math.nan)):
        return {"params": names, "matrix": sigma.tolist()}
    a = np.array([float(source.get("dA_dlaw", {}).get(n, 0.0)) for n in names])
    cross = sigma @ a
    joint = np.zeros((len(names) + 1, len(names) + 1))
    joint[:-1, :-1], joint[:-1, -1], joint[-1, :-1] = sigma, cross, cross
    joint[-1, -1] = source["error_statistical"] ** 2 + float(a @ sigma @ a)
    return {"params": [*names, "A"], "matrix": joint.tolist()}


def bulk_point(path: str | Path, wall_margin: float = BULK_WALL_MARGIN) -> BulkPoint:
    """The bulk mean (I, mu) of one homogeneous plane-shear field table.

    Walls are at coordinate 0 and H; H is ``geometry_measured.H`` of the metadata,
    else the case's ``domain.H``. ``wall_margin`` is in grain diameters (``material.d`` of the
    case, default 1 = the DEM's reduced unit). Standard errors come from the table's time
    blocks where it has them (:func:`block_bulk_errors`), else from the ``mu_err``/``I_err``
    columns if present, else from the scatter over the bulk bins, these two divided by the
    number of independent bins (:func:`independent_bins`).
    """
    path = Path(path)
    meta_path = path.with_suffix(".json")
    table, meta = read_field_table(path)
    if not meta:
        raise CalibrationError(f"{meta_path}: missing (needed for the case and the gap)")
    case = table_case(meta, meta_path)
    if case["geometry"] != "plane_shear":
        raise CalibrationError(
            f"{meta_path}: key 'case.geometry' = {case['geometry']!r}: calibration needs "
            "homogeneous plane_shear runs"
        )
    coord = GEOMETRIES[case["geometry"]].coordinate
    require_columns(table, (coord, "mu", "I"), path)
    measured = meta.get("geometry_measured", {})
    gap = measured.get("H", case["domain"]["H"]) if isinstance(measured, dict) else None
    if isinstance(gap, bool) or not isinstance(gap, int | float) or not gap > 0:
        raise CalibrationError(f"{meta_path}: key 'geometry_measured.H' = {gap!r}: must be > 0")
    d = float(case.get("material", {}).get("d", 1.0))
    margin = wall_margin * d
    y = table[coord].to_numpy(float)
    bulk = (y > margin) & (y < gap - margin)
    columns = ["mu", "I"] + [c for c in ("mu_err", "I_err") if c in table.columns]
    rows = table.loc[bulk, columns].dropna()
    if len(rows) < 2:
        raise CalibrationError(
            f"{path}: only {len(rows)} bulk bins with finite mu and I between {coord} = "
            f"{margin:g} and {gap - margin:g} (gap H = {gap:g}, wall margin {wall_margin:g} d); "
            "need at least 2: use a smaller --wall-margin or a wider gap"
        )
    y_bulk = y[rows.index.to_numpy()]
    width = kernel_width(meta, d)
    n_eff = independent_bins(len(rows), float(y_bulk.max() - y_bulk.min()), width)
    mu, mu_err = _mean_and_error(rows["mu"].to_numpy(float),
                                 rows["mu_err"].to_numpy(float) if "mu_err" in rows else None,
                                 n_eff)
    inertial, inertial_err = _mean_and_error(
        rows["I"].to_numpy(float), rows["I_err"].to_numpy(float) if "I_err" in rows else None,
        n_eff)
    try:
        from_blocks = block_bulk_errors(read_block_values(path, meta, coord, y),
                                        rows.index.to_numpy())
    except FieldTableError as exc:
        raise CalibrationError(str(exc)) from None
    source, n_blocks = "n_eff", 0
    if from_blocks is not None:
        mu_err, inertial_err, n_blocks = from_blocks
        source = "blocks"
    loading = case["loading"]
    operating = (loading.get("pressure"), loading.get("wall_velocity"),
                 loading.get("shear_stress"), float(gap))
    return BulkPoint(case["name"], str(path), inertial, inertial_err, mu, mu_err, len(rows),
                     n_eff, (float(y_bulk.min()), float(y_bulk.max())), operating, source,
                     n_blocks)


# ---------------------------------------------------------------------------------------------
# laws and the fit


def mu_of_I(law: str, params: dict[str, float], inertial: np.ndarray) -> np.ndarray:
    """mu(I) of the local law with parameters ``params`` (continuum.rheology's laws; trial
    parameters of a fit are not checked, see xi_direct.make_law)."""
    if law not in LAWS:
        raise CalibrationError(f"unknown law {law!r} (choose {', '.join(LAWS)})")
    return np.asarray(make_law(law, params).friction(np.asarray(inertial, float)), float)


def dmu_dI(law: str, params: dict[str, float], inertial: np.ndarray) -> np.ndarray:
    """d mu / d I of the local law (central difference of :func:`mu_of_I`, relative step 1e-6;
    exact for the linear law up to round-off)."""
    inertial = np.asarray(inertial, float)
    h = 1e-6 * np.maximum(np.abs(inertial), 1e-3)
    return (mu_of_I(law, params, inertial + h) - mu_of_I(law, params, inertial - h)) / (2 * h)


def parse_fix(items: Sequence[str], law: str) -> dict[str, float]:
    """``["mu_s=0.38", "A=0.7"]`` -> ``{"mu_s": 0.38, "A": 0.7}``, keys checked against the law."""
    allowed = LAWS[law] + NOT_FITTED
    fixed: dict[str, float] = {}
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep:
            raise CalibrationError(f"--fix {item!r}: expected KEY=VALUE, e.g. mu_s=0.38")
        if key not in allowed:
            raise CalibrationError(
                f"--fix {item!r}: unknown key '{key}' for law '{law}' "
                f"(allowed: {', '.join(allowed)})")
        try:
            value = float(text)
        except ValueError:
            raise CalibrationError(f"--fix {item!r}: value {text!r} is not a number") from None
        if not math.isfinite(value):
            raise CalibrationError(f"--fix {item!r}: value must be finite")
        fixed[key] = value
    return fixed


def _initial_guess(law: str, points: Sequence[BulkPoint], fixed: dict[str, float]) -> dict:
    inertial = np.array([p.I for p in points])
    mu = np.array([p.mu for p in points])
    if len(points) >= 2 and np.ptp(inertial) > 0:
        slope, intercept = np.polyfit(inertial, mu, 1)
    else:
        slope, intercept = 1.0, float(mu.mean()) if len(mu) else 0.3
    guess = {"mu_s": intercept, "b": slope}
    if law == "jop":
        guess = {"mu_s": intercept, "I_0": 0.3, "mu_2": intercept + max(slope, 0.1) * 0.3 * 2}
    guess.update(fixed)
    return guess


def _check_jop_determined(params: dict, errors: dict, free: list[str],
                          inertial: np.ndarray) -> None:
    """Jop's law needs mu_2 > mu_s, I_0 > 0 and a visible saturation of mu(I) in the data."""
    bad = [n for n in ("mu_2", "I_0") if n in free
           and not (errors[n] < abs(params[n]) and params[n] > 0)]
    if bad or not params["mu_2"] > params["mu_s"]:
        values = ", ".join(f"{n} = {params[n]:.4g} +- {errors[n]:.2g}" for n in LAWS["jop"])
        raise CalibrationError(
            f"law 'jop' is not determined by these runs ({values}): mu(I) shows no saturation "
            f"over I = {inertial.min():.3g} .. {inertial.max():.3g}; use --law linear, add runs "
            "at larger I, or --fix mu_2 / I_0"
        )


def fit_local_law(points: Sequence[BulkPoint], law: str = DEFAULT_LAW,
                  fixed: dict[str, float] | None = None) -> dict:
    """Fit the law's free parameters to the points; return values, errors, covariance, chi2.

    Needs more distinct operating points than free parameters (one degree of freedom at least).
    Fixed parameters get error 0.
    """
    if law not in LAWS:
        raise CalibrationError(f"--law {law!r}: unknown (choose {', '.join(LAWS)})")
    fixed = dict(fixed or {})
    names = LAWS[law]
    free = [n for n in names if n not in fixed]
    distinct = len({p.operating_point for p in points})
    if free and distinct < len(free) + 1:
        raise CalibrationError(
            f"law '{law}' with free parameters {', '.join(free)} needs at least {len(free) + 1} "
            f"runs at distinct loading (wall velocities), got {distinct} "
            f"({', '.join(p.case for p in points) or 'none'}); add runs or --fix parameters"
        )
    inertial = np.array([p.I for p in points])
    mu = np.array([p.mu for p in points])
    sig_mu = np.array([p.mu_err for p in points])
    sig_i = np.array([p.I_err for p in points])
    if free and not np.all(sig_mu > 0):
        raise CalibrationError("a run has mu_err = 0: its bulk is constant; cannot weight the fit")
    params = _initial_guess(law, points, fixed)

    def residuals(x: np.ndarray, sigma: np.ndarray) -> np.ndarray:
        trial = params | dict(zip(free, x, strict=True))
        return (mu - mu_of_I(law, trial, inertial)) / sigma

    covariance = np.zeros((len(free), len(free)))
    if free:
        x = np.array([params[n] for n in free], float)
        for _ in range(50):  # effective variance: re-weight with the slope at the current fit
            sigma = np.sqrt(sig_mu**2 + (dmu_dI(law, params, inertial) * sig_i) ** 2)
            result = least_squares(residuals, x, args=(sigma,), method="lm", xtol=1e-14,
                                   ftol=1e-14)
            step = np.max(np.abs(result.x - x) / (np.abs(result.x) + 1e-12))
            x = result.x
            params.update(zip(free, x, strict=True))
            if step < 1e-12:
                break
        jac = result.jac  # at the converged weights
        try:
            covariance = np.linalg.inv(jac.T @ jac)
        except np.linalg.LinAlgError:
            raise CalibrationError(
                f"law '{law}': parameters {', '.join(free)} are not determined by the runs' "
                "I values (singular fit); add runs at other wall velocities or --fix some"
            ) from None
        chi2 = float(np.sum(residuals(x, sigma) ** 2))
    else:
        sigma = np.sqrt(sig_mu**2 + (dmu_dI(law, params, inertial) * sig_i) ** 2)
        chi2 = float(np.sum(((mu - mu_of_I(law, params, inertial)) / sigma) ** 2))
    errors = {n: 0.0 for n in fixed}
    errors.update({n: float(math.sqrt(covariance[i, i])) for i, n in enumerate(free)})
    if law == "jop":
        _check_jop_determined(params, errors, free, inertial)
    return {
        "params": {n: float(params[n]) for n in names},
        "errors": errors,
        "free": free,
        "covariance": covariance.tolist(),
        "chi2": chi2,
        "dof": len(points) - len(free),
    }


def _case_name(path: Path) -> tuple[str, str]:
    """(case name, geometry) of a table from its JSON (errors name the file)."""
    table, meta = read_field_table(path)
    del table
    if not meta:
        raise CalibrationError(f"{path.with_suffix('.json')}: missing (needed for the case)")
    case = table_case(meta, path.with_suffix(".json"))
    return case["name"], case["geometry"]


def _select(names: dict[str, tuple[Path, str]], chosen, option: str, default) -> list[str]:
    if chosen is None:
        return default
    unknown = [c for c in chosen if c not in names]
    if unknown:
        raise CalibrationError(f"{option} {unknown[0]!r}: no such case among the tables "
                               f"(cases: {', '.join(names)})")
    return list(chosen)


def calibrate(paths: Sequence[str | Path], law: str = DEFAULT_LAW,
              fixed: dict[str, float] | None = None, wall_margin: float = BULK_WALL_MARGIN,
              method: str = DEFAULT_METHOD, local_cases: Sequence[str] | None = None,
              nonlocal_cases: Sequence[str] | None = None,
              inverse_free: Sequence[str] = (), wall_fluidity: Sequence[str] = (),
              xi_csv: str | Path | None = None,
              direct_options: DirectOptions | None = None,
              inverse_options: InverseOptions | None = None, kinematic_g: bool = True,
              bootstrap: int = 0, bootstrap_seed: int = 0) -> dict:
    """Calibration mapping (the JSON of docs/contracts.md) from DEM field tables of any geometry.

    The local law is fitted on the bulk of the ``local_cases`` (default: every plane_shear
    table), A on the ``nonlocal_cases`` (default: every table, if any is not plane_shear or
    ``wall_fluidity`` names boundaries) by the direct extraction and/or the inverse fit
    (``method``; with ``both``, a method that refuses the tables is reported in ``A_flags``
    and the other one's A is used); ``fixed`` pins any parameter (A too: then A is not fitted).
    ``xi_csv``: where the direct extraction's per-point table is written (not written if
    None). Beside A: ``kinematic`` (F(phi) of Zhang & Kamrin on all tables with dv; with
    ``kinematic_g`` its g extends the measured g of the direct extraction into creeping
    zones), ``wall_layers`` (per plane-shear table: the cosh wall layer, slip and the NGF wall
    fluidity g_w at the calibrated A; their scaling with I), and with ``bootstrap`` = N > 0 a
    bootstrap of the errors (:func:`bootstrap_errors`: block or parametric). See
    docs/calibration.md.
    """
    if isinstance(bootstrap, bool) or not isinstance(bootstrap, int) or bootstrap < 0 \
            or bootstrap == 1:
        raise CalibrationError(f"--bootstrap {bootstrap!r}: must be 0 (none) or >= 2 "
                               "replicates")
    settings = {"law": law, "fixed": dict(fixed or {}), "wall_margin": wall_margin,
                "method": method, "local_cases": local_cases, "nonlocal_cases": nonlocal_cases,
                "inverse_free": tuple(inverse_free), "wall_fluidity": tuple(wall_fluidity),
                "direct_options": direct_options or DirectOptions(),
                "inverse_options": inverse_options or InverseOptions(),
                "kinematic_g": kinematic_g}
    out = calibrate_once(paths, xi_csv=xi_csv, extras=True, **settings)
    if bootstrap:
        out["bootstrap"] = bootstrap_errors(paths, out, bootstrap, bootstrap_seed, settings)
    return out


def calibrate_once(paths: Sequence[str | Path], law: str, fixed: dict[str, float],
                   wall_margin: float, method: str, local_cases, nonlocal_cases,
                   inverse_free: tuple, wall_fluidity: tuple, direct_options: DirectOptions,
                   inverse_options: InverseOptions, kinematic_g: bool,
                   xi_csv: str | Path | None = None, extras: bool = True) -> dict:
    """One calibration of the tables (:func:`calibrate` without the bootstrap). ``extras``:
    also the wall-layer cosh fits, their scaling and the kinematic creep extents (left out of
    bootstrap replicates, which need only the fitted numbers)."""
    if law not in LAWS:
        raise CalibrationError(f"--law {law!r}: unknown (choose {', '.join(LAWS)})")
    if method not in METHODS:
        raise CalibrationError(f"--method {method!r}: unknown (choose {', '.join(METHODS)})")
    if not wall_margin >= 0:
        raise CalibrationError(f"--wall-margin {wall_margin!r}: must be >= 0 (grain diameters)")
    if not paths:
        raise CalibrationError("no field tables given")
    bad_free = [n for n in inverse_free if n not in LAWS[law]]
    if bad_free:
        raise CalibrationError(f"--inverse-free {bad_free[0]!r}: not a parameter of law '{law}' "
                               f"(allowed: {', '.join(LAWS[law])})")
    fixed = dict(fixed)
    paths = [Path(p) for p in paths]
    tables: dict[str, tuple[Path, str]] = {}
    for path in paths:
        name, geometry = _case_name(path)
        if name in tables:
            raise CalibrationError(f"case '{name}' appears in more than one table: "
                                   f"{tables[name][0]}, {path}")
        tables[name] = (path, geometry)
    plane = [n for n, (_, geo) in tables.items() if geo == "plane_shear"]
    local = _select(tables, local_cases, "--local-cases", plane)
    others = [n for n, (_, geo) in tables.items() if geo != "plane_shear"]
    nonlocal_ = _select(tables, nonlocal_cases, "--nonlocal-cases",
                        list(tables) if others or wall_fluidity else [])

    law_fixed = {k: v for k, v in fixed.items() if k not in NOT_FITTED}
    free_law = [n for n in LAWS[law] if n not in law_fixed]
    if not local and free_law:
        raise CalibrationError(
            f"no plane_shear table for the local law (tables: {', '.join(tables)}): give "
            "homogeneous plane-shear runs, --local-cases, or --fix " + ", ".join(
                f"{n}=VALUE" for n in free_law))
    points = [bulk_point(tables[n][0], wall_margin) for n in local]
    fit = fit_local_law(points, law, law_fixed)
    out: dict = {"law": law}
    for key in LAWS[law]:
        out[key] = fit["params"][key]
        out[f"{key}_err"] = fit["errors"][key]
    out.update({
        "method": METHOD,
        "fitted": fit["free"],
        "fixed": fixed,
        "not_fitted": [k for k in NOT_FITTED if k in fixed],
        "covariance": {"params": fit["free"], "matrix": fit["covariance"]},
        "chi2": fit["chi2"],
        "dof": fit["dof"],
        "wall_margin": wall_margin,
        "cases": list(tables),
        "local_cases": local,
        "nonlocal_cases": nonlocal_,
        "bins": {p.case: {"n": p.n_bins, "n_independent": p.n_eff, "range": list(p.range)}
                 for p in points},
        "points": [{k: v for k, v in asdict(p).items() if k != "operating_point"}
                   for p in points],
    })
    loaded = {name: read_field_table(path) for name, (path, _) in tables.items()}
    kinematic_fit, out["kinematic"] = kinematic_section(loaded, extras)
    if "A" in fixed:  # pinned: carried through, not fitted
        out["A"], out["A_err"], out["A_method"] = fixed["A"], 0.0, "fixed"
        out["A_note"] = "A fixed by --fix; not fitted"
    elif not nonlocal_:
        out["A_note"] = ("A not measured: every table is homogeneous plane_shear (no nonlocal "
                         "case); give tables of other geometries, --nonlocal-cases, "
                         "--fit-wall-fluidity bottom top, or --fix A")
        out["not_fitted"] = ["A"]
    else:
        measure_A(out, fit, tables, loaded, nonlocal_, kinematic_fit, method, inverse_free,
                  wall_fluidity, direct_options, inverse_options, kinematic_g, xi_csv)
    out["wall_layers"] = wall_layer_section(out, loaded, tables, inverse_options, extras)
    return out


def kinematic_section(loaded: dict, extras: bool) -> tuple[dict | None, dict]:
    """(the F(phi) fit or None, the ``kinematic`` output key): fit_kinematic over every table
    (those without dv skipped with a note) and, with ``extras``, each table's creep extent."""
    pairs = [loaded[name] for name in loaded]
    if not any("dv" in table.columns for table, _ in pairs):
        return None, {"available": False,
                      "note": "no table has a 'dv' column (velocity fluctuation): no "
                              "kinematic fluidity"}
    try:
        fit = fit_kinematic(pairs)
    except KinematicError as exc:
        return None, {"available": False, "note": f"kinematic fluidity not fitted: {exc}"}
    section = {"available": True, **{k: v for k, v in fit.items() if k != "points"}}
    if extras:
        section["points"] = fit["points"]
        extents = {}
        for name, (table, meta) in loaded.items():
            try:
                extents[name] = creep_extent(table, meta, fit)
            except KinematicError as exc:
                extents[name] = {"available": False, "note": str(exc)}
        section["creep_extent"] = extents
    return fit, section


def kinematic_extension(profile, table: pd.DataFrame, meta: dict, fit: dict
                        ) -> tuple[np.ndarray, str]:
    """Replace the measured g (and g_err) of ``profile`` by the kinematic fluidity
    g_kin = F(phi) delta_v / d on the bins where gamma_dot is not resolved but g_kin is
    (continuum.kinematic.kinematic_fluidity's mask); return the mask and a note."""
    g_kin, g_kin_err, mask = kinematic_fluidity(table, fit, meta)
    mask = np.asarray(mask, bool) & np.isfinite(g_kin_err) & (g_kin_err > 0)
    if mask.any():
        profile.values["g"] = np.where(mask, g_kin, profile.values["g"])
        profile.errors["g"] = np.where(mask, g_kin_err, profile.errors["g"])
    return mask, f"{int(mask.sum())} bins with the kinematic g"


def measure_A(out: dict, fit: dict, tables: dict, loaded: dict, nonlocal_: list[str],
              kinematic_fit: dict | None, method: str, inverse_free, wall_fluidity,
              direct_options: DirectOptions, inverse_options: InverseOptions,
              kinematic_g: bool, xi_csv) -> None:
    """A by the direct extraction and/or the inverse fit, written into ``out``."""
    try:
        profiles = [read_field_profile(tables[n][0]) for n in nonlocal_]
    except FieldTableError as exc:
        raise CalibrationError(str(exc)) from None
    params = fit["params"]
    param_cov = out["covariance"]
    results, refused = {}, {}
    if method in ("direct", "both"):
        direct_profiles = [copy.deepcopy(p) for p in profiles]
        masks, notes = [np.zeros(p.x.size, bool) for p in profiles], {}
        if not kinematic_g:
            notes["all"] = "kinematic g not used (kinematic_g False)"
        elif kinematic_fit is None or not kinematic_fit["determined"]:
            notes["all"] = ("kinematic g not used: F(phi) "
                            + ("not fitted" if kinematic_fit is None else "not determined ("
                               + "; ".join(kinematic_fit["notes"]) + ")"))
        else:
            for k, (name, prof) in enumerate(zip(nonlocal_, direct_profiles, strict=True)):
                table, meta = loaded[name]
                if "dv" not in table.columns:
                    notes[name] = "no column 'dv': measured g only"
                    continue
                try:
                    masks[k], notes[name] = kinematic_extension(prof, table, meta,
                                                                kinematic_fit)
                except KinematicError as exc:
                    notes[name] = f"kinematic g not used: {exc}"
        try:
            direct, xi_table = extract(direct_profiles, out["law"], params, param_cov,
                                       direct_options)
        except DirectExtractionError as exc:
            if method == "direct":
                raise CalibrationError(f"direct extraction: {exc}") from None
            refused["direct"] = f"direct extraction refused: {exc}"
        else:
            kin = np.concatenate(masks)
            used = xi_table["used"].to_numpy() == 1
            reason = xi_table["reason"].to_numpy(object)
            reason[kin & used] = KINEMATIC_REASON
            reason[kin & ~used] = [f"{r} ({KINEMATIC_REASON})" for r in reason[kin & ~used]]
            xi_table["reason"] = reason
            direct["A"]["kinematic_g"] = {"n_bins": int(kin.sum()),
                                          "n_points_used": int((kin & used).sum()),
                                          "notes": notes}
            out["A_direct"] = direct["A"]
            out["nu"] = direct["nu"]
            results["direct"] = direct["A"]
            if xi_csv is not None:
                Path(xi_csv).parent.mkdir(parents=True, exist_ok=True)
                xi_table.to_csv(xi_csv, index=False, float_format="%.8g")
            out["xi_csv"] = None if xi_csv is None else str(xi_csv)
    excluded: dict[str, str] = {}
    if method in ("inverse", "both"):
        # a table the inverse fit cannot use (unsteady window, too few bins) is left out with a
        # note, as the direct extraction masks its bins, instead of stopping the fit
        usable = []
        for prof in profiles:
            try:
                prepare_case(prof, inverse_options)
            except InverseFitError as exc:
                excluded[prof.name] = str(exc)
            else:
                usable.append(prof)
        try:
            if not usable:
                raise InverseFitError("no usable table (" + "; ".join(excluded.values()) + ")")
            inverse = fit_inverse(usable, out["law"], params, tuple(inverse_free),
                                  tuple(wall_fluidity), param_cov, inverse_options)
        except (InverseFitError, FieldTableError) as exc:
            if method == "inverse" or not results:
                detail = f"; {refused['direct']}" if refused else ""
                raise CalibrationError(f"inverse fit: {exc}{detail}") from None
            refused["inverse"] = f"inverse fit refused: {exc}"
        else:
            inverse["excluded"] = excluded
            if wall_fluidity and "covariance_from_local_law" in inverse:
                # the joint fit's wall fluidities: the law's part by re-fits (xi_inverse
                # .law_covariance_by_refits: the tangent can be far off there)
                print(f"calibrate: the held law's errors of the {len(inverse['free']) - 1} "
                      "wall fluidities by re-fits (two joint fits per law parameter) ...",
                      file=sys.stderr, flush=True)
                tangent = inverse["covariance_from_local_law"]
                try:
                    refits = law_covariance_by_refits(usable, out["law"], params, inverse,
                                                      tuple(inverse_free), tuple(wall_fluidity),
                                                      param_cov, inverse_options)
                except (InverseFitError, FieldTableError) as exc:
                    tangent["note"] = f"re-fits failed ({exc}): the tangent, unchecked"
                else:
                    if refits is not None:
                        inverse["covariance_from_local_law"] = refits | {
                            "matrix_tangent": tangent["matrix"]}
                        refit_law_part_of_A(inverse)
            out["A_inverse"] = inverse
            results["inverse"] = inverse
    if not results:
        raise CalibrationError(refused.get("direct", "A not measured"))
    # the inverse fit has no kernel bias, so it is preferred, unless its A sits at a bound of the
    # search (not determined by these tables) while the direct extraction gave a value
    chosen = "inverse" if "inverse" in results else "direct"
    inverse_at_bound = bool(results.get("inverse", {}).get("at_bound"))
    if chosen == "inverse" and inverse_at_bound and "direct" in results:
        chosen = "direct"
    out["A"] = results[chosen]["value"]
    out["A_err"] = results[chosen]["error"]
    out["A_interval_95"] = results[chosen]["interval_95"]
    out["A_method"] = chosen
    if inverse_at_bound and chosen == "direct":
        out["A_note"] = ("A measured by the direct method: the inverse fit's A is at a bound of "
                         "its search (not determined by these tables; A_inverse beside it)")
    else:
        out["A_note"] = (f"A measured by the {chosen} method"
                         + (" (the inverse fit compares kernel-smoothed solver profiles: no "
                            "kernel bias; the direct value is beside it)"
                            if len(results) == 2 else ""))
    if refused:
        out["A_refused"] = refused
    if len(results) == 2:
        diff = results["direct"]["value"] - results["inverse"]["value"]
        sigma = math.hypot(results["direct"]["error"], results["inverse"]["error"])
        out["A_comparison"] = {"direct": results["direct"]["value"],
                               "inverse": results["inverse"]["value"],
                               "difference": diff, "sigma": sigma,
                               "disagree": bool(abs(diff) > 2 * sigma)}
        if abs(diff) > 2 * sigma:
            out["A_comparison"]["note"] = (
                f"the methods disagree: direct - inverse = {diff:.3g} > 2 sigma = "
                f"{2 * sigma:.3g}")
    flags = list(out.get("A_inverse", {}).get("flags", []))
    for key in ("kernel_bias_flag", "kernel_correction_flag", "noise_bias_flag", "nu_flag"):
        if key in out.get("A_direct", {}):
            flags.append(out["A_direct"][key])
    if out.get("A_comparison", {}).get("disagree"):
        flags.append(out["A_comparison"]["note"])
    flags += list(refused.values())
    if excluded and "inverse" in results:
        flags.append(f"inverse fit without {', '.join(excluded)}: " + "; ".join(
            excluded.values()))
    out["A_flags"] = flags


def _variance(inverse: dict, section: str, key: str) -> float | None:
    """The variance of fitted parameter ``key`` in the inverse fit's covariance ``section``."""
    cov = inverse.get(section, {})
    names = cov.get("params", [])
    if key not in names:
        return None
    k = names.index(key)
    return max(float(np.asarray(cov["matrix"], float)[k, k]), 0.0)


def held_part_by_refits(inverse: dict, key: str) -> dict | None:
    """The held law's part of fitted parameter ``key`` as the re-fits read it
    (xi_inverse.law_covariance_by_refits, in ``covariance_from_local_law`` where calibrate
    took it so): ``variance`` (the symmetric reading; the wider side's where the two sides
    are not linear, held_linearity), ``linear``, the sides ``up`` / ``down`` and, where not
    linear, a ``note``. None where the covariance is the tangent's."""
    refits = inverse.get("covariance_from_local_law", {})
    if "linear" not in refits or key not in refits["params"]:
        return None
    k = refits["params"].index(key)
    up, down = refits["one_sided"]["up"][k], refits["one_sided"]["down"][k]
    variance, linear = _variance(inverse, "covariance_from_local_law", key), refits["linear"][k]
    part = {"variance": variance, "linear": linear, "up": up, "down": down}
    if not linear:
        part["variance"] = max(variance, up**2, down**2)
        part["note"] = (f"{key.split(':')[0]} is not linear in the held law over its 1 sigma: "
                        f"re-fits move it by {up:.2g} and {down:.2g} against +- "
                        f"{math.sqrt(variance):.2g}; {NOT_LINEAR_ADVICE}")
    return part


def refit_law_part_of_A(inverse: dict) -> None:
    """A fitted jointly with wall fluidities: its held law part from the re-fits, as the wall
    fluidities' (the tangent, kept as ``error_from_local_law_tangent``, shares the fit's
    near-null directions: wall-layer campaign 0.018 against the re-fits' 0.006); ``error``
    the statistical and that part in quadrature."""
    part = held_part_by_refits(inverse, "A")
    if part is None or not math.isfinite(inverse["error_statistical"]):
        return
    inverse["error_from_local_law_tangent"] = inverse["error_from_local_law"]
    inverse["error_from_local_law"] = math.sqrt(part["variance"])
    inverse["error_from_local_law_linear"] = part["linear"]
    inverse["error"], inverse["dof"], inverse["interval_95"] = error_with_known_part(
        inverse["value"], inverse["error_statistical"] ** 2, part["variance"],
        inverse["dof_statistical"])
    if "note" in part:
        inverse["flags"].append(part["note"])


def joint_wall_fluidity(inverse: dict, key: str) -> dict:
    """A wall fluidity fitted jointly with A (``--fit-wall-fluidity``): its value, statistical
    error (the joint fit's sandwich covariance) and the held law's part (the re-fits' reading
    where calibrate took them, held_part_by_refits; else the fit's total derivative in the
    law's parameters), in quadrature in ``error``. A's own error is already inside the joint
    covariance."""
    statistical = _variance(inverse, "covariance", key)
    law = _variance(inverse, "covariance_from_local_law", key)
    entry = {"value": inverse["fitted"][key],
             "error_statistical": None if statistical is None else math.sqrt(statistical),
             "error_from_held": None if law is None else math.sqrt(law)}
    part = held_part_by_refits(inverse, key)
    if part is not None:
        entry |= {"error_from_held_refit": max(part["up"], part["down"]),
                  "held_linear": part["linear"]}
        law = part["variance"]
        entry["error_from_held"] = math.sqrt(law)
        if "note" in part:
            entry["note"] = part["note"]
    entry["error"] = (None if statistical is None
                      else math.sqrt(statistical + (law or 0.0)))
    return entry


def wall_layer_section(out: dict, loaded: dict, tables: dict, inverse_options: InverseOptions,
                       extras: bool) -> dict:
    """``wall_layers``: per plane-shear table the cosh wall-layer fit and the wall slip
    (continuum.wall_layers.fit_wall_layer; with ``extras``), their scaling with I
    (rognon_scaling with the fitted mu_s), and the NGF reading: the wall fluidity g_w at
    both walls with the law and A held at the calibrated values
    (continuum.xi_inverse.fit_wall_fluidity), g_w / g_loc of the run's bulk against I."""
    plane = [n for n, (_, geo) in tables.items() if geo == "plane_shear"]
    section: dict = {"cases": {}, "wall_fluidity": {}}
    if not plane:
        section["note"] = "no plane_shear table: no wall layers"
        return section
    if extras:
        fits = {}
        for name in plane:
            table, meta = loaded[name]
            try:
                fits[name] = fit_wall_layer(table, meta)
            except WallLayerError as exc:
                section["cases"][name] = {"determined": False, "error": str(exc)}
            else:
                section["cases"][name] = fits[name]
        a_cal = out.get("A") if isinstance(out.get("A"), int | float) else None
        section["scaling"] = rognon_scaling(fits, mu_s=out["mu_s"],
                                            mu_s_err=out.get("mu_s_err", 0.0), A=a_cal,
                                            A_err=out.get("A_err") or 0.0)
    if "A" not in out:
        section["wall_fluidity_note"] = "A not measured or fixed: no wall fluidity g_w"
        return section
    law = out["law"]
    params = {k: out[k] for k in LAWS[law]} | {"A": out["A"]}
    law_obj = make_law(law, params)
    joint = out.get("A_inverse", {}).get("fitted", {})
    for name in plane:
        try:
            profile = read_field_profile(tables[name][0])
            boundaries = GEOMETRIES["plane_shear"].boundaries
            if all(f"g_w:{name}:{b}" in joint for b in boundaries):
                walls = {b: joint_wall_fluidity(out["A_inverse"], f"g_w:{name}:{b}")
                         for b in boundaries}
                source = ("joint inverse fit (--fit-wall-fluidity), the held law's errors "
                          "propagated")
            else:
                walls = fit_wall_fluidity(profile, law, params, boundaries, inverse_options,
                                          held_covariance(out))
                source = ("per-run inverse fit, law and A held at the calibrated values "
                          "(their errors propagated)")
        except (InverseFitError, FieldTableError) as exc:
            section["wall_fluidity"][name] = {"error": str(exc)}
            continue
        centre = 0.5 * (profile.walls[0] + profile.walls[1])
        bulk = (np.abs(profile.x - centre) <= (profile.walls[1] - profile.walls[0]) / 6.0)
        bulk &= profile.valid()
        if not bulk.any():
            section["wall_fluidity"][name] = {"error": "no valid bins (mu, p, g) in the central "
                                              "third of the gap: no bulk g_loc"}
            continue
        mu_b = float(np.mean(profile.values["mu"][bulk]))
        p_b = float(np.mean(profile.values["p"][bulk]))
        g_loc = float(local_fluidity(law_obj, np.array([mu_b]), np.array([p_b]), profile.d,
                                     profile.rho_s)[0])
        inertial = (float(np.nanmean(profile.values["gamma_dot"][bulk])) * profile.d
                    * math.sqrt(profile.rho_s / p_b) if "gamma_dot" in profile.values else None)
        entry = {"source": source, "I_bulk": inertial, "mu_bulk": mu_b, "p_bulk": p_b,
                 "g_loc_bulk": g_loc}
        for b in boundaries:
            w = walls[b]
            entry[b] = {"g_w": w["value"], "g_w_err": w["error"],
                        "g_w_err_statistical": w.get("error_statistical"),
                        "g_w_err_from_held": w.get("error_from_held"),
                        "g_w_err_kernel": w.get("error_kernel"),
                        "g_w_err_from_held_refit": w.get("error_from_held_refit"),
                        "g_w_held_excursion": w.get("held_excursion"),
                        "held_linear": w.get("held_linear"),
                        "ratio": w["value"] / g_loc if g_loc > 0 else None,
                        "ratio_err": (w["error"] / g_loc if g_loc > 0 and w["error"] is not None
                                      else None)}
            notes = [w["note"]] if w.get("note") else []
            if w.get("at_bound"):
                notes.insert(0, "g_w at a bound of its search: not determined")
            if notes:
                entry[b]["note"] = "; ".join(notes)
        if not g_loc > 0:
            entry["note"] = (f"bulk mu = {mu_b:.4g} <= mu_s: g_loc = 0, no ratio g_w/g_loc")
        section["wall_fluidity"][name] = entry
    section["wall_fluidity_method"] = (
        "g_w (fluidity_bc {value: g_w}) at bottom and top fitted to the run's v and log "
        "shear-rate profiles by the steady NGF solver with mu_s, b (mu_2, I_0) and A held at "
        "the calibrated values (unless --fit-wall-fluidity fitted them jointly with A); "
        "g_loc_bulk = g_loc(mu, p) of the bulk means (the central third of the gap), I_bulk "
        "the bulk mean of gamma_dot d sqrt(rho_s / p) there")
    return section


# ---------------------------------------------------------------------------------------------
# uncertainty: bootstrap of the field tables (their time blocks, or parametric)


def resample_table(table: pd.DataFrame, coordinate: str, width: float | None,
                   rng: np.random.Generator) -> pd.DataFrame:
    """One replicate of a field table: every column c with a ``c_err`` column gets
    c + c_err n(x), n unit-variance noise correlated between bins as exp(-dx^2 / (4 w^2)) (the
    Gaussian kernel's; independent bins without a width), independently per column. The error
    columns are kept."""
    new = table.copy()
    x = table[coordinate].to_numpy(float)
    for column in table.columns:
        err_col = f"{column}_err"
        if column == coordinate or err_col not in table.columns:
            continue
        err = table[err_col].to_numpy(float)
        if width and width > 0 and x.size > 1:
            noise = correlated_noise(x, width, rng)
        else:
            noise = rng.normal(0.0, 1.0, x.size)
        values = table[column].to_numpy(float)
        new[column] = np.where(np.isfinite(err), values + np.nan_to_num(err) * noise, values)
    return new


def _bootstrap_values(cal: dict) -> dict[str, float]:
    """The numbers whose spread the bootstrap measures, from one calibration mapping."""
    values = {k: cal[k] for k in LAWS[cal["law"]] if k in cal["fitted"]}
    if cal.get("A_method") not in (None, "fixed") and "A" in cal:
        values["A"] = cal["A"]
    for key, sub in (("A_direct", "value"), ("A_inverse", "value"), ("nu", "value")):
        if key in cal:
            values[key] = cal[key][sub]
    if cal.get("A_method") not in (None, "fixed"):
        for case, entry in cal.get("wall_layers", {}).get("wall_fluidity", {}).items():
            for boundary in GEOMETRIES["plane_shear"].boundaries:
                if isinstance(entry.get(boundary), dict):
                    values[f"g_w:{case}:{boundary}"] = entry[boundary]["g_w"]
    return {k: float(v) for k, v in values.items()}


def _reported_errors(cal: dict) -> dict[str, float]:
    errors = {k: cal[f"{k}_err"] for k in LAWS[cal["law"]] if k in cal["fitted"]}
    if "A_err" in cal:
        errors["A"] = cal["A_err"]
    for key in ("A_direct", "A_inverse", "nu"):
        if key in cal:
            errors[key] = cal[key]["error"]
    for case, entry in cal.get("wall_layers", {}).get("wall_fluidity", {}).items():
        for boundary in GEOMETRIES["plane_shear"].boundaries:
            if isinstance(entry.get(boundary), dict):
                errors[f"g_w:{case}:{boundary}"] = entry[boundary]["g_w_err"]
    return {k: float(v) for k, v in errors.items() if v is not None}


def _load_tables(paths: Sequence[str | Path]) -> list[dict]:
    """Each table for the bootstrap: path, table, meta, coordinate, kernel width (length
    units), time blocks (name -> (blocks, bins), or None)."""
    out = []
    for path in paths:
        path = Path(path)
        table, meta = read_field_table(path)
        case = table_case(meta, path.with_suffix(".json"))
        coord = GEOMETRIES[case["geometry"]].coordinate
        width = kernel_width(meta, float(case.get("material", {}).get("d", 1.0)))
        require_columns(table, [coord], path)
        try:
            blocks = read_block_values(path, meta, coord, table[coord].to_numpy(float))
        except FieldTableError as exc:
            raise CalibrationError(str(exc)) from None
        out.append({"path": path, "table": table, "meta": meta, "coord": coord,
                    "width": width, "blocks": blocks})
    return out


def resample_blocks(table: pd.DataFrame, blocks: dict[str, np.ndarray],
                    rng: np.random.Generator) -> pd.DataFrame:
    """One block-bootstrap replicate of a field table: nb of its nb time blocks drawn with
    replacement (the same draw for every field, so that the fields' correlations are kept),
    and every field f of ``blocks`` moved by the resampled blocks' mean less all blocks' mean,

        f* = f + sqrt(nb / (nb - 1)) (mean_{b in draw} f_b - mean_b f_b),

    so that the replicates' centre is the table's own value (its ratio-of-means fields and the
    trailing partial block included) and their variance the table's squared error
    (sd_b^2 (ddof 1) / nb: the bootstrap's own variance of a mean, sd_b^2 (ddof 0) / nb, times
    nb / (nb - 1)). Bins where a block value is not finite keep the table's value; the other
    columns (and the errors) are kept."""
    nb = next(iter(blocks.values())).shape[0]
    pick = rng.integers(0, nb, nb)
    factor = math.sqrt(nb / (nb - 1))
    new = table.copy()
    for name, values in blocks.items():
        if name not in table.columns:
            continue
        delta = factor * (values[pick].mean(axis=0) - values.mean(axis=0))
        new[name] = table[name].to_numpy(float) + np.where(np.isfinite(delta), delta, 0.0)
    return new


def bootstrap_errors(paths: Sequence[str | Path], reference: dict, replicates: int, seed: int,
                     settings: dict) -> dict:
    """The bootstrap of ``calibrate --bootstrap N``: :func:`block_bootstrap` where every table
    has its time blocks (coarse_graining.block_values, at least 2), else
    :func:`parametric_bootstrap` (``kind`` says which; ``kind_note`` names the tables without
    blocks)."""
    tables = _load_tables(paths)
    missing = [t["path"].parent.name + "/" + t["path"].name for t in tables
               if not t["blocks"]]
    if not missing:
        return block_bootstrap(tables, reference, replicates, seed, settings)
    out = parametric_bootstrap(tables, reference, replicates, seed, settings)
    out["kind_note"] = ("parametric: no time blocks (coarse_graining.block_values) in "
                        + ", ".join(missing))
    return out


def block_bootstrap(tables: list[dict], reference: dict, replicates: int, seed: int,
                    settings: dict) -> dict:
    """Standard deviations of mu_s, b (mu_2, I_0), A, A_direct, A_inverse, nu and the runs' g_w
    over ``replicates`` re-calibrations of tables rebuilt from resampled time blocks
    (:func:`resample_blocks`, each table's blocks drawn independently), beside the reported
    errors of ``reference``. Unlike the parametric bootstrap it assumes no noise model: the
    blocks (3 tau_int long, about independent) carry the real noise of the run, its
    correlation along the profile and between the fields included, so it tests the
    reported errors themselves (their block-jackknife covariance, continuum.xi_inverse), the
    linearisation and every step's non-linearity (masks, fitted drives). Its spread is
    itself uncertain: with nb blocks the bootstrap sees only nb draws per table (its variance
    good to about sqrt(2 / (nb - 1))), and by 1 / sqrt(2 N) for N replicates."""
    out = _bootstrap_loop(tables, reference, replicates, seed, settings,
                          lambda t, rng: resample_blocks(t["table"], t["blocks"], rng))
    out["kind"] = "block"
    out["method"] = ("block bootstrap: each table's time blocks resampled with replacement "
                     "(independently per table, the same draw for all its fields), its fields "
                     "moved by the resampled blocks' mean less the blocks' mean (times "
                     "sqrt(nb/(nb-1))); every fit repeated (calibration.block_bootstrap)")
    out["n_blocks"] = {t["meta"]["case"].get("name", str(t["path"])): int(
        next(iter(t["blocks"].values())).shape[0]) for t in tables}
    return out


def parametric_bootstrap(tables: list[dict], reference: dict, replicates: int,
                         seed: int, settings: dict) -> dict:
    """Standard deviations of mu_s, b (mu_2, I_0), A, A_direct, A_inverse, nu and the runs' g_w
    over ``replicates`` re-calibrations of resampled tables (:func:`resample_table`), beside the
    reported (linearised) errors of ``reference``; ``tables`` as :func:`_load_tables`.

    For tables without their time blocks: the parametric bootstrap draws each table again from
    the noise model that the linearised errors assume (each field's block error,
    kernel-correlated across bins, fields independent) and repeats every step: bulk means, the
    local-law fit, the masks of the direct extraction, lap g, both A fits, g_w. It therefore
    tests the linearisation, the n_eff treatment of the correlated bins, the propagation of the
    local law's errors into A and the selection of points by significance, not the noise model
    itself (the block bootstrap does: :func:`block_bootstrap`).
    """
    out = _bootstrap_loop(tables, reference, replicates, seed, settings,
                          lambda t, rng: resample_table(t["table"], t["coord"], t["width"], rng))
    out["kind"] = "parametric"
    out["method"] = ("parametric bootstrap: each table resampled from its error columns "
                     "with the kernel correlation exp(-dx^2/4w^2), fields independent; "
                     "every fit repeated (calibration.parametric_bootstrap)")
    return out


def _bootstrap_loop(tables: list[dict], reference: dict, replicates: int, seed: int,
                    settings: dict, resample) -> dict:
    """``replicates`` calibrations of the tables made by ``resample(table entry, rng)``, written
    to a temporary folder (their JSON without block_values: a replicate needs only the fitted
    numbers); the spread of every number beside its reported error. Replicates whose
    calibration is refused are counted (``n_failed``, first messages in ``failures``)."""
    rng = np.random.default_rng(seed)
    samples: dict[str, list[float]] = {}
    failures: list[str] = []
    with tempfile.TemporaryDirectory(prefix="calibrate-bootstrap-") as tmp:
        for k in range(replicates):
            rep_paths = []
            for i, entry in enumerate(tables):
                target = Path(tmp) / f"{i}" / entry["path"].name
                target.parent.mkdir(parents=True, exist_ok=True)
                resample(entry, rng).to_csv(target, index=False, float_format="%.10g")
                meta = dict(entry["meta"])
                if isinstance(meta.get("coarse_graining"), dict):
                    meta["coarse_graining"] = {k: v for k, v in meta["coarse_graining"].items()
                                               if k != "block_values"}
                target.with_suffix(".json").write_text(json.dumps(meta))
                rep_paths.append(target)
            try:
                replicate = calibrate_once(rep_paths, xi_csv=None, extras=False, **settings)
            except CalibrationError as exc:
                failures.append(f"replicate {k}: {exc}")
                continue
            for key, value in _bootstrap_values(replicate).items():
                samples.setdefault(key, []).append(value)
    reference_values = _bootstrap_values(reference)
    reported = _reported_errors(reference)
    out: dict = {"n_replicates": replicates, "n_failed": len(failures), "seed": seed,
                 "failures": failures[:3], "mean": {}, "reported": {}, "ratio": {},
                 "samples": {k: [float(v) for v in vals] for k, vals in samples.items()}}
    for key in reference_values:
        vals = np.array(samples.get(key, []), float)
        vals = vals[np.isfinite(vals)]
        if vals.size < 2:
            continue
        std = float(np.std(vals, ddof=1))
        out[key] = std
        out["mean"][key] = float(np.mean(vals))
        if key in reported:
            out["reported"][key] = reported[key]
            out["ratio"][key] = std / reported[key] if reported[key] > 0 else math.inf
    out["note"] = ("ratio = bootstrap std / reported error; within 0.6 .. 1.6 the linearised "
                   "interval holds (docs/calibration.md, Uncertainty)")
    out["disagree"] = sorted(k for k, r in out["ratio"].items() if not 0.6 <= r <= 1.6)
    return out


def write_calibration(calibration: dict, path: str | Path) -> None:
    """Write the calibration JSON (indented; its folder made if missing)."""
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(json.dumps(calibration, indent=2) + "\n")


# ---------------------------------------------------------------------------------------------
# command line: run_calibrate (its arguments: continuum.__main__)


def run_calibrate(args: argparse.Namespace) -> int:
    """``python -m continuum calibrate FIELDS.csv... --out calibration.json [...]``."""
    out = Path(args.out)
    calibration = calibrate(
        args.fields, law=args.law, fixed=parse_fix(args.fix, args.law),
        wall_margin=args.wall_margin, method=args.method, local_cases=args.local_cases,
        nonlocal_cases=args.nonlocal_cases, inverse_free=args.inverse_free,
        wall_fluidity=args.fit_wall_fluidity, xi_csv=out.with_name("xi.csv"),
        direct_options=DirectOptions(window=args.xi_window, wall_margin=args.xi_wall_margin,
                                     z=args.xi_significance,
                                     kernel_correction=not args.no_xi_kernel_correction,
                                     noise_replicas=args.xi_noise_replicas),
        inverse_options=InverseOptions(A_bounds=tuple(args.A_bounds),
                                       rate_floor=args.rate_floor, drive=args.inverse_drive,
                                       wall_margin=args.xi_wall_margin),
        kinematic_g=not args.no_kinematic_g, bootstrap=args.bootstrap,
        bootstrap_seed=args.bootstrap_seed)
    write_calibration(calibration, out)
    values = ", ".join(f"{k} = {calibration[k]:.5g} +- {calibration[k + '_err']:.2g}"
                       for k in LAWS[args.law] + NOT_FITTED if k in calibration)
    extra = ""
    if "A_direct" in calibration:
        extra += f"; direct A = {calibration['A_direct']['value']:.4g} +- " \
                 f"{calibration['A_direct']['error']:.2g}, nu = {calibration['nu']['value']:.3g}" \
                 f" +- {calibration['nu']['error']:.2g}"
    if "A_inverse" in calibration:
        extra += f"; inverse A = {calibration['A_inverse']['value']:.4g} +- " \
                 f"{calibration['A_inverse']['error']:.2g}"
    print(f"calibrate ({args.law}, {len(calibration['cases'])} runs, chi2/dof = "
          f"{calibration['chi2']:.3g}/{calibration['dof']}): {values}{extra} -> {args.out}")
    if "A_interval_95" in calibration:
        low, high = calibration["A_interval_95"]
        dof = calibration[f"A_{calibration['A_method']}"]["dof"]
        print(f"calibrate: A's 95 % interval {low:.3g} .. {high:.3g} (Student's t, "
              + ("known errors" if not math.isfinite(dof) else f"{dof:.3g} dof") + ")")
    for flag in calibration.get("A_flags", []):
        print(f"calibrate: flag: {flag}")
    for case, walls in calibration.get("wall_layers", {}).get("wall_fluidity", {}).items():
        for wall, entry in walls.items():
            if isinstance(entry, dict) and entry.get("held_linear") is False:
                print(f"calibrate: flag: g_w of {case} at the {wall} wall: {entry['note']}")
    if "bootstrap" in calibration:
        boot = calibration["bootstrap"]
        print(f"calibrate: {boot['kind']} bootstrap ({boot['n_replicates']} replicates, "
              f"{boot['n_failed']} "
              "failed) std / reported error: " + ", ".join(
                  f"{k} {boot[k]:.3g}/{boot['reported'][k]:.3g}" for k in boot["ratio"]))
    return 0
