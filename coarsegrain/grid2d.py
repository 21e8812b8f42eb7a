"""Two-dimensional fields on a (flow, gradient) grid, e.g. (x, y) in plane shear.

The kernel is the product psi(x) psi(y) of two 1D kernels of :mod:`.kernels` (same kind and
width); the flow direction x is periodic (distances wrapped to [-L/2, L/2], so the kernel's
support must be shorter than L/2). Each frame's kernel sums are evaluated exactly, without a
sub-grid: per coordinate a sparse (particles x bins) matrix holds psi at the bins within the
support, and one sparse product P_x^T diag(w) P_y per frame (all channels side by side) gives
sum_i w_i psi(x_b - x_i) psi(y_b - y_i) on every bin. 3D runs are averaged over the third axis.

Fields (the 1D profile's definitions, docs/coarsegrain.md): n, rho, phi, velocity v<a> = <j_a> /
<rho> (window means), kinetic stress s<ab>_kinetic = <K_ab> - <j_a><j_b>/<rho>, contact stress
sum_c f_a d_b int_0^1 psi psi along the branch (Gauss-Legendre, ``GAUSS_POINTS`` points: the
product kernel has no closed-form line integral), total s<ab> and p = tr s / dim. The x-average
of a 2D density is the 1D profile (tests/test_coarsegrain_grid2d.py).

Errors: the frames' kernel sums are kept in time blocks (:class:`.averaging.BlockSums`, bounded
memory); the block length is 3 tau_int of the frames' grid totals (momentum, kinetic and contact
stress sums; :class:`.streams.FrameSeries`), every field is derived from each block's mean sums
as from the window's, and ``<field>_err`` is the standard error over the blocks, as for the 1D
profiles. Every field's value in every block goes beside the grid (:func:`write_grid_blocks`).

A frame's points and weights do not depend on the kernel (:func:`grid_deposits`), so a width scan
(:func:`grid_fields_widths`, ``grid --widths``) reads and prepares each frame once and sums it with
every width's kernel.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
from scipy import sparse

from . import deposit
from .averaging import BlockSums, standard_error
from .fields import from_grid_sums
from .geometry import ProfileGeometry
from .kernels import Kernel
from .profile import COMPILED_FROM, checked_contact_rows
from .readers import ATOM_COLUMNS_REQUIRED, DumpError, Frame
from .streams import FrameSeries

GAUSS_POINTS = 5
GRID_SUFFIXES = (".npz", ".csv")


def kernel_matrix(kernel: Kernel, pos: np.ndarray, centres: np.ndarray,
                  period: float | None = None) -> sparse.csr_matrix:
    """(particles x bins) CSR of psi(centre_b - pos_i) on evenly spaced bin centres; with
    ``period`` the distances are wrapped (periodic axis, bins covering [0, period))."""
    pos = np.asarray(pos, dtype=float)
    nb = len(centres)
    dx = (centres[-1] - centres[0]) / (nb - 1) if nb > 1 else 1.0
    k = min(nb, int(math.ceil(2 * kernel.cutoff / dx)) + 2)
    first = np.floor((pos - kernel.cutoff - centres[0]) / dx).astype(np.int64)
    idx = first[:, None] + np.arange(k)[None, :]
    if period is not None:
        idx %= nb
        u = centres[idx] - pos[:, None]
        u -= period * np.round(u / period)
        vals = kernel.value(u)
    else:
        inside = (idx >= 0) & (idx < nb)
        idx = np.clip(idx, 0, nb - 1)
        vals = np.where(inside, kernel.value(centres[idx] - pos[:, None]), 0.0)
    n = len(pos)
    return sparse.csr_matrix((vals.ravel(), idx.ravel(), np.arange(0, n * k + 1, k)),
                             shape=(n, nb))


@dataclass
class GridDeposits:
    """One frame's points and weights, the same for every kernel: the flowing grains at (x, y)
    with weight columns (n, m, vol, j_a, K_ab) and, with contacts, the branches' Gauss-Legendre
    points (x, y, weights f_a d_b times the quadrature weight); ``scale`` 1 / the third axis's
    length in 3D; ``period`` the flow axis's length. x from the box's low edge, y from the low
    wall's centre line."""

    x: np.ndarray
    y: np.ndarray
    weights: np.ndarray
    contacts: tuple[np.ndarray, np.ndarray, np.ndarray] | None
    scale: float
    period: float
    source: object
    step: int


