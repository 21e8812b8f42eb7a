"""Figures of the campaign report (``snakemake --report``; rules in workflow/rules/figures.smk).

Each ``*_figure`` function draws arrays or tables that the stages computed (coarse-grained DEM
fields, continuum profiles, calibration.json, the wall-layer fits of continuum.wall_layers, a
DEM frame) onto a new :class:`matplotlib.figure.Figure` (no pyplot, no global state, any
backend) and returns it; the workflow's scripts read the files, call one of them and save the
figure. The few derived quantities a figure needs (which bins lie near a wall, where the DEM
resolves its shear rate) are small functions here, so that the scripts hold none.

Conventions: lengths in grain diameters d, rates in the tables' units; legends stand outside the
axes (``fig.legend(loc="outside ...")`` with the constrained layout), so they never cover data.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from matplotlib.collections import EllipseCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from continuum.compare import FLOOR_FRACTION, FLOW_SIGN, RESOLVED_ERRORS
from continuum.field_profiles import boundaries
from granular_case.case import GEOMETRIES

COORDINATES = {name: spec.coordinate for name, spec in GEOMETRIES.items()}
# the gradient coordinate drawn as it lies in space: across the page for r and x, up for y, z
HORIZONTAL = {"r", "x"}
DEM_STYLE = {"color": "k", "ms": 3.0}
MODEL_STYLES = {"local": {"color": "tab:blue", "ls": "--", "lw": 1.8, "zorder": 4,
                          "label": "local $\\mu(I)$"},
                "nonlocal": {"color": "tab:red", "ls": "-", "lw": 1.8, "zorder": 3,
                             "label": "nonlocal (NGF)"}}


def case_colors(names: Sequence[str]) -> dict[str, tuple]:
    """A distinct colour per case (tab10, else tab20)."""
    from matplotlib import colormaps

    cmap = colormaps["tab10" if len(names) <= 10 else "tab20"]
    return {name: cmap(i % cmap.N) for i, name in enumerate(names)}


# ---------------------------------------------------------------------------------------------
# bins


def near_boundary(q: np.ndarray, meta: Mapping, margin: float) -> np.ndarray:
    """Bins within ``margin`` (d) of a wall or of the free surface (boundaries)."""
    q = np.asarray(q, float)
    low, high, _ = boundaries(meta, q)
    return (q - low < margin) | (high - q < margin)


def resolved(rate: np.ndarray, rate_err: np.ndarray | None) -> np.ndarray:
    """Bins where the DEM resolves its shear rate: rate > RESOLVED_ERRORS standard errors
    (continuum.compare's rule)."""
    rate = np.asarray(rate, float)
    ok = np.isfinite(rate) & (rate > 0)
    if rate_err is not None:
        ok &= np.asarray(rate_err, float) * RESOLVED_ERRORS < rate
    return ok


def _column(table: pd.DataFrame, name: str) -> np.ndarray | None:
    return table[name].to_numpy(float) if name in table.columns else None


# ---------------------------------------------------------------------------------------------
# mu(I) loci


@dataclass
class Locus:
    """One case's bins in the (I, mu) plane, in coordinate order."""

    case: str
    inertial: np.ndarray
    mu: np.ndarray
    near_wall: np.ndarray  # bool per bin
    rate_resolved: np.ndarray  # bool per bin
    geometry: str = ""


def locus_of_table(table: pd.DataFrame, meta: Mapping, margin: float) -> Locus:
    """The (I, mu) locus of one field table; near-wall: within ``margin`` d of a boundary."""
    case = meta.get("case") or {}
    coord = COORDINATES[case["geometry"]]
    q = table[coord].to_numpy(float)
    return Locus(case.get("name", "?"), table["I"].to_numpy(float), table["mu"].to_numpy(float),
                 near_boundary(q, meta, margin),
                 resolved(table["gamma_dot"].to_numpy(float), _column(table, "gamma_dot_err")),
                 case["geometry"])


def mu_I_figure(loci: Sequence[Locus], law_curve: tuple[np.ndarray, np.ndarray] | None,
                mu_s: float | None, points: Sequence[Mapping] = (), margin: float = 0.0,
                law_label: str = "local law") -> Figure:
    """mu against I (log axis) of every case's bins, each case a locus of its colour: filled
    circles for bulk bins, open triangles for bins within ``margin`` d of a wall or free
    surface, faint where the DEM does not resolve the shear rate; the fitted local law
    (``law_curve`` = (I, mu)), mu_s, and the calibration's bulk means (``points`` of
    calibration.json, with errors) as squares. Bins with I <= 0 cannot be drawn on the log axis
    (counted in the title)."""
    fig = Figure(figsize=(9.0, 5.2), layout="constrained")
    ax = fig.add_subplot()
    colors = case_colors([locus.case for locus in loci])
    hidden = 0
    positive = []
    for locus in loci:
        color = colors[locus.case]
        ok = np.isfinite(locus.inertial) & np.isfinite(locus.mu) & (locus.inertial > 0)
        hidden += int(np.sum(np.isfinite(locus.mu) & ~ok))
        positive.append(locus.inertial[ok])
        ax.plot(locus.inertial[ok], locus.mu[ok], "-", color=color, lw=0.6, alpha=0.6, zorder=1)
        for near, marker in ((False, "o"), (True, "^")):
            for res, alpha in ((True, 0.9), (False, 0.3)):
                sel = ok & (locus.near_wall == near) & (locus.rate_resolved == res)
                if not sel.any():
                    continue
                ax.plot(locus.inertial[sel], locus.mu[sel], marker, ms=4.0 if near else 3.5,
                        color=color, mfc="none" if near else color, mew=0.9, alpha=alpha,
                        ls="none", zorder=2)
    for point in points:
        ax.errorbar(point["I"], point["mu"], xerr=point.get("I_err"), yerr=point.get("mu_err"),
                    fmt="s", ms=7, mfc="none", mec="k", mew=1.3, ecolor="k", capsize=2,
                    zorder=5)
    if law_curve is not None:
        ax.plot(*law_curve, "k-", lw=1.6, zorder=4)
    if mu_s is not None:
        ax.axhline(mu_s, color="0.4", ls=":", lw=1.2, zorder=0)
    values = np.concatenate(positive) if positive else np.array([])
    if values.size:
        ax.set_xlim(float(np.nanmin(values)) / 1.5, float(np.nanmax(values)) * 1.5)
    ax.set_xscale("log")
    ax.set_xlabel("inertial number $I = \\dot\\gamma d \\sqrt{\\rho_s / p}$")
    ax.set_ylabel("friction coefficient $\\mu = \\tau / p$")
    ax.grid(alpha=0.3, which="both", lw=0.4)
    handles = [Line2D([], [], color=colors[locus.case], marker="o", lw=0.6,
                      label=f"{locus.case} ({locus.geometry})") for locus in loci]
    handles += [
        Line2D([], [], color="0.3", marker="o", ls="none", label="bulk bin"),
        Line2D([], [], color="0.3", marker="^", mfc="none", ls="none",
               label=f"bin within {margin:g} d of a wall\nor the free surface"),
        Line2D([], [], color="0.3", marker="o", ls="none", alpha=0.3,
               label=f"$\\dot\\gamma$ not resolved (< {RESOLVED_ERRORS:g}σ)"),
    ]
    if points:
        handles.append(Line2D([], [], color="k", marker="s", mfc="none", ls="none",
                              label="calibration: bulk mean of a run"))
    if law_curve is not None:
        handles.append(Line2D([], [], color="k", lw=1.6, label=law_label))
    if mu_s is not None:
        handles.append(Line2D([], [], color="0.4", ls=":", label=f"$\\mu_s$ = {mu_s:.3f}"))
    fig.legend(handles=handles, loc="outside right upper", fontsize=7.5, frameon=False)
    if hidden:
        ax.set_title(f"{hidden} bins with I <= 0 not drawn (log axis)", fontsize=8)
    return fig


# ---------------------------------------------------------------------------------------------
# profiles


@dataclass
class ProfileLine:
    """One continuum profile: its name (local, nonlocal, ...) and table (coordinate, v,
    gamma_dot, mu)."""

    name: str
    table: pd.DataFrame
    style: dict = field(default_factory=dict)


def _along(ax, horizontal: bool, coord: np.ndarray, value: np.ndarray, *args, **kwargs):
    """Plot value against the coordinate, the coordinate across or up the page."""
    if horizontal:
        return ax.plot(coord, value, *args, **kwargs)
    return ax.plot(value, coord, *args, **kwargs)


def _along_err(ax, horizontal: bool, coord, value, err, **kwargs):
    if horizontal:
        return ax.errorbar(coord, value, yerr=err, **kwargs)
    return ax.errorbar(value, coord, xerr=err, **kwargs)


def _shade(ax, horizontal: bool, coord: np.ndarray, mask: np.ndarray, **kwargs) -> bool:
    """Shade the coordinate intervals where mask holds (half a bin either side)."""
    if not mask.any() or coord.size < 2:
        return False
    half = 0.5 * float(np.median(np.diff(coord)))
    span = ax.axvspan if horizontal else ax.axhspan
    start = None
    for i, on in enumerate(np.append(mask, False)):
        if on and start is None:
            start = i
        elif not on and start is not None:
            span(coord[start] - half, coord[i - 1] + half, lw=0, **kwargs)
            start = None
    return True


def profiles_figure(dem: pd.DataFrame, geometry: str, models: Sequence[ProfileLine],
                    mu_s: float | None, title: str = "") -> Figure:
    """DEM profiles (points with standard errors) against continuum profiles (lines) across the
    flow: v, the shear rate on a log axis (so that creep shows; DEM bins whose rate is not
    resolved are open, the model rates are drawn down to the comparison's floor, 1e-3 of the
    largest resolved DEM rate, where a plug sits), and mu with mu_s. The gradient coordinate of
    the geometry (y, r, x, z) lies as in space: up for y and z, across for r and x. Grey bands:
    bins where the DEM's mu is below mu_s (flow there is nonlocal creep)."""
    coord = COORDINATES[geometry]
    horizontal = coord in HORIZONTAL
    sign = FLOW_SIGN.get(geometry, 1.0)
    q = dem[coord].to_numpy(float)
    if horizontal:
        fig = Figure(figsize=(7.5, 8.0), layout="constrained")
        axes = fig.subplots(3, 1, sharex=True)
    else:
        fig = Figure(figsize=(11.0, 4.6), layout="constrained")
        axes = fig.subplots(1, 3, sharey=True)
    rate = dem["gamma_dot"].to_numpy(float)
    rate_err = _column(dem, "gamma_dot_err")
    ok_rate = resolved(rate, rate_err)
    floor = FLOOR_FRACTION * float(rate[ok_rate].max()) if ok_rate.any() else None
    mu_dem = _column(dem, "mu")
    creeping = (mu_dem < mu_s) & np.isfinite(mu_dem) if (mu_dem is not None
                                                         and mu_s is not None) else None
    for ax, column, label in zip(axes, ("v", "gamma_dot", "mu"),
                                 ("flow velocity $v$", "shear rate $\\dot\\gamma$",
                                  "$\\mu = \\tau/p$"), strict=True):
        if creeping is not None:
            _shade(ax, horizontal, q, creeping, color="0.85", zorder=0)
        value = _column(dem, column)
        err = _column(dem, f"{column}_err")
        if value is None:
            continue
        if column == "v":
            value = sign * value
        if column == "gamma_dot":
            lower = None if err is None else np.minimum(err, 0.999 * np.maximum(value, 0))
            shown = ok_rate
            _along_err(ax, horizontal, q[shown], value[shown],
                       None if err is None else np.vstack([lower[shown], err[shown]]),
                       fmt="o", ms=3.0, color="k", ecolor="0.6", elinewidth=0.7, zorder=2)
            faint = ~ok_rate & (value > 0)
            _along(ax, horizontal, q[faint], value[faint], "o", ms=3.0, mfc="none", color="k",
                   alpha=0.6, zorder=2)
        else:
            _along_err(ax, horizontal, q, value, err, fmt="o", ms=3.0, color="k", ecolor="0.6",
                       elinewidth=0.7, zorder=2)
        for line in models:
            table = line.table
            if column not in table.columns or coord not in table.columns:
                continue
            y = table[column].to_numpy(float)
            if column == "gamma_dot" and floor is not None:
                y = np.maximum(y, floor)
            style = {**MODEL_STYLES.get(line.name, {"color": "tab:green", "lw": 1.2}),
                     **line.style}
            style.pop("label", None)
            _along(ax, horizontal, table[coord].to_numpy(float), y, **style)
        if column == "gamma_dot":
            (ax.set_yscale if horizontal else ax.set_xscale)("log")
            if floor is not None:
                (ax.axhline if horizontal else ax.axvline)(floor, color="0.5", ls=":", lw=1)
                low = min(floor, float(np.nanmin(np.where(value > 0, value, np.inf)))) / 2
                (ax.set_ylim if horizontal else ax.set_xlim)(low, None)
        if column == "mu" and mu_s is not None:
            (ax.axhline if horizontal else ax.axvline)(mu_s, color="0.4", ls="-.", lw=1)
        (ax.set_ylabel if horizontal else ax.set_xlabel)(label)
        ax.grid(alpha=0.3, lw=0.4)
    (axes[-1].set_xlabel if horizontal else axes[0].set_ylabel)(f"${coord}$ / d")
    handles = [Line2D([], [], color="k", marker="o", ls="none", ms=3,
                      label="DEM (coarse-grained, ± standard error)"),
               Line2D([], [], color="k", marker="o", mfc="none", ls="none", ms=3,
                      label=f"DEM $\\dot\\gamma$ not resolved (< {RESOLVED_ERRORS:g}σ)")]
    for line in models:
        style = {**MODEL_STYLES.get(line.name, {"color": "tab:green"}), **line.style}
        handles.append(Line2D([], [], color=style.get("color"), ls=style.get("ls", "-"),
                              lw=style.get("lw", 1.2), label=style.get("label", line.name)))
    if floor is not None:
        handles.append(Line2D([], [], color="0.5", ls=":",
                              label=f"rate floor {floor:.2g} (a plug is drawn here)"))
    if mu_s is not None:
        handles.append(Line2D([], [], color="0.4", ls="-.", label=f"$\\mu_s$ = {mu_s:.3f}"))
    if creeping is not None and creeping.any():
        from matplotlib.patches import Patch

        handles.append(Patch(color="0.85", label="DEM $\\mu < \\mu_s$ (no flow in the local law)"))
    fig.legend(handles=handles, loc="outside lower center", ncols=3 if horizontal else 4,
               fontsize=7.5, frameon=False)
    if title:
        fig.suptitle(title, fontsize=9)
    return fig


# ---------------------------------------------------------------------------------------------
# xi collapse


def xi_figure(xi: pd.DataFrame, mu_s: float, d: float = 1.0,
              amplitudes: Sequence[tuple[str, float, float | None]] = (),
              scan: Mapping | Sequence | None = None, chosen: float | None = None) -> Figure:
    """xi/d against |mu - mu_s| (log-log) of every point of xi.csv (columns case, mu, xi,
    xi_err, used, reason), each case its colour: used points filled with errors, masked ones
    open and faint; lines xi = A d / sqrt|mu - mu_s| for each (label, A, A_err) of
    ``amplitudes`` with a band of +-A_err. With the inverse fit's ``scan`` ({A: [...],
    objective: [...]} or [(A, objective), ...]) a second panel shows the objective against A
    (``chosen`` marked)."""
    fig = Figure(figsize=(10.0 if scan else 7.5, 4.8), layout="constrained")
    axes = fig.subplots(1, 2 if scan else 1, squeeze=False)[0]
    ax = axes[0]
    names = list(dict.fromkeys(xi["case"].astype(str)))
    colors = case_colors(names)
    excess = np.abs(xi["mu"].to_numpy(float) - mu_s)
    xi_d = xi["xi"].to_numpy(float) / d
    err = xi["xi_err"].to_numpy(float) / d if "xi_err" in xi.columns else None
    used = xi["used"].astype(bool).to_numpy() if "used" in xi.columns else np.ones(len(xi), bool)
    finite = np.isfinite(excess) & np.isfinite(xi_d) & (excess > 0) & (xi_d > 0)
    for name in names:
        mine = (xi["case"].astype(str) == name).to_numpy() & finite
        sel = mine & used
        if sel.any():
            lower = None if err is None else np.minimum(err[sel], 0.999 * xi_d[sel])
            ax.errorbar(excess[sel], xi_d[sel],
                        yerr=None if err is None else np.vstack([lower, err[sel]]), fmt="o",
                        ms=4, color=colors[name], elinewidth=0.7, alpha=0.9, zorder=3)
        sel = mine & ~used
        ax.plot(excess[sel], xi_d[sel], "o", ms=3, mfc="none", color=colors[name], alpha=0.35,
                zorder=2)
    shown = excess[finite]
    if shown.size:
        x = np.geomspace(shown.min() / 1.5, shown.max() * 1.5, 100)
    else:
        x = np.geomspace(1e-3, 1.0, 100)
    line_colors = ("k", "tab:purple", "0.55", "tab:olive")
    handles = [Line2D([], [], color=colors[n], marker="o", ls="none", label=n) for n in names]
    handles.append(Line2D([], [], color="0.4", marker="o", mfc="none", ls="none", alpha=0.5,
                          label="masked point (xi.csv reason)"))
    for (label, amp, amp_err), color in zip(amplitudes, line_colors, strict=False):
        ax.plot(x, amp / np.sqrt(x), "-", color=color, lw=1.5, zorder=4)
        if amp_err:
            ax.fill_between(x, (amp - amp_err) / np.sqrt(x), (amp + amp_err) / np.sqrt(x),
                            color=color, alpha=0.15, lw=0, zorder=1)
        text = f"{label}: A = {amp:.3f}" + (f" ± {amp_err:.3f}" if amp_err else "")
        handles.append(Line2D([], [], color=color, lw=1.5, label=text))
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("$|\\mu - \\mu_s|$")
    ax.set_ylabel("cooperativity length $\\xi / d$")
    ax.grid(alpha=0.3, which="both", lw=0.4)
    n_used = int((used & finite).sum())
    ax.set_title(f"{n_used} used points of {len(xi)} ({len(names)} cases); "
                 f"$\\xi = A d / \\sqrt{{|\\mu - \\mu_s|}}$, $\\mu_s$ = {mu_s:.3f}", fontsize=8)
    if scan:
        ax2 = axes[1]
        if isinstance(scan, Mapping):
            grid, objective = np.asarray(scan.get("A", []), float), np.asarray(
                scan.get("objective", []), float)
        else:
            rows = [(s["A"], s["objective"]) if isinstance(s, Mapping) else tuple(s)[:2]
                    for s in scan]
            grid, objective = (np.asarray(v, float) for v in zip(*rows, strict=True))
        ax2.plot(grid, objective, "o-", color="0.3", ms=3)
        if chosen is not None:
            ax2.axvline(chosen, color="k", ls="--", lw=1)
        ax2.set_xscale("log")
        ax2.set_yscale("log" if np.all(objective > 0) else "linear")
        ax2.set_xlabel("A")
        ax2.set_ylabel("inverse fit objective $\\Phi(A)$")
        ax2.grid(alpha=0.3, which="both", lw=0.4)
        handles.append(Line2D([], [], color="0.3", marker="o", ms=3, label="inverse fit: Φ(A)"))
    fig.legend(handles=handles, loc="outside right upper", fontsize=7.5, frameon=False)
    return fig


def message_figure(title: str, message: str) -> Figure:
    """A figure that only says something (e.g. that there is no xi data, and why)."""
    fig = Figure(figsize=(7.0, 2.6), layout="constrained")
    ax = fig.add_subplot()
    ax.set_axis_off()
    ax.text(0.5, 0.62, title, ha="center", va="center", fontsize=12, weight="bold",
            transform=ax.transAxes)
    ax.text(0.5, 0.35, message, ha="center", va="center", fontsize=9, wrap=True,
            transform=ax.transAxes)
    return fig


# ---------------------------------------------------------------------------------------------
# wall layers


@dataclass
class WallLayerPanel:
    """One plane-shear case: its table, and the fit of continuum.wall_layers.fit_wall_layer (or
    why there is none) with the kernel the fit went through."""

    case: str
    table: pd.DataFrame
    fit: Mapping | None
    kernel: object = None
    error: str = ""


def wall_layer_profiles_figure(panels: Sequence[WallLayerPanel]) -> Figure:
    """gamma_dot(y) of each plane-shear case (points, standard errors) with the fitted wall-layer
    profile through the kernel (line, over the fitted bins; grey: the left-out margins) and the
    fitted bulk rate (dotted)."""
    from continuum.wall_layers import wall_layer_profile

    n = max(len(panels), 1)
    ncols = min(3, n)
    nrows = math.ceil(n / ncols)
    fig = Figure(figsize=(3.6 * ncols + 1.0, 3.4 * nrows + 0.6), layout="constrained")
    axes = np.atleast_1d(fig.subplots(nrows, ncols, squeeze=False).ravel())
    for ax in axes[len(panels):]:
        ax.set_axis_off()
    for ax, panel in zip(axes, panels, strict=False):
        y = panel.table["y"].to_numpy(float)
        rate = panel.table["gamma_dot"].to_numpy(float)
        err = _column(panel.table, "gamma_dot_err")
        ax.errorbar(rate, y, xerr=err, fmt="o", ms=2.5, color="k", ecolor="0.6",
                    elinewidth=0.7, zorder=2)
        fit = panel.fit
        if fit is not None:
            lo, hi = fit["range"]
            ax.axhspan(y.min() - 1, lo, color="0.9", lw=0, zorder=0)
            ax.axhspan(hi, y.max() + 1, color="0.9", lw=0, zorder=0)
            yy = np.linspace(lo, hi, 200)
            model = wall_layer_profile(yy, fit["gamma_dot_b"],
                                       fit.get("ratio_low", fit["ratio"]),
                                       fit.get("ell_low", fit["ell"]), fit["H"], panel.kernel,
                                       ratio_high=fit.get("ratio_high"),
                                       ell_high=fit.get("ell_high"))
            ax.plot(model, yy, "-", color="tab:red", lw=1.6, zorder=3)
            ax.axvline(fit["gamma_dot_b"], color="tab:red", ls=":", lw=1, zorder=1)
            verdict = "" if fit.get("determined") else " (not determined)"
            walls = (f"{fit['ratio_low']:.3g} ± {fit['ratio_low_err']:.2g} (low), "
                     f"{fit['ratio_high']:.3g} ± {fit['ratio_high_err']:.2g} (high)"
                     if "ratio_low" in fit else f"{fit['ratio']:.3g} ± {fit['ratio_err']:.2g}")
            ax.set_title(f"{panel.case}{verdict}\nℓ = {fit['ell']:.2g} ± {fit['ell_err']:.2g} d, "
                         f"$\\dot\\gamma_w/\\dot\\gamma_b$ = {walls}", fontsize=8)
            ax.set_ylim(y.min() - 0.2, y.max() + 0.2)
        else:
            ax.set_title(f"{panel.case}: no fit", fontsize=8)
            ax.text(0.5, 0.5, panel.error, ha="center", va="center", fontsize=7, wrap=True,
                    transform=ax.transAxes)
        ax.set_xlabel("shear rate $\\dot\\gamma$")
        ax.set_ylabel("$y$ / d")
        ax.grid(alpha=0.3, lw=0.4)
    handles = [Line2D([], [], color="k", marker="o", ls="none", ms=3, label="DEM γ̇ ± s.e."),
               Line2D([], [], color="tab:red", lw=1.6,
                      label="wall-layer fit (through the kernel)"),
               Line2D([], [], color="tab:red", ls=":", label="fitted bulk rate γ̇_b")]
    from matplotlib.patches import Patch

    handles.append(Patch(color="0.9", label="wall margin (left out of the fit)"))
    fig.legend(handles=handles, loc="outside lower center", ncols=4, fontsize=7.5,
               frameon=False)
    return fig


def _bulk_I(fit: Mapping) -> tuple[float | None, float | None]:
    """The bulk inertial number of a wall-layer fit: I_bulk (fitted bulk rate) when the layer is
    determined, else the model-free I_centre."""
    keys = [("I_bulk", "I_bulk_err"), ("I_centre", "I_centre_err")]
    if not fit.get("determined"):
        keys.reverse()
    for key, err in keys:
        value = fit.get(key)
        if isinstance(value, int | float) and math.isfinite(value) and value > 0:
            return float(value), fit.get(err)
    return None, None


def wall_layer_scaling_figure(fits: Sequence[Mapping], scaling: Mapping | None = None,
                              ngf: tuple[float, float] | None = None) -> Figure:
    """ℓ/d, γ̇_w/γ̇_b and the wall slip of each plane-shear fit (continuum.wall_layers) against
    the bulk I: filled where the layer is determined, open where not; the power laws of
    ``scaling`` (rognon_scaling) if fitted, and NGF's ℓ = ξ = A d / sqrt(b I) for ``ngf`` =
    (A, b)."""
    fig = Figure(figsize=(11.0, 3.8), layout="constrained")
    axes = fig.subplots(1, 3)
    colors = case_colors([f.get("case") or "?" for f in fits])
    inertial = []
    for fit in fits:
        name = fit.get("case") or "?"
        i_b, i_err = _bulk_I(fit)
        if i_b is None:
            continue
        inertial.append(i_b)
        style = {"color": colors[name], "ms": 5, "capsize": 2, "elinewidth": 0.8}
        determined = bool(fit.get("determined"))
        if not determined:
            style["mfc"] = "none"
        # an undetermined layer's errors exceed its values: the point alone, open
        axes[0].errorbar(i_b, fit["ell"], xerr=i_err,
                         yerr=fit.get("ell_err") if determined else None, fmt="o", **style)
        if fit["ratio"] > 0:
            axes[1].errorbar(i_b, fit["ratio"], xerr=i_err,
                             yerr=fit.get("ratio_err") if determined else None, fmt="o",
                             **style)
        slip = fit.get("slip") or {}
        for wall, marker in (("low", "v"), ("high", "^")):
            entry = slip.get(wall) or {}
            if "slip_fraction" in entry:
                axes[2].errorbar(i_b, entry["slip_fraction"], xerr=i_err,
                                 yerr=entry.get("slip_fraction_err"), fmt=marker,
                                 **{**style, "mfc": colors[name]})
        if "total_slip_fraction" in slip:
            axes[2].errorbar(i_b, slip["total_slip_fraction"], xerr=i_err,
                             yerr=slip.get("total_slip_fraction_err"), fmt="s",
                             **{**style, "mfc": "none"})
    if inertial:
        x = np.geomspace(min(inertial) / 1.5, max(inertial) * 1.5, 50)
        law = (scaling or {}).get("ell_law")
        if law:
            axes[0].plot(x, law["c"] * x ** (-law["alpha"]), "k--", lw=1)
        ratio_law = (scaling or {}).get("ratio_law")
        if ratio_law:
            axes[1].plot(x, 1 + ratio_law["c"] * x ** (-ratio_law["alpha"]), "k--", lw=1)
        if ngf is not None:
            axes[0].plot(x, ngf[0] / np.sqrt(ngf[1] * x), "-", color="tab:red", lw=1.2)
    from matplotlib.ticker import NullFormatter

    for k, (ax, label) in enumerate(zip(axes, ("wall-layer length ℓ / d",
                                               "$\\dot\\gamma_w / \\dot\\gamma_b$",
                                               "slip velocity / wall speed"), strict=True)):
        ax.set_xscale("log")
        ax.xaxis.set_minor_formatter(NullFormatter())
        if k == 1:
            ax.set_yscale("log")
            ax.yaxis.set_minor_formatter(NullFormatter())
        ax.set_xlabel("bulk inertial number $I$")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3, which="both", lw=0.4)
    axes[0].set_ylim(0, None)
    axes[1].axhline(1.0, color="0.5", lw=0.8)
    axes[2].axhline(0.0, color="0.5", lw=0.8)
    handles = [Line2D([], [], color=colors[f.get("case") or "?"], marker="o", ls="none",
                      label=f.get("case") or "?") for f in fits]
    handles += [Line2D([], [], color="0.3", marker="o", mfc="none", ls="none",
                       label="layer not determined (errors exceed values;\nI of the centre bins)"),
                Line2D([], [], color="0.3", marker="v", ls="none", label="slip, fixed wall"),
                Line2D([], [], color="0.3", marker="^", ls="none", label="slip, moving wall"),
                Line2D([], [], color="0.3", marker="s", mfc="none", ls="none",
                       label="slip, both walls")]
    if (scaling or {}).get("ell_law"):
        law = scaling["ell_law"]
        handles.append(Line2D([], [], color="k", ls="--",
                              label=f"power law: α = {law['alpha']:.2f} ± {law['alpha_err']:.2f}"))
    if ngf is not None:
        handles.append(Line2D([], [], color="tab:red",
                              label=f"NGF ξ = A d/√(b I), A = {ngf[0]:.2f}, b = {ngf[1]:.2f}"))
    fig.legend(handles=handles, loc="outside right upper", fontsize=7.5, frameon=False)
    return fig


