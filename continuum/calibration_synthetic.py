"""Synthetic DEM-like field tables made by the continuum solver (tests and benchmarks of the
calibration).

A case is solved with known material parameters on a fine grid; its fields are then smoothed with
the Gaussian coarse-graining kernel of standard deviation ``w`` on the bins of a field table and
given correlated noise, and written as ``fields.csv`` + ``fields.json`` with the columns and keys
that ``python -m coarsegrain`` writes (``case``, ``coarse_graining.width``, ``geometry_measured``,
``<field>_err``). The calibration can then be asked to recover the parameters.

Smoothing: f_s(x_k) = sum_j K(x_k - x_j) f(x_j) / sum_j K(x_k - x_j) over the solver nodes x_j
inside the domain (the kernel renormalised near a wall, where the true coarse graining would also
see the walls' grains; bins within a kernel width of a wall are masked by the calibration).
Tau, p, the shear rate and v are smoothed; mu = tau_s / p_s, g = gamma_dot_s / mu,
I = gamma_dot_s d sqrt(rho_s / p_s).

Noise: white noise on a fine grid convolved with the same kernel and normalised to unit variance,
so that neighbouring bins are correlated as exp(-(x_k - x_l)^2 / (4 w^2)) like coarse-grained
sampling noise. Each field f gets f_err * n_f(x) with independent noise n_f per field; the error
columns hold these standard deviations: ``rel * |f|`` plus, for the shear rate, an absolute floor
``rate_floor * max(gamma_dot)`` (added in quadrature: the rate of a creeping zone is noisy in
absolute terms, as in the DEM); g_err and I_err follow by propagation. The JSON declares this
(``coarse_graining.noise_model: independent_fields``, continuum.noise_correlation): unlike
coarsegrain's tables, whose shear rate is the derivative of v and shares its noise.

Time blocks (``blocks`` = nb > 0): the table is then made as the coarse graining makes it, from
nb time blocks: block b's v, gamma_dot, tau and p are the smoothed fields plus
f_err sqrt(nb) n_{f,b}(x), the noise n correlated between bins as exp(-dx^2 / (4 s^2)) with
s = ``noise_width`` (default the kernel width; longer, as in real DEM tables whose noise is
correlated over more than the kernel: docs/calibration.md, Uncertainty), independent between
blocks and fields; the table's fields are the blocks' means (mu, g, I of the mean fields, each
block's from its own), its errors the blocks' standard error sd_b / sqrt(nb) (as noisy as a DEM
table's), and the blocks are written beside it (``fields_blocks.csv.gz``, declared in
``coarse_graining.block_values``: the contract of coarsegrain's tables).
"""

from __future__ import annotations

import copy
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from continuum.case import GEOMETRIES, validate_case
from continuum.steady import solve


@dataclass(frozen=True)
class Noise:
    """Relative standard errors of the fields and the absolute floor of the shear rate's."""

    v: float = 0.01  # times the largest |v|
    rate: float = 0.02  # relative
    rate_floor: float = 1e-3  # times max gamma_dot
    tau: float = 0.005
    p: float = 0.005

    def scaled(self, factor: float) -> Noise:
        return Noise(self.v * factor, self.rate * factor, self.rate_floor * factor,
                     self.tau * factor, self.p * factor)


def gaussian_smooth(x: np.ndarray, f: np.ndarray, centres: np.ndarray, width: float) -> np.ndarray:
    """Kernel average of f(x) at ``centres`` (Gaussian of std ``width``, renormalised)."""
    weight = np.exp(-0.5 * ((centres[:, None] - x[None, :]) / width) ** 2)
    return (weight @ f) / weight.sum(axis=1)


def correlated_noise(centres: np.ndarray, width: float, rng: np.random.Generator) -> np.ndarray:
    """Unit-variance noise at ``centres`` correlated as exp(-dx^2 / (4 width^2))."""
    step = width / 10.0
    fine = np.arange(centres.min() - 5 * width, centres.max() + 5 * width + step, step)
    kernel = np.exp(-0.5 * ((centres[:, None] - fine[None, :]) / width) ** 2)
    kernel /= np.sqrt((kernel**2).sum(axis=1, keepdims=True))
    return kernel @ rng.normal(0.0, 1.0, fine.size)


