"""Compare continuum profiles with a DEM field table, and summarize many comparisons.

Each model profile is interpolated linearly (in the shared gradient coordinate) onto the DEM bins.
Coordinate-range rule: DEM bins outside the model's coordinate range are left out (never
extrapolated) and counted in ``n_outside``; a comparison needs at least 2 common bins. Rows with a
non-finite value of the compared field are left out too.

Metrics over the bins used (plain discrete norms; the DEM bins are uniform):

* ``v_rel_l2`` = ||v_model - v_dem||_2 / ||v_dem||_2, ``v_max_abs`` = max |v_model - v_dem|
  (velocity units of the tables)
* the same for ``gamma_dot`` (``gamma_dot_rel_l2``, ``gamma_dot_max_abs``; 1/time), or ``null``
  with a note when a table has no ``gamma_dot`` column;
* ``log_gamma_dot_rms``: the RMS over the *resolved* DEM bins of log10(gamma_dot_model /
  gamma_dot_dem), in decades. A bin is resolved where the DEM rate exceeds
  ``RESOLVED_ERRORS`` (2) times its standard error ``gamma_dot_err`` (all bins with a positive
  rate if the table has no error column). The model's rate is floored at the declared
  ``gamma_dot_floor`` = ``FLOOR_FRACTION`` (1e-3) times the largest resolved DEM rate before the
  log is taken, so that a plug (rate 0) where the DEM creeps counts as a miss of
  log10(gamma_dot_dem / floor) decades instead of being left out or infinite;
* ``creep_captured``: of the DEM's creeping bins (resolved, with mu_dem below the model's mu_s:
  flow where the local law has none), the fraction where the model's rate is within a factor
  ``CAPTURE_FACTOR`` (10) of the DEM's; ``creep_fraction`` = creeping bins / DEM bins (the part
  of the gap that creeps, the same for every model sharing mu_s), ``creep_bins``; null where the
  DEM table has no ``mu`` or the model's JSON no ``mu_s``.

The velocity of the DEM table is taken along the continuum's flow direction (vertical chute: the
table's v is v_y, gravity along -y, the continuum's v is along gravity: the sign is flipped;
``FLOW_SIGN``). ``dem`` of the result holds the run's wall slip from fields.json
``geometry_measured`` (``slip_low``, ``slip_high``, ``slip_fraction``, ``v_near_low``,
``v_near_high``; coarsegrain.measured): the continuum assumes no slip, so a model driven by the
wall speed (``drive: wall``) carries that slip as error; the profiles driven by the measured wall
stress or the near-wall velocities (``continuum solve --drive stress|near_wall``) are scored as
models of their own (e.g. ``local_stress``).
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from continuum.calibration import CalibrationError, read_field_table, table_case
from granular_case import io
from granular_case.case import GEOMETRIES

FIELDS = ("v", "gamma_dot")
RESOLVED_ERRORS = 2.0  # a DEM rate above this many standard errors is resolved
FLOOR_FRACTION = 1e-3  # model rates are floored at this fraction of the largest resolved rate
CAPTURE_FACTOR = 10.0  # a creeping bin is captured by a model within this factor of the DEM rate
FLOW_SIGN = {"vertical_chute": -1.0}  # DEM v along the continuum's flow direction
SLIP_KEYS = ("slip_low", "slip_high", "slip_fraction", "v_near_low", "v_near_high")
METRICS = ("v_rel_l2", "v_max_abs", "gamma_dot_rel_l2", "gamma_dot_max_abs",
           "log_gamma_dot_rms", "creep_captured")
COORDINATE_RULE = ("DEM bins outside a model's coordinate range are excluded (no extrapolation); "
                   "the model is linearly interpolated onto the remaining DEM bins")


class CompareError(ValueError):
    """Bad input to compare/summarize (file, key or value named in the message)."""


def _read(path: Path) -> tuple[pd.DataFrame, dict]:
    try:
        return read_field_table(path)
    except CalibrationError as exc:
        raise CompareError(str(exc)) from None


def field_errors(coord_dem: np.ndarray, dem: np.ndarray, coord_model: np.ndarray,
                 model: np.ndarray) -> dict:
    """Relative L2 and max abs error of ``model`` (on ``coord_model``) against ``dem``.

    Returns ``{"rel_l2", "max_abs", "n_bins", "n_outside"}``; ``rel_l2`` is None if the DEM
    field is zero on every bin used.
    """
    keep_model = np.isfinite(coord_model) & np.isfinite(model)
    coord_model, model = coord_model[keep_model], model[keep_model]
    order = np.argsort(coord_model)
    coord_model, model = coord_model[order], model[order]
    finite = np.isfinite(coord_dem) & np.isfinite(dem)
    if coord_model.size < 2 or np.any(np.diff(coord_model) <= 0):
        raise CompareError("model profile needs >= 2 rows with distinct, finite coordinates")
    inside = finite & (coord_dem >= coord_model[0]) & (coord_dem <= coord_model[-1])
    n_outside = int(np.sum(finite & ~inside))
    if inside.sum() < 2:
        raise CompareError(
            f"only {int(inside.sum())} DEM bins inside the model's coordinate range "
            f"[{coord_model[0]:g}, {coord_model[-1]:g}]; need at least 2")
    predicted = np.interp(coord_dem[inside], coord_model, model)
    diff = predicted - dem[inside]
    norm = float(np.linalg.norm(dem[inside]))
    return {
        "rel_l2": float(np.linalg.norm(diff)) / norm if norm > 0 else None,
        "max_abs": float(np.max(np.abs(diff))),
        "n_bins": int(inside.sum()),
        "n_outside": n_outside,
    }


def resolved_bins(rate: np.ndarray, rate_err: np.ndarray | None) -> np.ndarray:
    """DEM bins whose shear rate is resolved: > RESOLVED_ERRORS standard errors (and > 0)."""
    resolved = np.isfinite(rate) & (rate > 0)
    if rate_err is not None:
        resolved &= np.isfinite(rate_err) & (rate > RESOLVED_ERRORS * rate_err)
    return resolved


def rate_scores(coord_dem: np.ndarray, rate_dem: np.ndarray, rate_err: np.ndarray | None,
                mu_dem: np.ndarray | None, coord_model: np.ndarray, rate_model: np.ndarray,
                mu_s: float | None) -> dict:
    """``log_gamma_dot_rms`` and the creep scores of one model (module docstring)."""
    order = np.argsort(coord_model)
    coord_model, rate_model = coord_model[order], rate_model[order]
    inside = (coord_dem >= coord_model[0]) & (coord_dem <= coord_model[-1])
    resolved = resolved_bins(rate_dem, rate_err) & inside
    out: dict = {"log_gamma_dot_rms": None, "log_gamma_dot_bins": int(resolved.sum()),
                 "gamma_dot_floor": None, "creep_captured": None, "creep_fraction": None,
                 "creep_bins": None}
    if not resolved.any():
        return out
    floor = FLOOR_FRACTION * float(rate_dem[resolved].max())
    predicted = np.maximum(np.interp(coord_dem, coord_model, rate_model), floor)
    ratio = np.log10(predicted[resolved] / rate_dem[resolved])
    out["log_gamma_dot_rms"] = float(np.sqrt(np.mean(ratio**2)))
    out["gamma_dot_floor"] = floor
    if mu_dem is not None and mu_s is not None:
        creeping = resolved & np.isfinite(mu_dem) & (mu_dem < mu_s)
        out["creep_bins"] = int(creeping.sum())
        out["creep_fraction"] = float(creeping.sum() / max(int(np.isfinite(rate_dem).sum()), 1))
        if creeping.any():
            miss = np.abs(np.log10(predicted[creeping] / rate_dem[creeping]))
            out["creep_captured"] = float(np.mean(miss <= np.log10(CAPTURE_FACTOR)))
    return out


def _model_mu_s(model_path: Path) -> float | None:
    """mu_s of a continuum profile, from its JSON (``model.mu_s``), or None."""
    meta_path = model_path.with_suffix(".json")
    try:
        value = json.loads(meta_path.read_text()).get("model", {}).get("mu_s")
    except (OSError, json.JSONDecodeError, AttributeError):
        return None
    return float(value) if isinstance(value, int | float) else None


def compare(dem_path: str | Path, models: Mapping[str, str | Path]) -> dict:
    """Comparison mapping of each model profile (name -> CSV path) against the DEM table."""
    dem_path = Path(dem_path)
    if not models:
        raise CompareError("no --model NAME=PROFILE.csv given")
    table, meta = _read(dem_path)
    if not meta:
        raise CompareError(f"{dem_path.with_suffix('.json')}: missing (needed for the case)")
    try:
        case = table_case(meta, dem_path.with_suffix(".json"))
    except CalibrationError as exc:
        raise CompareError(str(exc)) from None
    coord = GEOMETRIES[case["geometry"]].coordinate
    for column in (coord, "v"):
        if column not in table.columns:
            raise CompareError(f"{dem_path}: missing column '{column}'")
    sign = FLOW_SIGN.get(case["geometry"], 1.0)
    if sign != 1.0:
        table = table.assign(v=sign * table["v"])
    measured = meta.get("geometry_measured") or {}
    result: dict = {"case": case["name"], "geometry": case["geometry"], "dem": str(dem_path),
                    "coordinate": coord, "coordinate_rule": COORDINATE_RULE,
                    "gamma_dot_rule": (f"resolved DEM bins: rate > {RESOLVED_ERRORS:g} standard "
                                       f"errors; model rates floored at {FLOOR_FRACTION:g} x the "
                                       "largest resolved DEM rate; creeping: resolved with mu < "
                                       f"mu_s, captured within a factor {CAPTURE_FACTOR:g}"),
                    "dem_summary": {key: measured.get(key) for key in SLIP_KEYS},
                    "models": {}}
    for name, model_path in models.items():
        model_path = Path(model_path)
        profile, _ = _read(model_path)
        for column in (coord, "v"):
            if column not in profile.columns:
                raise CompareError(f"{model_path}: missing column '{column}' (model '{name}')")
        entry: dict = {"file": str(model_path)}
        for field in FIELDS:
            if field not in table.columns or field not in profile.columns:
                where = dem_path if field not in table.columns else model_path
                entry.update({f"{field}_rel_l2": None, f"{field}_max_abs": None,
                              f"{field}_note": f"no '{field}' column in {where}"})
                continue
            try:
                errors = field_errors(table[coord].to_numpy(float), table[field].to_numpy(float),
                                      profile[coord].to_numpy(float),
                                      profile[field].to_numpy(float))
            except CompareError as exc:
                raise CompareError(f"{model_path} (model '{name}', {field}): {exc}") from None
            entry.update({f"{field}_{key}": value for key, value in errors.items()})
        if "gamma_dot" in table.columns and "gamma_dot" in profile.columns:
            err = table["gamma_dot_err"].to_numpy(float) if "gamma_dot_err" in table else None
            mu = table["mu"].to_numpy(float) if "mu" in table else None
            entry.update(rate_scores(table[coord].to_numpy(float),
                                     table["gamma_dot"].to_numpy(float), err, mu,
                                     profile[coord].to_numpy(float),
                                     profile["gamma_dot"].to_numpy(float),
                                     _model_mu_s(model_path)))
        result["models"][name] = entry
    return result


def parse_models(items: Sequence[str]) -> dict[str, str]:
    """``["local=a.csv", "nonlocal=b.csv"]`` -> ``{"local": "a.csv", "nonlocal": "b.csv"}``."""
    models: dict[str, str] = {}
    for item in items:
        name, sep, path = item.partition("=")
        if not sep or not name or not path:
            raise CompareError(f"--model {item!r}: expected NAME=PROFILE.csv")
        if name in models:
            raise CompareError(f"--model {item!r}: model '{name}' given twice")
        models[name] = path
    return models


def summarize(paths: Sequence[str | Path]) -> dict:
    """``{"cases": {case: {model: metrics}}, "models": [...], "mean": {model: {metric: mean}}}``."""
    cases: dict[str, dict] = {}
    sources: dict[str, str] = {}
    for path in paths:
        path = Path(path)
        try:
            comparison = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise CompareError(f"{path}: cannot read comparison ({exc})") from None
        for key in ("case", "models"):
            if not isinstance(comparison, dict) or key not in comparison:
                raise CompareError(f"{path}: missing key '{key}' (not a comparison.json)")
        name = comparison["case"]
        if name in cases:
            raise CompareError(f"{path}: case '{name}' already summarized from {sources[name]}")
        sources[name] = str(path)
        cases[name] = {model: {k: v for k, v in metrics.items() if k != "file"}
                       for model, metrics in comparison["models"].items()}
        if "dem" in cases[name]:
            raise CompareError(f"{path}: a model may not be named 'dem' (the DEM's own entry)")
        cases[name]["dem"] = dict(comparison.get("dem_summary") or {})
        cases[name]["dem"]["geometry"] = comparison.get("geometry")
    models = sorted({m for entry in cases.values() for m in entry if m != "dem"})
    mean: dict[str, dict] = {}
    for model in models:
        mean[model] = {}
        for metric in METRICS:
            values = [entry[model].get(metric) for entry in cases.values() if model in entry]
            values = [v for v in values if v is not None]
            mean[model][metric] = float(np.mean(values)) if values else None
    return {"cases": cases, "models": models, "mean": mean, "sources": sources}


def write_json(mapping: dict, path: str | Path) -> None:
    """Write a mapping as indented JSON (:func:`granular_case.io.write_json`: atomically; a
    non-finite float stays ``NaN``/``Infinity`` as before)."""
    io.write_json(path, mapping, nonfinite="keep")


# ---------------------------------------------------------------------------------------------
# command line: run_compare, run_summarize (their arguments: continuum.__main__)


def run_compare(args: argparse.Namespace) -> int:
    """``python -m continuum compare --dem fields.csv --model NAME=PROFILE.csv... --out X``."""
    result = compare(args.dem, parse_models(args.model))
    write_json(result, args.out)
    scores = ", ".join(f"{name}: v_rel_l2 = {entry['v_rel_l2']:.4g}"
                       if entry["v_rel_l2"] is not None else f"{name}: v_rel_l2 = n/a"
                       for name, entry in result["models"].items())
    print(f"compare {result['case']}: {scores} -> {args.out}")
    return 0


def run_summarize(args: argparse.Namespace) -> int:
    """``python -m continuum summarize comparison.json... --out summary.json``."""
    summary = summarize(args.comparisons)
    write_json(summary, args.out)
    print(f"summarize: {len(summary['cases'])} cases, models {', '.join(summary['models'])} "
          f"-> {args.out}")
    return 0