def grid_deposits(geometry: ProfileGeometry, dim: int, atoms: Frame,
                  contacts: Frame | None, use_compiled=None) -> GridDeposits:
    """The width-independent part of a frame's 2D kernel sums (:class:`GridDeposits`);
    ``use_compiled``: the contacts' id check by the compiled kernel (None: where numba is
    installed) or numpy (:func:`.profile.checked_contact_rows`)."""
    atoms.require(ATOM_COLUMNS_REQUIRED)
    co = geometry.coords(dim)
    ax_y, ax_x = co.gradient_axis, co.flow_axis
    typ, radius = atoms.col("type"), atoms.col("radius")
    qy = atoms.col("xyz"[ax_y])
    shift, _, _ = geometry.edges(qy, typ, radius)
    xbox = atoms.box[ax_x, 0]
    flow = np.flatnonzero(typ == geometry.flowing_type)
    if not flow.size:
        raise DumpError(f"{atoms.source}: frame step {atoms.step}: no flowing grains")
    x_all = atoms.col("xyz"[ax_x]) - xbox
    y_all = qy - shift
    r, m = radius[flow], atoms.col("mass")[flow]
    vol = np.pi * r**2 if dim == 2 else 4.0 / 3.0 * np.pi * r**3
    v = np.stack([atoms.col("v" + a)[flow] for a in "xyz"[:dim]], axis=1)
    mv = m[:, None] * v
    w = np.column_stack([np.ones_like(m), m, vol, mv,
                         (mv[:, :, None] * v[:, None, :]).reshape(len(m), -1)])
    points = None
    if contacts is not None:
        points = _contact_points(atoms, contacts, dim, x_all, y_all, ax_x, ax_y, use_compiled)
    scale = 1.0 if dim == 2 else 1.0 / float(atoms.lengths[3 - ax_x - ax_y])
    return GridDeposits(x_all[flow], y_all[flow], w, points, scale,
                        float(atoms.lengths[ax_x]), atoms.source, atoms.step)


def _contact_points(atoms, contacts, dim, x_all, y_all, ax_x, ax_y, use_compiled=None):
    """(x, y, weights) of the branches' GAUSS_POINTS-point Gauss-Legendre nodes: grain 1 at s = 0,
    grain 2 = grain 1 - d at s = 1; weights f_a d_b times the node's weight on [0, 1]."""
    rows = checked_contact_rows(atoms, contacts, use_compiled)
    d = np.stack([contacts.col("d" + a) for a in "xyz"[:dim]], axis=1)
    f = np.stack([contacts.col("f" + a) for a in "xyz"[:dim]], axis=1)
    fd = (f[:, :, None] * d[:, None, :]).reshape(len(d), -1)
    s, gw = np.polynomial.legendre.leggauss(GAUSS_POINTS)
    s, gw = 0.5 * (s + 1.0), 0.5 * gw
    xs = (x_all[rows][None, :] - s[:, None] * d[None, :, ax_x]).ravel()
    ys = (y_all[rows][None, :] - s[:, None] * d[None, :, ax_y]).ravel()
    ws = (gw[:, None, None] * fd[None, :, :]).reshape(-1, fd.shape[1])
    return xs, ys, ws