def synthetic_fields(case: dict, width: float, rng: np.random.Generator | None,
                     noise: Noise = Noise(), spacing: float = 0.25,
                     nodes: int = 2001, slip: float = 0.0, blocks: int = 0,
                     noise_width: float | None = None) -> tuple[pd.DataFrame, dict]:
    """(table, meta) of ``case`` (with its ``material``) solved by the nonlocal model.

    ``rng = None`` gives the smoothed fields without noise (errors still written). ``slip``:
    the fraction of the moving wall's speed lost to slip on it, as in DEM runs (the flow is
    solved at (1 - slip) times the case's drive, while ``geometry_measured`` records the case's
    wall speed and the flow's velocities in the bins nearest the walls, ``v_near_low/high``).
    ``blocks``, ``noise_width``: the table made from that many time blocks (module docstring;
    needs ``rng``); the block table (columns block, the coordinate, the fields, block-major)
    is ``table.attrs["blocks"]``.
    """
    if blocks and (rng is None or blocks < 2):
        raise ValueError(f"blocks {blocks}: need >= 2 and a random generator")
    case = validate_case(case, "synthetic case")
    flowing = copy.deepcopy(case)
    if slip:
        for key in ("wall_velocity", "wall_omega"):
            if key in flowing["loading"]:
                flowing["loading"][key] *= 1.0 - slip
    profile = solve(flowing, "nonlocal", nodes)
    fine = profile.table
    coord = GEOMETRIES[case["geometry"]].coordinate
    x = fine[coord].to_numpy()
    lo, hi = float(x[0]), float(x[-1])
    nbins = max(3, int(round((hi - lo) / spacing)))
    centres = lo + (np.arange(nbins) + 0.5) * (hi - lo) / nbins
    smooth = {name: gaussian_smooth(x, fine[name].to_numpy(), centres, width)
              for name in ("v", "gamma_dot", "tau", "p")}
    err = {
        "v": np.full(nbins, noise.v * float(np.max(np.abs(smooth["v"])))),
        "gamma_dot": np.hypot(noise.rate * smooth["gamma_dot"],
                              noise.rate_floor * float(np.max(smooth["gamma_dot"]))),
        "tau": noise.tau * np.abs(smooth["tau"]),
        "p": noise.p * np.abs(smooth["p"]),
    }
    values = {k: v.copy() for k, v in smooth.items()}
    per_block = None
    if blocks:
        s = noise_width or width
        per_block = {name: smooth[name][None, :] + err[name] * np.sqrt(blocks) * np.array(
            [correlated_noise(centres, s, rng) for _ in range(blocks)]) for name in smooth}
        values = {name: b.mean(axis=0) for name, b in per_block.items()}
        err = {name: b.std(axis=0, ddof=1) / np.sqrt(blocks) for name, b in per_block.items()}
    elif rng is not None:
        for name in values:
            values[name] = values[name] + err[name] * correlated_noise(centres, width, rng)
    material = case["material"]
    d, rho_s = float(material.get("d", 1.0)), float(material.get("rho_s", 1.0))
    mu = values["tau"] / values["p"]
    mu_err = np.abs(mu) * np.hypot(err["tau"] / values["tau"], err["p"] / values["p"])
    g = values["gamma_dot"] / mu
    g_err = np.hypot(err["gamma_dot"] / mu, g * mu_err / mu)
    inertial = values["gamma_dot"] * d * np.sqrt(rho_s / values["p"])
    inertial_err = np.hypot(err["gamma_dot"] * d * np.sqrt(rho_s / values["p"]),
                            0.5 * inertial * err["p"] / values["p"])
    columns = {coord: centres, "phi": np.full(nbins, float(material.get("phi", 0.8))),
               "v": values["v"], "p": values["p"], "tau": values["tau"], "mu": mu,
               "gamma_dot": values["gamma_dot"], "I": inertial, "g": g}
    errors = {"phi_err": np.full(nbins, 0.005), "v_err": err["v"], "p_err": err["p"],
              "tau_err": err["tau"], "mu_err": mu_err, "gamma_dot_err": err["gamma_dot"],
              "I_err": inertial_err, "g_err": g_err}
    if per_block is not None:  # the derived fields of each block, their errors from them
        b = per_block
        b["mu"] = b["tau"] / b["p"]
        b["g"] = b["gamma_dot"] / b["mu"]
        b["I"] = b["gamma_dot"] * d * np.sqrt(rho_s / b["p"])
        b["phi"] = np.broadcast_to(columns["phi"], b["v"].shape)
        for name in ("mu", "g", "I"):
            errors[f"{name}_err"] = b[name].std(axis=0, ddof=1) / np.sqrt(blocks)
    table = pd.DataFrame({**columns, **errors})
    if per_block is not None:
        names = [c for c in ("v", "gamma_dot", "p", "tau", "mu", "I", "g", "phi")]
        table.attrs["blocks"] = pd.DataFrame(
            {"block": np.repeat(np.arange(blocks), nbins), coord: np.tile(centres, blocks),
             **{c: np.asarray(b[c]).reshape(-1) for c in names}})
    dem_case = {k: v for k, v in case.items() if k != "material"}
    meta = {"case": dem_case,
            "coarse_graining": {"kernel": "gaussian", "width": width, "bins": nbins,
                                "coordinate": coord, "span": [lo, hi], "grain_diameter": d,
                                "rho_s": rho_s, "noise_model": "independent_fields",
                                **({"blocks": blocks, "block_values": {
                                    "file": "fields_blocks.csv.gz", "n_blocks": blocks,
                                    "fields": names, "noise_width": noise_width or width}}
                                   if blocks else {})},
            "geometry_measured": _measured(case, lo, hi, centres, values["v"], slip),
            "synthetic": {"material": material, "noise": noise.__dict__,
                          "solver_wall_mu": profile.solver.get("wall_mu")},
            "units": "reduced: d = 1, rho_s = 1"}
    return table, meta


