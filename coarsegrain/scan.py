"""Width scan summary: interior means of the fields per kernel width, and where they stop
depending on the width (``python -m coarsegrain scan-width``, docs/coarsegrain.md).

Interior: the bins at least ``margin`` from both ends of the span, the same bins for every width
(margin = the widest kernel's support, at least 3 d). The mean of a column is the plain mean over
those bins; its error is the mean of the bins' ``_err`` (bins are correlated over the kernel
width, so errors are not divided by sqrt(bins): a conservative, fully correlated bound).
Plateau: the smallest width w_k with a wider one such that every wider width's mean differs from
w_k's by less than the two errors combined, sqrt(e_k^2 + e_j^2), for every summarised column.

Tables and the summary are mappings of columns (name -> 1D array; a DataFrame works too): the
summary is written by :func:`granular_case.io.write_table_csv` and printed by
:func:`summary_text`, byte for byte what pandas' ``to_csv`` and ``to_string`` would give, without
importing pandas.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

SUMMARY_COLUMNS = ("phi", "gamma_dot", "mu", "I")


def interior_mask(coord: np.ndarray, span: tuple[float, float], margin: float) -> np.ndarray:
    lo, hi = span
    return (coord >= lo + margin) & (coord <= hi - margin)


def width_summary(tables: list[Mapping], widths: list[float], coord: str,
                  span: tuple[float, float], margin: float,
                  columns=SUMMARY_COLUMNS) -> dict[str, np.ndarray]:
    """One row per width: ``width``, ``bins`` (interior bins), ``<col>``, ``<col>_err``, as
    columns (a column missing from a table: NaN in its row)."""
    rows = []
    for w, t in zip(widths, tables, strict=True):
        inside = interior_mask(np.asarray(t[coord], dtype=float), span, margin)
        bins = int(inside.sum())
        row = {"width": w, "bins": bins}
        for c in columns:
            if c in t:
                row[c] = float(np.nanmean(np.asarray(t[c])[inside])) if bins else math.nan
                has_err = f"{c}_err" in t and bins
                row[f"{c}_err"] = (float(np.nanmean(np.asarray(t[f"{c}_err"])[inside]))
                                   if has_err else math.nan)
        rows.append(row)
    names = dict.fromkeys(name for row in rows for name in row)  # in order of appearance
    return {name: np.asarray([row.get(name, math.nan) for row in rows]) for name in names}


def plateau_width(summary: Mapping, columns=SUMMARY_COLUMNS) -> tuple[float | None, dict]:
    """(smallest width beyond which the interior means change by less than their errors, or None
    if no width qualifies; the same per column)."""
    order = np.argsort(np.asarray(summary["width"], dtype=float), kind="stable")
    widths = np.asarray(summary["width"], dtype=float)[order]
    per = {}
    for c in columns:
        if c not in summary:
            continue
        m = np.asarray(summary[c], dtype=float)[order]
        e = np.nan_to_num(np.asarray(summary[f"{c}_err"], dtype=float)[order], nan=0.0)
        per[c] = None
        for k in range(len(widths) - 1):
            if np.all(np.abs(m[k + 1:] - m[k]) < np.hypot(e[k + 1:], e[k])):
                per[c] = float(widths[k])
                break
    if not per or any(v is None for v in per.values()):
        return None, per
    return max(per.values()), per


def summary_text(columns: Mapping, float_format: str) -> str:
    """The table as text, byte for byte ``DataFrame(columns).to_string(index=False,
    float_format=lambda x: float_format % x)``: per column, the header and the values (floats as
    ``float_format % x``, e.g. ``"%.4g"``, NaN as ``NaN``, others by ``str``) right-aligned on the
    width of the longest value or of the header plus one space, columns joined by one space
    (tests/test_coarsegrain_scan.py)."""
    cells = []
    for name, values in columns.items():
        values = np.asarray(values)
        if values.dtype.kind == "f":
            text = ["NaN" if x != x else float_format % x for x in values.tolist()]
        else:
            text = [str(x) for x in values.tolist()]
        width = max(len(str(name)) + 1, *map(len, text))
        cells.append([str(name).rjust(width)] + [t.rjust(width) for t in text])
    return "\n".join(" ".join(row) for row in zip(*cells, strict=True))


def x_averaged_table(coord: str, yc: np.ndarray,
                     x_averages: dict[str, tuple[np.ndarray, np.ndarray]]) -> dict[str, np.ndarray]:
    """A 2D grid's x-averaged profiles (:attr:`.grid2d.GridAccumulator.x_averages`) as a table
    like the 1D profiles': ``coord``, ``<field>``, ``<field>_err``."""
    cols = {coord: np.asarray(yc, float)}
    for name, (mean, err) in x_averages.items():
        cols[name], cols[f"{name}_err"] = mean, err
    return cols


def grid_summary_columns(axes: list[str], available) -> tuple[str, ...]:
    """Summary columns of a grid scan (the grid has no rate, mu or I): phi, the flow velocity,
    p and the shear stress s<flow><gradient>, those present."""
    fx, gy = axes
    return tuple(c for c in ("phi", f"v{fx}", "p", f"s{fx}{gy}") if c in set(available))