class GridAccumulator:
    """Block sums of per-frame 2D kernel sums; :meth:`fields` gives the window-mean fields and
    their block standard errors (``<field>_err``); ``block_info`` says how they were blocked."""

    def __init__(self, geometry: ProfileGeometry, kernel: Kernel, dim: int, xc: np.ndarray,
                 yc: np.ndarray):
        co = geometry.coords(dim)
        if co.name != "cartesian":
            raise ValueError(f"geometry {geometry.name!r}: 2D grids need Cartesian coordinates")
        self.geo, self.kernel, self.dim, self.co = geometry, kernel, dim, co
        self.xc, self.yc = np.asarray(xc, float), np.asarray(yc, float)
        self.comps = co.components(dim)
        self.names = ["n", "m", "vol"] + [f"j{a}" for a in self.comps] + \
            [f"K{a}{b}" for a in self.comps for b in self.comps]
        self.contact_names = [f"c{a}{b}" for a in self.comps for b in self.comps]
        self.sums = BlockSums()
        self.series = FrameSeries()  # per-frame grid totals, for the block length
        self.block_info: dict = {}
        self.x_averages: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self.have_contacts = None
        self.period = None

    def _sums(self, px, py, w):
        """(nx, ny, channels) of sum_i w_ic psi(x_b - x_i) psi(y_b - y_i) (one sparse product)."""
        nch = w.shape[1]
        ny = len(self.yc)
        rep = sparse.csr_matrix(py)
        data = (rep.data.reshape(len(w), -1)[:, None, :] * w[:, :, None]).ravel()
        k = rep.indptr[1] - rep.indptr[0] if len(w) else 0
        cols = (rep.indices.reshape(len(w), -1)[:, None, :]
                + ny * np.arange(nch)[None, :, None]).ravel()
        big = sparse.csr_matrix((data, cols, np.arange(0, len(w) * nch * k + 1, nch * k)),
                                shape=(len(w), ny * nch)) if len(w) else None
        if big is None:
            return np.zeros((len(self.xc), ny, nch))
        out = (px.T.tocsr() @ big).toarray()
        return out.reshape(len(self.xc), nch, ny).transpose(0, 2, 1)

    def add(self, atoms: Frame, contacts: Frame | None) -> None:
        self.add_deposits(grid_deposits(self.geo, self.dim, atoms, contacts))

    def add_deposits(self, dep: GridDeposits) -> None:
        """Add one frame's kernel sums (its width-independent points and weights ``dep``)."""
        kern = self.kernel
        if self.have_contacts is None:
            self.have_contacts = dep.contacts is not None
            self.period = dep.period
            if kern.cutoff >= self.period / 2:
                raise DumpError(f"{dep.source}: frame step {dep.step}: kernel support "
                                f"{kern.cutoff:g} >= half the periodic length {self.period:g}")
        elif (dep.contacts is not None) != self.have_contacts:
            raise DumpError(f"{dep.source}: frame step {dep.step}: contact frames for some "
                            "atom frames only")
        sums = self._sums(kernel_matrix(kern, dep.x, self.xc, self.period),
                          kernel_matrix(kern, dep.y, self.yc), dep.weights)
        if dep.contacts is not None:
            cx, cy, cw = dep.contacts
            sums = np.concatenate([sums, self._sums(kernel_matrix(kern, cx, self.xc, self.period),
                                                    kernel_matrix(kern, cy, self.yc), cw)],
                                  axis=2)
        sums *= dep.scale
        self.sums.add(sums)
        # the frame's grid totals past n, m, vol (fixed by the grain count): momentum, K, contacts
        self.series.append(sums.sum(axis=(0, 1))[3:])

    @property
    def frames(self) -> int:
        return self.sums.frames

    def fields(self, with_blocks: bool = False):
        """Window-mean fields, each (bins_x, bins_y), and their block errors ``<field>_err``;
        also sets ``x_averages``: per field its mean over x (bins_y,) and the standard error of
        that mean over the blocks (the x-averaged profile's own error, smaller than a bin's).
        ``with_blocks``: (fields, per-block fields), the latter {name: (blocks, bins_x, bins_y)}
        for every field of the grid (each block's fields derived from its own mean sums: the
        values whose scatter gives ``<field>_err``)."""
        if not self.frames:
            raise DumpError("no frames in the averaging window")
        length, tau, enough = self.series.block_length(self.frames)
        if not enough:
            warnings.warn(f"averaging window of {self.frames} frames holds fewer than 5 blocks "
                          f"of 3 tau_int ({tau:.1f} frames): errors may be underestimated",
                          stacklevel=2)
        blocks = self.sums.block_means(length)
        out = self._derive(self.sums.mean())
        per_block = [self._derive(b) for b in blocks]
        self.x_averages = {}  # name -> (x-mean (bins_y,), its standard error over the blocks)
        empty = np.empty((0, len(self.xc), len(self.yc)))
        block_values = {}  # every field's value in every block (blocks, bins_x, bins_y)
        for name in list(out):
            stacked = np.stack([b[name] for b in per_block]) if per_block else None
            block_values[name] = empty if stacked is None else stacked
            out[f"{name}_err"] = (standard_error(stacked) if per_block
                                  else np.full_like(out[name], np.nan))
            with warnings.catch_warnings():  # y rows without grains: NaN, silently
                warnings.simplefilter("ignore", RuntimeWarning)
                self.x_averages[name] = (
                    np.nanmean(out[name], axis=0),
                    standard_error(np.nanmean(stacked, axis=1)) if per_block
                    else np.full(len(self.yc), np.nan))
        self.block_info = {"tau_int_frames": tau, "blocks": len(blocks),
                           "block_frames": max(length, self.sums.block_len)}
        return (out, block_values) if with_blocks else out

    def _derive(self, mean: np.ndarray) -> dict[str, np.ndarray]:
        """Fields of mean kernel sums (bins_x, bins_y, channels): :func:`.fields.from_grid_sums`."""
        raw = {name: mean[:, :, i] for i, name in enumerate(self.names)}
        if self.have_contacts:
            off = len(self.names)
            raw.update({name: mean[:, :, off + i] for i, name in enumerate(self.contact_names)})
        return from_grid_sums(raw, self.comps, self.have_contacts)