def _measured(case: dict, lo: float, hi: float, centres: np.ndarray, v: np.ndarray,
              slip: float) -> dict:
    """What the coarse graining writes (coarsegrain.measured): the gap, the moving wall's
    speed, (the geometries with gravity) the packing whose weight loads the flow, here the
    case's phi, and, with ``slip``, the flow's velocities in the bins nearest the walls."""
    loading = case["loading"]
    speed = loading.get("wall_velocity")
    if case["geometry"] == "annular_shear" and "wall_omega" in loading:
        speed = 0.0  # the coarse graining measures the outer (type 3) wall's speed here
    out = {"H": hi - lo, "wall_velocity": speed}
    if "gravity" in loading and "phi" in case["material"]:
        out["phi"] = float(case["material"]["phi"])
    if slip:
        if "wall_omega" in loading:
            out.update(wall_omega=loading["wall_omega"], r_inner=lo, r_outer=hi)
        out.update(v_near_low=float(v[0]), coordinate_near_low=float(centres[0]),
                   v_near_high=float(v[-1]), coordinate_near_high=float(centres[-1]))
    return out


def write_synthetic(case: dict, folder: str | Path, width: float,
                    rng: np.random.Generator | None, noise: Noise = Noise(),
                    spacing: float = 0.25, slip: float = 0.0, blocks: int = 0,
                    noise_width: float | None = None) -> Path:
    """Write ``folder/<case name>/fields.csv`` and its JSON (with ``blocks``: and
    ``fields_blocks.csv.gz``); return the CSV path."""
    table, meta = synthetic_fields(case, width, rng, noise, spacing, slip=slip, blocks=blocks,
                                   noise_width=noise_width)
    path = Path(folder) / case["name"] / "fields.csv"
    path.parent.mkdir(parents=True, exist_ok=True)
    if blocks:
        table.attrs["blocks"].to_csv(path.with_name("fields_blocks.csv.gz"), index=False,
                                     float_format="%.10g")
    table.to_csv(path, index=False, float_format="%.10g")
    path.with_suffix(".json").write_text(json.dumps(meta, indent=2, default=float))
    return path