# ---------------------------------------------------------------------------------------------
# DEM snapshot


def snapshot_figure(x: np.ndarray, y: np.ndarray, diameter: np.ndarray, value: np.ndarray,
                    wall: np.ndarray, box: np.ndarray, title: str = "",
                    value_label: str = "speed $|v|$", depth: np.ndarray | None = None
                    ) -> Figure:
    """Grains as discs of their diameter in the x-y plane of the box, flowing grains coloured by
    ``value`` (viridis, colour bar), wall grains grey. ``depth`` (3D): grains are drawn back to
    front so the nearest cover the rest."""
    from matplotlib import colormaps
    from matplotlib.colors import Normalize

    # the grains' extent (a servo-controlled box is larger than the packing), within the box
    half = 0.5 * np.asarray(diameter, float)
    lims = [(max(float(box[k, 0]), float(np.min(c - half))),
             min(float(box[k, 1]), float(np.max(c + half)))) for k, c in enumerate((x, y))]
    width, height = lims[0][1] - lims[0][0], lims[1][1] - lims[1][0]
    scale = 6.5 / max(width, height)
    fig = Figure(figsize=(max(width * scale, 3.0) + 1.6, max(height * scale, 3.0) + 0.8),
                 layout="constrained")
    ax = fig.add_subplot()
    order = np.argsort(depth) if depth is not None else np.arange(len(x))
    flowing = ~wall
    finite = value[flowing & np.isfinite(value)]
    norm = Normalize(float(finite.min()) if finite.size else 0.0,
                     float(finite.max()) if finite.size else 1.0)
    cmap = colormaps["viridis"]
    colors = np.where(wall[:, None], np.array([[0.55, 0.55, 0.55, 1.0]]),
                      cmap(norm(np.nan_to_num(value))))
    coll = EllipseCollection(diameter[order], diameter[order], np.zeros(len(order)),
                             units="xy", offsets=np.column_stack([x[order], y[order]]),
                             offset_transform=ax.transData, facecolors=colors[order],
                             edgecolors="k", linewidths=0.15)
    ax.add_collection(coll)
    ax.set_xlim(*lims[0])
    ax.set_ylim(*lims[1])
    ax.set_aspect("equal")
    ax.set_xlabel("$x$ / d")
    ax.set_ylabel("$y$ / d")
    from matplotlib.cm import ScalarMappable

    fig.colorbar(ScalarMappable(norm=norm, cmap=cmap), ax=ax, label=value_label, shrink=0.8)
    if title:
        ax.set_title(title, fontsize=8)
    return fig


def frame_arrays(frame, dimension: int) -> dict[str, np.ndarray]:
    """x, y, diameter, speed, wall (type != 1) and depth (3D: z) of a coarsegrain.readers Frame
    of per-atom data (columns x, y, z, vx, vy, vz, radius, type)."""
    v = np.column_stack([frame.col(c) for c in (("vx", "vy", "vz") if dimension == 3
                                                   else ("vx", "vy"))])
    return {"x": frame.col("x"), "y": frame.col("y"), "diameter": 2.0 * frame.col("radius"),
            "speed": np.linalg.norm(v, axis=1), "wall": frame.col("type") != 1,
            "depth": frame.col("z") if dimension == 3 else None}