def grid_fields(inputs, case: dict, *, kernel: str = "gaussian", width: float = 1.0,
                bins_x: int = 40, bins_y: int = 40, skip_time: float | None = None,
                skip_strain: float | None = None, dt: float | None = None,
                reader: str = "fast"):
    """2D fields of a run: (x centres, y centres, {field: (bins_x, bins_y)}, metadata).

    x bins cover the periodic box length [0, L); y bins the span [0, H] of the first frame (y
    from the low-wall centre line, H the high-wall centre line; the box without walls).
    """
    return grid_fields_widths(inputs, case, kernel=kernel, widths=[width], bins_x=bins_x,
                              bins_y=bins_y, skip_time=skip_time, skip_strain=skip_strain,
                              dt=dt, reader=reader)[0][:4]


def grid_fields_widths(inputs, case: dict, *, kernel: str = "gaussian",
                       widths=(1.0,), bins_x: int = 40, bins_y: int = 40,
                       skip_time: float | None = None, skip_strain: float | None = None,
                       dt: float | None = None, show_progress: bool = False,
                       reader: str = "fast", read_ahead: int | None = None, own=None,
                       blocks: bool = False):
    """:func:`grid_fields` for several kernel widths from one pass over the frames: each frame is
    read and its points and weights (:func:`grid_deposits`) made once, then summed with every
    width's kernel on the same bins. A list of (x centres, y centres, fields, metadata,
    x-averaged profiles :attr:`GridAccumulator.x_averages`), one per width in the order given.
    ``reader``: ``fast`` or ``mdanalysis`` for the atom dumps (readers.iter_atom_dump);
    ``read_ahead``: frames read ahead by a second thread (:func:`.readers.run_frames`;
    default 2, 0: read in this thread). ``own``: a user's own run (:class:`.foreign.OwnRun`;
    its maps, geometry and the first frames' checks). ``blocks``: each item also holds the
    per-block fields (:meth:`GridAccumulator.fields` ``with_blocks``; :func:`write_grid` writes
    them beside the grid)."""
    from pathlib import Path

    from .geometry import profile_geometry
    from .kernels import make_kernel
    from .pipeline import _gather, make_window, read_manifest
    from .progress import ReadProgress
    from .readers import iter_atom_dump, run_frames

    if bins_x < 2 or bins_y < 2:
        raise DumpError(f"--bins-x {bins_x} --bins-y {bins_y}: need at least 2 bins each")
    widths = [float(w) for w in widths]
    if not widths or len(set(widths)) != len(widths) or min(widths) <= 0:
        raise DumpError(f"widths {widths}: need one or more, distinct and > 0")
    from .foreign import DEFAULT_CHECK_FRAMES, FrameChecks, OwnRun

    own = own or OwnRun()
    geo = own.geometry or profile_geometry(case["geometry"])
    dim = int(case.get("dimension", 2))
    co = geo.coords(dim)
    if co.name != "cartesian":
        raise DumpError(f"geometry {geo.name}: 2D grids need Cartesian coordinates")
    kerns = [make_kernel(kernel, w) for w in widths]
    atom_files, contact_files, run_dir = _gather([Path(p) for p in inputs])
    manifest = None
    if run_dir is not None and (run_dir / "manifest.json").is_file():
        manifest = read_manifest(run_dir / "manifest.json")
    first = next(iter(iter_atom_dump(atom_files[0], keep=lambda s: False, reader=reader)), None)
    if first is None:
        raise DumpError(f"{atom_files[0]}: no frames")
    window = make_window(manifest, case, skip_time, skip_strain, dt, first.step)
    accs, span = None, None
    frames = run_frames(atom_files, contact_files, window, reader, read_ahead,
                        atom_map=own.atom_map, contact_map=own.contact_map)
    nchecks = own.check_frames
    if nchecks is None:  # as pipeline.coarse_grain_widths
        nchecks = 0 if manifest is not None else DEFAULT_CHECK_FRAMES
    checks = FrameChecks(dim, geo.flowing_type, nchecks, own.force_tolerance)
    particle_frames = 0  # the contacts' id check compiled from COMPILED_FROM, as the profiles'
    for atoms, contacts in ReadProgress(atom_files, show_progress).track(frames):
        checks(atoms, contacts)  # the first frames: ids, branch vectors, force balance
        if accs is None:
            q = atoms.col("xyz"[co.gradient_axis])
            shift, lo, hi = geo.edges(q, atoms.col("type"), atoms.col("radius"))
            if hi is None:
                lo, hi = atoms.box[co.gradient_axis] - shift
            span = (float(lo), float(hi))
            length = float(atoms.lengths[co.flow_axis])
            xc = (np.arange(bins_x) + 0.5) * length / bins_x
            yc = lo + (np.arange(bins_y) + 0.5) * (hi - lo) / bins_y
            accs = [GridAccumulator(geo, k, dim, xc, yc) for k in kerns]
        particle_frames += len(atoms)
        dep = grid_deposits(geo, dim, atoms, contacts,
                            deposit.HAVE_NUMBA and particle_frames >= COMPILED_FROM)
        for acc in accs:
            acc.add_deposits(dep)
    if accs is None:
        raise DumpError(f"no frames between steps {window.start_step} and {window.end_step} "
                        f"in {atom_files[0].parent}")
    out = []
    for kern, acc in zip(kerns, accs, strict=True):
        meta = {"case": case.get("name"), "kernel": kern.name, "width": kern.width,
                "cutoff": kern.cutoff, "product_kernel": "psi(x) psi(y), x periodic",
                "frames": acc.frames, "axes": [co.labels[co.flow_axis],
                                               co.labels[co.gradient_axis]],
                "bins": [bins_x, bins_y], "span_y": list(span),
                "contact_quadrature_points": GAUSS_POINTS,
                "stress_source": "contact" if acc.have_contacts else None}
        if len(widths) > 1:
            meta["one_pass_widths"] = widths
        fields, block_values = acc.fields(with_blocks=True)
        meta.update(acc.block_info)
        item = (acc.xc, acc.yc, fields, meta, acc.x_averages)
        out.append(item + (block_values,) if blocks else item)
    return out


