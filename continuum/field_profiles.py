"""DEM field tables of any geometry, read for the nonlocal calibration (see docs/calibration.md).

:func:`read_field_profile` reads ``fields.csv`` + ``fields.json`` (the coarse graining's output:
``case``, ``coarse_graining.width``, ``geometry_measured``, ``window.steady``; columns of the
geometry's coordinate and ``mu``, ``p``, ``g``, ``gamma_dot``, ``v`` with ``<name>_err``) into a
:class:`FieldProfile`: arrays in reduced units, the walls' positions, the kernel width and the
bins that hold data, and, where the coarse graining wrote them (``coarse_graining.block_values``:
``fields_blocks.csv.gz`` beside the table, docs/contracts.md), the fields' values in each time
block (:func:`read_block_values`): the calibration's errors then come from their empirical
covariance (continuum.xi_inverse, continuum.xi_direct) and its bootstrap resamples them
(continuum.calibration). :func:`solver_case` turns it into the case the steady solver runs for
it, under the loading measured in the run.

Walls: plane_shear and shear_gravity at y = 0 and H, inclined_chute at z = 0 (base) and H (the
free surface), vertical_chute at x = -W/2 and +W/2, annular_shear at r_inner and r_outer; H, W
and r_outer measured (``geometry_measured``) where the table's JSON has them.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pandas as pd

from continuum.case import GEOMETRIES, CaseError, validate_case


class FieldTableError(ValueError):
    """A field table that the nonlocal calibration cannot use (file and key named)."""


REQUIRED = ("mu", "p", "g")  # with <name>_err
OPTIONAL = ("v", "gamma_dot", "phi", "tau")


@dataclass
class FieldProfile:
    """One field table, arrays over its bins (reduced units of the case)."""

    path: Path
    case: dict
    coordinate: str
    x: np.ndarray
    values: dict[str, np.ndarray]
    errors: dict[str, np.ndarray]
    width: float  # Gaussian kernel standard deviation (length units of the case)
    d: float
    rho_s: float
    walls: tuple[float, float]
    polar: bool
    steady: bool | None
    measured: dict = field(default_factory=dict)
    kernel: str = "gaussian"  # coarse_graining.kernel (continuum.noise_correlation)
    # how the shear rate's noise relates to v's: coarse_graining.noise_model, default
    # kernel_derivative (coarsegrain's gamma_dot = |dv/dq|; continuum.noise_correlation)
    noise_model: str = "kernel_derivative"
    # each time block's values of the fields (name -> (blocks, bins)), or None: the table has
    # no block file (read_block_values)
    blocks: dict[str, np.ndarray] | None = None

    @property
    def n_blocks(self) -> int:
        return 0 if not self.blocks else next(iter(self.blocks.values())).shape[0]

    def block_deviations(self, name: str) -> np.ndarray | None:
        """(blocks, bins): each block's value of ``name`` less the mean over the blocks (the
        block jackknife's deviations: their sum over the blocks is zero), or None without
        blocks of that field."""
        if not self.blocks or name not in self.blocks:
            return None
        b = self.blocks[name]
        return b - b.mean(axis=0)

    @property
    def name(self) -> str:
        return self.case["name"]

    @property
    def geometry(self) -> str:
        return self.case["geometry"]

    def valid(self, names=REQUIRED) -> np.ndarray:
        """Bins where every named field and its error are finite (errors > 0)."""
        ok = np.isfinite(self.x)
        for name in names:
            ok &= np.isfinite(self.values[name]) & np.isfinite(self.errors[name])
            ok &= self.errors[name] > 0
        return ok

    def wall_distance(self) -> np.ndarray:
        return np.minimum(self.x - self.walls[0], self.walls[1] - self.x)

    def mean_phi(self) -> float | None:
        phi = self.values.get("phi")
        if phi is None:
            return None
        inside = np.isfinite(phi) & (self.wall_distance() > 2.0 * self.width)
        return float(np.mean(phi[inside])) if inside.any() else None


# --- the metadata of a field table (fields.json), read here once for every continuum module -----

def meta_number(meta: Mapping, *keys: str) -> float | None:
    """The finite number at ``meta[keys[0]][keys[1]]...``, else None (missing, not a number,
    a bool, or not finite)."""
    node = meta
    for key in keys:
        if not isinstance(node, Mapping) or key not in node:
            return None
        node = node[key]
    if isinstance(node, bool) or not isinstance(node, int | float) or not math.isfinite(node):
        return None
    return float(node)


def source_name(meta: Mapping) -> str:
    """How the messages name a table: its case name, else 'field table'."""
    case = meta.get("case") if isinstance(meta, Mapping) else None
    name = case.get("name") if isinstance(case, Mapping) else None
    return f"case '{name}'" if name else "field table"


def grain_diameter(meta: Mapping) -> float:
    """d: ``coarse_graining.grain_diameter`` (the flowing grains' mean), else the case's
    ``material.d``, else 1 (the DEM's reduced unit)."""
    d = meta_number(meta, "coarse_graining", "grain_diameter")
    if d is None or not d > 0:
        d = meta_number(meta, "case", "material", "d")
    return 1.0 if d is None else d


def kernel_width(meta: Mapping, d: float) -> float | None:
    """The kernel width in the case's length units: ``coarse_graining.width`` (in grain
    diameters) times the case's ``d``; None where fields.json has no width > 0."""
    width = meta_number(meta, "coarse_graining", "width")
    return width * d if width is not None and width > 0 else None


def kernel_from_meta(meta: Mapping):
    """The coarse-graining kernel of the table (coarsegrain.kernels), or None if fields.json does
    not say which (``coarse_graining.kernel`` and ``.width``)."""
    from coarsegrain.kernels import KERNELS, make_kernel

    cg = meta.get("coarse_graining") or {}
    name, width = cg.get("kernel"), cg.get("width")
    if name is None or width is None:
        return None
    if name not in KERNELS or not isinstance(width, int | float) or not width > 0:
        raise FieldTableError(f"{source_name(meta)}: coarse_graining kernel {name!r} width "
                              f"{width!r}: need one of {', '.join(KERNELS)} and a width > 0")
    return make_kernel(name, float(width))


def walls_of(case: dict, measured: dict) -> tuple[float, float]:
    """(low, high) wall coordinates of the case, with the measured gap where there is one."""
    geometry, domain = case["geometry"], case["domain"]
    gap = measured.get("H") if isinstance(measured.get("H"), int | float) else None
    if geometry in ("plane_shear", "shear_gravity", "inclined_chute"):
        return 0.0, float(gap if gap else domain["H"])
    if geometry == "vertical_chute":
        width = float(measured.get("W") or gap or domain["W"])
        return -0.5 * width, 0.5 * width
    r_inner = float(domain["r_inner"])
    return r_inner, float(r_inner + gap) if gap else float(domain["r_outer"])


def boundaries(meta: dict, q: np.ndarray | None = None) -> tuple[float, float, bool]:
    """(low, high, high_is_wall) of a field table: fields.json ``coarse_graining.span`` (the
    walls' centre lines), else the first and last bin of ``q`` when given; an inclined chute's
    high end is its free surface (``high_is_wall`` False). FieldTableError without either."""
    span = (meta.get("coarse_graining") or {}).get("span")
    geometry = (meta.get("case") or {}).get("geometry")
    if (isinstance(span, list | tuple) and len(span) == 2
            and all(isinstance(s, int | float) and not isinstance(s, bool) for s in span)):
        low, high = float(span[0]), float(span[1])
    elif q is not None and len(q):
        low, high = float(np.nanmin(q)), float(np.nanmax(q))
    else:
        raise FieldTableError(f"fields.json of case {(meta.get('case') or {}).get('name')!r}: "
                              f"coarse_graining.span = {span!r}: need [low, high] (the walls' "
                              "centre lines)")
    return low, high, geometry != "inclined_chute"


def read_table(path: str | Path, error: type[ValueError] = FieldTableError,
               need_meta: bool = False) -> tuple[pd.DataFrame, dict]:
    """Read ``fields.csv`` and the ``fields.json`` beside it (an empty dict if there is none,
    unless ``need_meta``): one-line ``error`` naming the file that cannot be read."""
    import json

    path = Path(path)
    try:
        table = pd.read_csv(path)
    except (OSError, pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise error(f"{path}: cannot read field table ({exc})") from None
    meta_path = path.with_suffix(".json")
    if not meta_path.exists():
        if need_meta:
            raise error(f"{meta_path}: missing (needed for the case and the kernel width)")
        return table, {}
    try:
        meta = json.loads(meta_path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise error(f"{meta_path}: cannot read metadata ({exc})") from None
    if not isinstance(meta, dict):
        raise error(f"{meta_path}: metadata must be a JSON object")
    return table, meta


def read_field_profile(path: str | Path, pool_errors: bool = True) -> FieldProfile:
    """Read one field table for the nonlocal calibration (one-line errors naming the file).
    Where the table has time blocks its errors are pooled along the profile
    (:func:`pooled_errors`; ``pool_errors=False`` keeps each bin's own, for comparison)."""
    path = Path(path)
    meta_path = path.with_suffix(".json")
    table, meta = read_table(path, need_meta=True)
    if "case" not in meta:
        raise FieldTableError(f"{meta_path}: missing key 'case' (the case mapping of the run)")
    try:
        case = validate_case(meta["case"], str(meta_path))
    except CaseError as exc:
        raise FieldTableError(str(exc)) from None
    spec = GEOMETRIES[case["geometry"]]
    coord = spec.coordinate
    for column in (coord, *REQUIRED, *(f"{c}_err" for c in REQUIRED)):
        if column not in table.columns:
            raise FieldTableError(f"{path}: missing column '{column}' (the nonlocal calibration "
                                  f"needs {coord}, mu, p, g and their _err columns)")
    d = float(case.get("material", {}).get("d", 1.0))
    width = kernel_width(meta, d)
    if width is None:
        raise FieldTableError(f"{meta_path}: key 'coarse_graining.width' missing or not > 0 "
                              "(the kernel width sets the derivative windows and wall masks)")
    rho_s = meta_number(meta, "coarse_graining", "rho_s") or float(
        case.get("material", {}).get("rho_s", 1.0))
    measured = meta.get("geometry_measured") if isinstance(meta.get("geometry_measured"),
                                                           dict) else {}
    values = {c: table[c].to_numpy(float) for c in (*REQUIRED, *OPTIONAL) if c in table}
    errors = {c: table[f"{c}_err"].to_numpy(float) for c in values if f"{c}_err" in table}
    for c in values:
        errors.setdefault(c, np.full(len(table), np.nan))
    steady = meta.get("window", {}).get("steady") if isinstance(meta.get("window"), dict) \
        else None
    cg = meta.get("coarse_graining") if isinstance(meta.get("coarse_graining"), dict) else {}
    kernel = cg.get("kernel", "gaussian")
    noise_model = cg.get("noise_model", "kernel_derivative")
    x = table[coord].to_numpy(float)
    blocks = read_block_values(path, meta, coord, x)
    if blocks is not None and pool_errors:  # the errors are the blocks' own, bin by bin
        errors = pooled_errors(x, errors, width)
    return FieldProfile(path=path, case=case, coordinate=coord,
                        x=x, values=values, errors=errors,
                        width=width, d=d, rho_s=rho_s,
                        walls=walls_of(case, measured), polar=case["geometry"] == "annular_shear",
                        steady=steady if isinstance(steady, bool) else None, measured=measured,
                        kernel=kernel, noise_model=noise_model, blocks=blocks)


ERROR_POOL_WIDTHS = 4.0  # kernel widths each side over which block errors are pooled


def pooled_errors(x: np.ndarray, errors: dict[str, np.ndarray], width: float,
                  half_window: float = ERROR_POOL_WIDTHS) -> dict[str, np.ndarray]:
    """A table's errors from its time blocks, pooled along the profile: each bin's variance
    replaced by the mean variance of the bins within ``half_window`` kernel widths (the
    finite ones; a non-finite error stays).

    Why: with nb blocks, a bin's error sd_b / sqrt(nb) is itself a chi^2 draw with nb - 1
    degrees of freedom (5 blocks: +-35 %), and it comes from the same blocks as the bin's
    value. Used as a weight, it gives most weight to the bins whose blocks agree by chance,
    and the blocks' covariance (the sandwich's meat) is small exactly there, so the fit's
    error is understated: synthetic tables from 6 blocks (annulus + shear_gravity, w = 0.5 d,
    152 seeds) put the true A inside the inverse fit's 2 sigma in 76 % (its spread 1.75 times
    its error) and the direct A's in 89 %; with the true errors as weights 95 % and 97 %.
    The true errors vary smoothly along a coarse-grained profile (over the flow's own
    scales), the chi^2 scatter does not, so pooling over +-4 w (several noise correlation
    lengths) takes most of it out while keeping the errors' variation: the inverse fit's 2
    sigma then covers 94 % (spread 1.10 times the error; docs/calibration.md, Uncertainty).
    The meats still use the blocks' own covariance."""
    near = np.abs(x[:, None] - x[None, :]) <= half_window * width
    out = {}
    for name, err in errors.items():
        ok = np.isfinite(err)
        count = near @ ok.astype(float)
        variance = near @ np.where(ok, err, 0.0) ** 2
        with np.errstate(invalid="ignore", divide="ignore"):
            out[name] = np.where(ok & (count > 0), np.sqrt(variance / count), err)
    return out


def read_block_values(path: str | Path, meta: dict, coord: str, x: np.ndarray
                      ) -> dict[str, np.ndarray] | None:
    """The fields' values in each time block of the field table ``path`` (fields.json's
    ``coarse_graining.block_values``: ``file`` beside the table, ``n_blocks``, ``fields``; rows
    block-major, docs/contracts.md), as name -> (blocks, bins); None where the table declares
    none or has fewer than 2 blocks. FieldTableError (file and key named) for a declared file
    that is missing, unreadable, or whose bins are not the table's."""
    cg = meta.get("coarse_graining") if isinstance(meta.get("coarse_graining"), dict) else {}
    spec = cg.get("block_values")
    if spec is None:
        return None
    meta_path = Path(path).with_suffix(".json")
    if not isinstance(spec, dict) or not isinstance(spec.get("file"), str) \
            or not isinstance(spec.get("n_blocks"), int) or isinstance(spec["n_blocks"], bool):
        raise FieldTableError(f"{meta_path}: coarse_graining.block_values = {spec!r}: need "
                              "{file: NAME, n_blocks: N, fields: [...]}")
    nb = spec["n_blocks"]
    if nb < 2:
        return None
    file = Path(path).parent / spec["file"]
    try:
        table = pd.read_csv(file)
    except (OSError, pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError,
            EOFError) as exc:
        raise FieldTableError(f"{file}: cannot read the block values that "
                              f"{meta_path.name} declares ({exc})") from None
    names = [c for c in spec.get("fields", []) if c in table.columns]
    if coord not in table.columns or len(table) != nb * x.size:
        raise FieldTableError(f"{file}: need column '{coord}' and {nb} blocks x {x.size} bins "
                              f"= {nb * x.size} rows (coarse_graining.block_values), got "
                              f"{len(table)} rows, columns {', '.join(table.columns)}")
    q = table[coord].to_numpy(float).reshape(nb, x.size)
    if not np.allclose(q, x[None, :], rtol=1e-8, atol=1e-9 * max(1.0, float(np.nanmax(
            np.abs(x))))):
        raise FieldTableError(f"{file}: its bins ({coord}) are not those of {Path(path).name}")
    return {c: table[c].to_numpy(float).reshape(nb, x.size) for c in names}


def solver_material(law: str, params: Mapping, A: float) -> dict:
    """The ``material`` that :func:`solver_case` takes: the law's parameters (mu_s, b | mu_s,
    mu_2, I_0) of ``params`` and the nonlocal amplitude ``A``, as floats."""
    keys = ("mu_s", "b") if law == "linear" else ("mu_s", "mu_2", "I_0")
    return {k: float(params[k]) for k in keys} | {"A": float(A)}


class SolverCase(NamedTuple):
    """What :func:`solver_case` returns: the case, where its loading came from (for the
    output), and the solve stage's drive that loaded it (``None``: the case's own loading)."""

    case: dict
    source: str
    drive: str | None


def solver_case(profile: FieldProfile, material: dict, drive: str = "wall") -> SolverCase:
    """(case for the steady solver, where its loading came from, drive used) for one table.

    The table's case with ``material``'s law and A (mu_s, b | mu_2, I_0, A), built by the
    function that ``continuum solve --calibration ... --dem-fields --drive DRIVE`` uses,
    :func:`continuum.__main__.dem_solver_case`: the case's d, rho_s and phi kept, the measured
    gap and drive of ``geometry_measured`` applied and, for the geometries with gravity (unless
    the case gives ``material.phi``), ``geometry_measured.phi``, the weight-consistent packing
    (coarsegrain.measured): the inverse fit and the solve stage solve the same problem
    (tests/test_calibration_nonlocal.py). ``drive`` is one of the solve stage's drives
    (``wall``, ``stress``, ``near_wall``; a gravity-driven geometry has no wall drive to
    replace, so ``stress`` means ``wall`` there); ``drive`` of the result is the drive used
    (``near_wall``: the solved v must then be shifted by the fixed wall's near-wall velocity,
    :func:`continuum.__main__.near_wall_shift`); where the table lacks the drive's keys the
    measured wall speed drives it (``wall``, said in the source). Fallbacks for tables that the
    solve stage refuses: without ``geometry_measured.phi``, phi is the table's mean solid
    fraction away from the walls (:meth:`FieldProfile.mean_phi`); a table written before
    ``geometry_measured`` held the annulus' radii and the chute's W (only the gap ``H``) gets
    r_outer = r_inner + H or W = H; without ``geometry_measured`` the case's own values are
    used.
    """
    from continuum.__main__ import _NEEDS_PHI, DRIVES, apply_calibration, dem_solver_case

    if drive not in DRIVES:
        raise CaseError(f"drive {drive!r}: must be one of {', '.join(DRIVES)}")
    case = copy.deepcopy(profile.case)
    mat = case.setdefault("material", {})  # d, rho_s: the case's, as the solve stage's
    phi = profile.mean_phi()
    notes = []
    if (case["geometry"] in _NEEDS_PHI and "phi" not in mat and phi is not None
            and not isinstance(profile.measured.get("phi"), int | float)):
        mat["phi"] = phi
        notes.append("phi: the table's mean (no geometry_measured.phi)")
    source = "case"
    if profile.measured:
        if drive == "stress" and not GEOMETRIES[case["geometry"]].drive_keys:
            drive = "wall"
        tries = [drive] if drive == "wall" else [drive, "wall"]
        for k, used in enumerate(tries):
            try:
                solved = dem_solver_case(case, profile.path, material, used)
            except CaseError:
                continue
            source = f"geometry_measured (drive {used})" + (
                f"; {drive} keys missing" if k else "")
            if notes:
                source += "; " + "; ".join(notes)
            return SolverCase(validate_case(solved, str(profile.path)), source, used)
        case = apply_calibration(case, material, str(profile.path))
        gap = profile.measured.get("H")
        if case["geometry"] == "annular_shear" and isinstance(gap, int | float) and gap > 0:
            case["domain"]["r_outer"] = float(case["domain"]["r_inner"]) + float(gap)
            source = "geometry_measured.H as r_outer - r_inner; drive from the case"
        elif case["geometry"] == "vertical_chute" and isinstance(gap, int | float) and gap > 0:
            case["domain"]["W"] = float(gap)
            source = "geometry_measured.H as W"
    else:
        case = apply_calibration(case, material, str(profile.path))
    if notes:
        source += "; " + "; ".join(notes)
    return SolverCase(validate_case(case, str(profile.path)), source, None)
