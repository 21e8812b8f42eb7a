"""Width scan summary: interior means of the fields per kernel width, and where they stop
depending on the width (``python -m coarsegrain scan-width``, docs/coarsegrain.md).

Interior: the bins at least ``margin`` from both ends of the span, the same bins for every width
(margin = the widest kernel's support, at least 3 d). The mean of a column is the plain mean over
those bins; its error is the mean of the bins' ``_err`` (bins are correlated over the kernel
width, so errors are not divided by sqrt(bins): a conservative, fully correlated bound).
Plateau: the smallest width w_k with a wider one such that every wider width's mean differs from
w_k's by less than the two errors combined, sqrt(e_k^2 + e_j^2), for every summarised column.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

SUMMARY_COLUMNS = ("phi", "gamma_dot", "mu", "I")


def interior_mask(coord: np.ndarray, span: tuple[float, float], margin: float) -> np.ndarray:
    lo, hi = span
    return (coord >= lo + margin) & (coord <= hi - margin)


def width_summary(tables: list[pd.DataFrame], widths: list[float], coord: str,
                  span: tuple[float, float], margin: float,
                  columns=SUMMARY_COLUMNS) -> pd.DataFrame:
    """One row per width: ``width``, ``bins`` (interior bins), ``<col>``, ``<col>_err``."""
    rows = []
    for w, t in zip(widths, tables, strict=True):
        inner = t[interior_mask(t[coord].to_numpy(), span, margin)]
        row = {"width": w, "bins": len(inner)}
        for c in columns:
            if c in t:
                row[c] = float(np.nanmean(inner[c])) if len(inner) else math.nan
                err = inner[f"{c}_err"] if f"{c}_err" in t else pd.Series(dtype=float)
                row[f"{c}_err"] = float(np.nanmean(err)) if len(err) else math.nan
        rows.append(row)
    return pd.DataFrame(rows)


def plateau_width(summary: pd.DataFrame, columns=SUMMARY_COLUMNS) -> tuple[float | None, dict]:
    """(smallest width beyond which the interior means change by less than their errors, or None
    if no width qualifies; the same per column)."""
    s = summary.sort_values("width").reset_index(drop=True)
    widths = s["width"].to_numpy()
    per = {}
    for c in columns:
        if c not in s:
            continue
        m, e = s[c].to_numpy(), np.nan_to_num(s[f"{c}_err"].to_numpy(), nan=0.0)
        per[c] = None
        for k in range(len(s) - 1):
            if np.all(np.abs(m[k + 1:] - m[k]) < np.hypot(e[k + 1:], e[k])):
                per[c] = float(widths[k])
                break
    if not per or any(v is None for v in per.values()):
        return None, per
    return max(per.values()), per


def x_averaged_table(coord: str, yc: np.ndarray,
                     x_averages: dict[str, tuple[np.ndarray, np.ndarray]]) -> pd.DataFrame:
    """A 2D grid's x-averaged profiles (:attr:`.grid2d.GridAccumulator.x_averages`) as a table
    like the 1D profiles': ``coord``, ``<field>``, ``<field>_err``."""
    cols = {coord: np.asarray(yc, float)}
    for name, (mean, err) in x_averages.items():
        cols[name], cols[f"{name}_err"] = mean, err
    return pd.DataFrame(cols)


def grid_summary_columns(axes: list[str], available) -> tuple[str, ...]:
    """Summary columns of a grid scan (the grid has no rate, mu or I): phi, the flow velocity,
    p and the shear stress s<flow><gradient>, those present."""
    fx, gy = axes
    return tuple(c for c in ("phi", f"v{fx}", "p", f"s{fx}{gy}") if c in set(available))