def grid_block_file(out):
    """Where the block values of the grid ``out`` go: ``<stem>_blocks.npz`` beside a ``.npz``
    grid, ``<stem>_blocks.csv.gz`` beside a ``.csv`` one."""
    from pathlib import Path

    out = Path(out)
    suffix = ".npz" if out.suffix == ".npz" else ".csv.gz"
    return out.with_name(f"{out.stem}_blocks{suffix}")


def write_grid_blocks(out, xc, yc, blocks: dict, meta: dict, axes=("x", "y")) -> dict:
    """Write each time block's fields ``blocks`` ({name: (blocks, bins_x, bins_y)}) beside the
    grid ``out`` (:func:`grid_block_file`), whole or not at all; returns its declaration for the
    grid's JSON ``block_values`` (the profiles' key names: ``file``, ``n_blocks``,
    ``block_frames``, ``fields``, and ``rows`` (CSV) or ``arrays`` (npz)). ``.npz``: arrays
    ``block_<field>`` (blocks, bins_x, bins_y) and the axes' centres; ``.csv.gz``: long format,
    columns ``block``, the two axes, the fields, block-major rows (block 0's bins in the grid's
    x-major order, then block 1's, ...), the grid's number format."""
    from granular_case.io import atomic_write

    from .pipeline import write_gzip_table

    path = grid_block_file(out)
    names = list(blocks)
    nb = int(meta.get("blocks", 0))
    xc, yc = np.asarray(xc, float), np.asarray(yc, float)
    for name in names:
        if blocks[name].shape != (nb, len(xc), len(yc)):
            raise ValueError(f"block values of {name}: shape {blocks[name].shape}, the grid "
                             f"has {nb} blocks of {len(xc)} x {len(yc)} bins")
    decl = {"file": path.name, "n_blocks": nb, "block_frames": meta.get("block_frames"),
            "fields": names}
    if path.suffix == ".npz":
        arrays = {axes[0]: xc, axes[1]: yc, **{f"block_{k}": v for k, v in blocks.items()}}
        atomic_write(path, lambda f: np.savez(f, **arrays), binary=True)
        decl["arrays"] = (f"block_<field>: (n_blocks, bins_x, bins_y); {axes[0]}, {axes[1]}: "
                          "the bin centres")
    else:
        gx, gy = np.meshgrid(xc, yc, indexing="ij")
        table = {"block": np.repeat(np.arange(nb), gx.size), axes[0]: np.tile(gx.ravel(), nb),
                 axes[1]: np.tile(gy.ravel(), nb),
                 **{k: np.asarray(v, float).reshape(-1) for k, v in blocks.items()}}
        write_gzip_table(path, table)
        decl["rows"] = ("block-major: block 0's bins in the grid's order (x-major), then "
                        "block 1's, ...")
    return decl


def write_grid(out, xc, yc, fields: dict, meta: dict, axes=("x", "y"), blocks=None):
    """``.npz`` (arrays x, y and each field (bins_x, bins_y)) or ``.csv`` (long format: one row
    per (x, y) bin), and ``<stem>.json`` with the metadata, each whole or not at all.
    ``blocks``: each time block's fields ({name: (blocks, bins_x, bins_y)}, as
    :meth:`GridAccumulator.fields` ``with_blocks`` gives them), written first beside the grid
    (:func:`write_grid_blocks`) and declared in the JSON's ``block_values``; the grid file is
    the same with or without them."""
    from pathlib import Path

    from granular_case.io import atomic_write, write_json, write_table_csv

    from .pipeline import FLOAT_FORMAT

    out = Path(out)
    if out.suffix not in GRID_SUFFIXES:
        raise DumpError(f"{out}: output must end in {' or '.join(GRID_SUFFIXES)}")
    out.parent.mkdir(parents=True, exist_ok=True)
    if blocks is not None:
        meta = dict(meta, block_values=write_grid_blocks(out, xc, yc, blocks, meta, axes))
    if out.suffix == ".csv":  # the field table's CSV format (x-major rows, %.10g, NaN empty)
        gx, gy = np.meshgrid(xc, yc, indexing="ij")
        table = {axes[0]: gx.ravel(), axes[1]: gy.ravel(),
                 **{k: v.ravel() for k, v in fields.items()}}
        atomic_write(out, lambda f: write_table_csv(f, table, FLOAT_FORMAT))
    else:
        atomic_write(out, lambda f: np.savez(f, **{axes[0]: xc, axes[1]: yc}, **fields),
                     binary=True)
    js = out.with_suffix(".json")
    write_json(js, meta)
    return out, js
