"""Coarse-grained profiles along the gradient axis of a flow (2D plane shear first; 3D ready).

Fields (docs/coarsegrain.md has the definitions, units and sign conventions):

* point fields, sum over flowing grains i of w_i psi(y - y_i) / A (A = cross-section):
  number density n (w = 1), mass density rho (w = m), solid fraction phi (w = grain area/volume),
  momentum density j_a (w = m v_a), kinetic sum K_ab (w = m v_a v_b);
* contact stress, sum over contacts c of f_a d_b (line integral of psi along the branch) / A
  (line_integral.py: definition, derivation, the two segment routes);
* per-atom virial stress (fallback), sum over all grains of W_ab psi(y - y_i) / A;
* gradients d rho/dy and d j_a/dy from the kernel derivative (never finite differences);
* the continuum fields of these sums (v, stresses, p, tau, mu, I, g, dv): fields.py.

Every sum is linear in its deposits: each frame's weights go onto a fine sub-grid (spacing
h = width / SUBGRID_PER_WIDTH, linear split: error O(h^2 psi''), tests/test_coarsegrain.py checks
it against the exact kernel sum) straight into its time block's sums (deposit.py); at the end of
the window the block sums are read through banded matrices of the kernel sampled at (bin - node)
distances, for the window mean and every block mean at once (bands.py; the CDF's constant tail
below a band is a running sum).
Several kernels (a width scan) share one pass: see :class:`ProfileAccumulator`.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from . import deposit
from .averaging import standard_error
from .bands import BandTiles, band_offsets
from .deposit import contact_rows, points
from .fields import from_profile_sums
from .geometry import ProfileGeometry
from .kernels import Kernel
from .line_integral import deposit_contact_stress
from .readers import (
    ATOM_COLUMNS_REQUIRED,
    CONTACT_COLUMNS_REQUIRED,
    VIRIAL_COLUMNS,
    DumpError,
    Frame,
)
from .streams import FrameBlocks, FrameSeries

# sub-grid nodes per kernel width: its error is <= 0.01 standard errors of the fields on the
# benchmark's plane shear (benchmarks/subgrid_error.py, docs/coarsegrain.md "Numerics")
SUBGRID_PER_WIDTH = 20
# particle-frames of a window from which its deposits go through the compiled (numba) primitives:
# below it numpy is faster end to end, numba's import and first dispatch costing about a second
# (benchmarks/README.md "Start-up": the measured break-even)
COMPILED_FROM = 1_000_000


@dataclass
class SubGrid:
    """Nodes s_k = origin + k * spacing, k = 0 .. size - 1, along the profile coordinate."""

    origin: float
    spacing: float
    size: int

    @property
    def nodes(self) -> np.ndarray:
        return self.origin + self.spacing * np.arange(self.size)

    @property
    def end(self) -> float:
        return self.origin + self.spacing * (self.size - 1)

    def deposit(self, pos: np.ndarray, weights: np.ndarray, clip: bool = False) -> np.ndarray:
        """(size, channels) node weights of (rows, channels) ``weights``: each weight split
        linearly between its two nodes (the reference the deposit primitives are tested
        against: a plain ``np.add.at``).

        Positions off the grid are dropped (their kernel weight is zero on every bin) unless
        ``clip``, which moves them to the end node (right for CDF deposits: C is constant there).
        """
        weights = np.asarray(weights, dtype=float)
        weights = weights.reshape(len(pos), weights.shape[1] if weights.ndim == 2 else 1)
        out = np.zeros((self.size, weights.shape[1]))
        t = (np.asarray(pos, dtype=float) - self.origin) / self.spacing
        if clip:
            t = np.clip(t, 0.0, self.size - 1.0)
        keep = (t >= 0) & (t <= self.size - 1.0)
        t, weights = t[keep], weights[keep]
        k = np.minimum(np.floor(t).astype(np.int64), self.size - 2)
        np.add.at(out, k, (1.0 - (t - k))[:, None] * weights)
        np.add.at(out, k + 1, (t - k)[:, None] * weights)
        return out


def coarsened(grid: SubGrid, every: int, first: int = 0) -> SubGrid:
    """The sub-grid of the nodes ``first``, ``first + every``, ... of ``grid``, reaching at least
    to its end."""
    return SubGrid(grid.origin + first * grid.spacing, grid.spacing * every,
                   -(-(grid.size - 1 - first) // every) + 1)


def restrict(x: np.ndarray, every: int, first: int = 0, use_compiled: bool = False) -> np.ndarray:
    """Deposits x (nodes, ...) on a sub-grid, moved onto :func:`coarsened` (``every``-th nodes
    from ``first``): the deposit at fine node first + j every + i (0 <= i < every) is split
    linearly between coarse nodes j and j + 1, (1 - i / every) and i / every; the ``first``
    nodes below coarse node 0 are added to it. The coarse nodes being fine nodes, the coarse hat
    functions are linear between fine nodes, so this equals depositing every weight straight
    onto the coarse sub-grid (exactly, for positions on it; below it, as clipped there)."""
    if every == 1 and first == 0:
        return x
    out = np.zeros((-(-(x.shape[0] - 1 - first) // every) + 1,) + x.shape[1:])
    if use_compiled and deposit.restrict_columns(x, every, first, out, True):  # one pass
        return out
    out[0] += x[:first].sum(axis=0)
    for i in range(every):
        xi = x[first + i::every]
        if i == 0:
            out[:len(xi)] += xi
        else:
            out[:len(xi)] += (1.0 - i / every) * xi
            out[1:len(xi) + 1] += (i / every) * xi
    return out


def exact_point_sum(kernel: Kernel, bins, pos, weights, derivative=False):
    """Reference: sum_i w_i psi(bin - y_i) evaluated directly (O(N bins); for tests)."""
    u = np.asarray(bins)[:, None] - np.asarray(pos)[None, :]
    psi = kernel.derivative(u) if derivative else kernel.value(u)
    return psi @ np.asarray(weights, dtype=float)


def _sym_pairs(dim: int):
    return [(a, b) for a in range(dim) for b in range(a, dim)]


class Layout:
    """Deposit channels of a window: flowing grains, virial (all grains), contact points, CDF."""

    def __init__(self, comps: str, flow: int, flow_power: int, virial: bool, contacts: bool,
                 spin: bool = False):
        dim = len(comps)
        self.grains = ["n", "m", "vol"] + [f"j{c}" for c in comps]
        if flow_power:
            self.grains.append("jf")  # m v_flow / q^flow_power
        self.grains += [f"K{comps[a]}{comps[b]}" for a, b in _sym_pairs(dim)]
        self.spin = spin
        if spin:
            self.grains += ["inertia", "spin"]  # m r^2 and m r^2 omega_n (grain spin)
        self.virial = [f"w{comps[a]}{comps[b]}" for a, b in _sym_pairs(dim)] if virial else []
        pairs = [a + b for a in comps for b in comps]
        self.contact = [f"c{p}" for p in pairs] if contacts else []
        self.point = self.grains + self.virial + self.contact  # value-kernel channels
        self.cdf = list(self.contact)
        self.flow_name = "jf" if flow_power else f"j{comps[flow]}"
        g, v, c = len(self.grains), len(self.virial), len(self.contact)
        self.sl_grains = slice(0, g)
        self.sl_virial = slice(g, g + v)
        self.sl_point_c = slice(g + v, g + v + c)
        self.sl_cdf = slice(g + v + c, g + v + 2 * c)
        self.width = g + v + 2 * c
        self.index = {name: i for i, name in enumerate(self.point)}
        self.grad = [self.index["m"], self.index[self.flow_name]]


class ProfileAccumulator:
    """Per-frame deposits of one window, summed in time blocks; fields at the end.

    ``kernel``: one kernel, or several (a width scan): the deposits do not depend on the kernel
    but for the sub-grid spacing (finest width / SUBGRID_PER_WIDTH), the sub-grid's reach (the
    largest cutoff) and the segment length below which contacts go through point quadrature (the
    smallest ``quadrature_below * width``), so one pass over the frames serves every kernel given
    here (``fields(bins, kernel)``); each kernel's fields then carry the error bounds of its own
    single-kernel pass or smaller (docs/coarsegrain.md "Width scan").
    ``quadrature_dy`` overrides that segment length (> 0; tiny: nearly all through the CDF; used by
    benchmarks/segment_rule_error.py to measure both routes).
    ``compiled``: the deposit primitives' implementation (deposit.py): numba loops (True), numpy
    (False), or None (default): numpy until the window has seen :data:`COMPILED_FROM`
    particle-frames, then the compiled loops where numba is installed (a small run never pays
    numba's import and first dispatch).
    """

    def __init__(self, geometry: ProfileGeometry, kernel: Kernel | Sequence[Kernel], dim: int,
                 *, grid_lo: float, grid_hi: float, max_blocks: int = 32,
                 quadrature_dy: float | None = None, compiled: bool | None = None):
        self.kernels = (kernel,) if isinstance(kernel, Kernel) else tuple(kernel)
        if not self.kernels or not all(isinstance(k, Kernel) for k in self.kernels):
            raise ValueError(f"kernel: need a Kernel or a non-empty sequence of them, got "
                             f"{kernel!r}")
        self.geo, self.kernel, self.dim = geometry, self.kernels[0], dim
        self.coords = geometry.coords(dim)
        self.comps = self.coords.components(dim)
        finest = min(k.width for k in self.kernels)
        reach = max(k.cutoff for k in self.kernels)
        if quadrature_dy is None:  # the kernels' own threshold (docs/coarsegrain.md, "Numerics")
            quadrature_dy = min(max(k.quadrature_below * k.width, 1e-9 * k.width)
                                for k in self.kernels)
        elif not quadrature_dy > 0:  # a zero-length segment needs the point rule
            raise ValueError(f"quadrature_dy {quadrature_dy!r}: need a number > 0")
        self.quadrature_dy = float(quadrature_dy)
        self._compiled_choice, self._compiled, self._particle_frames = compiled, False, 0
        h = finest / SUBGRID_PER_WIDTH
        # a wider kernel's fields are taken on every m-th node (m = floor(w / finest): spacing
        # w/40 .. w/20, never coarser than its own pass), the deposits restricted onto them
        every = {id(k): max(1, int(math.floor(k.width / finest * (1 + 1e-12))))
                 for k in self.kernels}
        # nodes on the lattice grid_lo + k h, k from -(reach / h + 2 m): the finest kernel's
        # nodes do not depend on which wider kernels share the pass, and every kernel's
        # (coarsened) nodes lie on grid_lo + k m h, as in a pass of its own
        pad = int(math.ceil(reach / h - 1e-9)) + 2 * max(every.values())
        self._every = {key: (m, pad % m) for key, m in every.items()}
        lo = grid_lo - pad * h
        size = int(math.ceil((grid_hi - grid_lo) / h - 1e-9)) + 2 * pad + 1
        self.grid = SubGrid(lo, h, size)
        self.sums = FrameBlocks(max_blocks)  # deposits go straight into the block sums
        self.series = FrameSeries()  # small per-frame scalars for the autocorrelation (bounded)
        # running sums (nothing here grows with the number of frames): span edges and gap over
        # the frames that have both edges, the high wall's mean flow velocity, first/last step
        self.edge_frames = 0
        self._lo_sum = self._hi_sum = self._gap_sum = 0.0
        self.wall_frames = 0
        self._wall_v_sum = 0.0
        self.first_step: int | None = None
        self.last_step: int | None = None
        self.have_contacts = None
        self.have_virial = None
        self.have_spin = None
        self.layout: Layout | None = None
        self.grain_d = None
        self.rho_s = None
        self._band_cache: dict = {}
        self._columns_cache = None

    # window means of the per-frame geometry (None without frames that have them)
    @property
    def lo_edge_mean(self) -> float | None:
        return self._lo_sum / self.edge_frames if self.edge_frames else None

    @property
    def hi_edge_mean(self) -> float | None:
        return self._hi_sum / self.edge_frames if self.edge_frames else None

    @property
    def gap_mean(self) -> float | None:
        return self._gap_sum / self.edge_frames if self.edge_frames else None

    @property
    def wall_v_mean(self) -> float | None:
        return self._wall_v_sum / self.wall_frames if self.wall_frames else None

    # ---------------------------------------------------------------- per frame
    def _use_compiled(self, grains: int) -> bool:
        """Whether this frame's deposits go through the compiled primitives (``compiled``)."""
        if not self._compiled:
            self._particle_frames += grains
            choice = self._compiled_choice
            self._compiled = (choice if choice is not None else
                              deposit.HAVE_NUMBA and self._particle_frames >= COMPILED_FROM)
        return self._compiled

    def add(self, atoms: Frame, contacts: Frame | None) -> None:
        """Deposit one frame into its time block, the same route for every coordinate system:
        the frame's span and origin shift (geometry.edges), the contact id check, then the
        grains' weights through the point deposit (:meth:`_grains`) and the contacts' f_a d_b
        through the segment deposit (:meth:`_contacts`), numpy or compiled
        (:meth:`_use_compiled`)."""
        atoms.require(ATOM_COLUMNS_REQUIRED)
        g, dim, co = self.geo, self.dim, self.coords
        has_virial = atoms.has(*VIRIAL_COLUMNS)
        spin_col = "omega" + "xyz"[co.spin_axis(dim)]
        has_spin = atoms.has(spin_col)
        if self.layout is None:
            self.have_virial, self.have_contacts = has_virial, contacts is not None
            self.have_spin = has_spin
            self.layout = Layout(self.comps, co.flow_axis, co.flow_power, has_virial,
                                 contacts is not None, has_spin)
        elif has_virial != self.have_virial:
            raise DumpError(f"{atoms.source}: frame step {atoms.step}: per-atom virial columns "
                            "present in some frames only")
        elif has_spin != self.have_spin:
            raise DumpError(f"{atoms.source}: frame step {atoms.step}: column '{spin_col}' "
                            "present in some frames only")
        elif (contacts is not None) != self.have_contacts:
            raise DumpError(f"{atoms.source}: frame step {atoms.step}: contact frames for some "
                            "atom frames only")
        # every column the frame's deposits read, contiguous rows of one block (one pass over a
        # binary frame's rows): the grains' (radius, mass, v, [spin]), the virial, the others
        grain_cols = ["radius", "mass", *("v" + "xyz"[a] for a in range(dim)),
                      *([spin_col] if has_spin else [])]
        names = dict(zip(_virial_pairs(), VIRIAL_COLUMNS, strict=True))
        virial_cols = [names[p] for p in _sym_pairs(dim)] if has_virial else []
        block = atoms.block(dict.fromkeys([*grain_cols, *virial_cols, "type",
                                           "xyz"[co.gradient_axis], *co.frame_columns]))
        ng = len(grain_cols)
        typ, radius = atoms.col("type"), atoms.col("radius")
        fr = co.frame(atoms, dim)
        shift, lo, hi = g.edges(fr.q, typ, radius)
        origin = self.grid.origin + shift  # q - shift is the profile coordinate
        iflow = np.flatnonzero(typ == g.flowing_type)
        if not iflow.size:
            raise DumpError(f"{atoms.source}: frame step {atoms.step}: no flowing grains "
                            f"(type {g.flowing_type})")
        wall_v = None
        ihigh = np.flatnonzero(typ == g.high_wall_type)
        if ihigh.size and not g.surface:
            vh = block[2:2 + dim].take(ihigh, axis=1)
            wall_v = float((vh if fr.box_basis else fr.vectors(vh, ihigh))[co.flow_axis].mean())
        # contacts are checked before anything is deposited: a bad frame leaves no partial sums
        use = self._use_compiled(len(atoms))
        rows1 = (checked_contact_rows(atoms, contacts, use) if contacts is not None
                 else None)
        out = self.sums.target((self.grid.size, self.layout.width))  # this frame's block sums
        totals = [hi - lo if lo is not None and hi is not None else 0.0]
        totals += self._grains(block[:ng].take(iflow, axis=1),
                               block[ng:ng + len(virial_cols)], out, fr, origin, iflow,
                               has_spin, contacts is None, use)
        if rows1 is not None:
            totals += self._contacts(contacts, out, fr, origin, rows1, use)
        self.sums.commit()
        self.series.append(totals)
        if lo is not None and hi is not None:
            self.edge_frames += 1
            self._lo_sum += lo
            self._hi_sum += hi
            self._gap_sum += hi - lo
        if wall_v is not None:
            self.wall_frames += 1
            self._wall_v_sum += wall_v
        if self.first_step is None:
            self.first_step = atoms.step
        self.last_step = atoms.step

    def _first_grains(self, r, m):
        if self.grain_d is None:
            vol = np.pi * r**2 if self.dim == 2 else 4.0 / 3.0 * np.pi * r**3
            self.grain_d = float(2 * r.mean())
            self.rho_s = float(m.sum() / vol.sum())

    def _grains(self, cols, virial, out, fr, origin, iflow, has_spin, want_virial_totals, use):
        """Point deposits of the grains' weights (flowing grains: n, m, vol, m v_a, [m v_flow /
        q^flow_power], m v_a v_b (a <= b), [m r^2, m r^2 omega_n]; every grain: minus the
        per-atom virial, compressive positive), at the grains' profile coordinate, in the
        local basis of the coordinates; returns the per-frame totals (sum m v_flow, sum m v.v
        [, the virial sums]). ``cols``: the flowing grains' radius, mass, v_a [, spin] (rows);
        ``virial``: every grain's per-atom virial (a <= b), tensile positive (LAMMPS)."""
        dim, co, lay, grid = self.dim, self.coords, self.layout, self.grid
        r, m = cols[0], cols[1]
        self._first_grains(r, m)
        v = cols[2:2 + dim] if fr.box_basis else fr.vectors(cols[2:2 + dim], iflow)
        qf = fr.q[iflow]
        w = np.empty((len(lay.grains), iflow.size))  # channel-major weights
        w[0], w[1] = 1.0, m
        w[2] = np.pi * r**2 if dim == 2 else 4.0 / 3.0 * np.pi * r**3
        mv = w[3:3 + dim]
        np.multiply(m, v, out=mv)
        col = 3 + dim
        if co.flow_power:  # (q, unshifted: the cylindrical coordinates have no shift)
            w[col] = mv[co.flow_axis] / qf**co.flow_power
            col += 1
        diag = []
        for a, b in _sym_pairs(dim):
            np.multiply(mv[a], v[b], out=w[col])
            if a == b:
                diag.append(col)
            col += 1
        if has_spin:  # (the spin axis is normal to the profile plane: the same in every basis)
            np.multiply(m * r, r, out=w[col])
            np.multiply(w[col], cols[2 + dim], out=w[col + 1])
        scale = fr.scale
        points(out, lay.sl_grains.start, origin, grid.spacing, qf, w, scale, False, use)
        totals = [float(mv[co.flow_axis].sum()), float(w[diag].sum())]
        if len(virial):
            # LAMMPS writes minus the virial (tensile-positive); compressive-positive is -value
            wv = -virial
            if not fr.box_basis:
                t = np.empty((dim, dim, len(fr.q)))
                for i, (a, b) in enumerate(_sym_pairs(dim)):
                    t[a, b] = t[b, a] = wv[i]
                t = fr.tensors(t, slice(None))
                wv = np.stack([t[a, b] for a, b in _sym_pairs(dim)])
            points(out, lay.sl_virial.start, origin, grid.spacing, fr.q, wv, scale, False, use)
            if want_virial_totals:
                totals += [float(x) for x in wv.sum(axis=1)]
        return totals

    def _contacts(self, contacts, out, fr, origin, rows1, use):
        """Segment deposits of the contact stress (:func:`.line_integral.deposit_contact_stress`)
        from the coordinates' branch nodes and f_a d_b; returns sum_c f_a d_b (dim^2)."""
        dim, lay, grid = self.dim, self.layout, self.grid
        df = contacts.block([p + a for p in "df" for a in "xyz"[:dim]])
        q1, q2, qa, qb, fd = fr.contacts(fr.q[rows1], rows1, df[:dim], df[dim:])
        deposit_contact_stress(out, lay.sl_point_c.start, lay.sl_cdf.start, origin,
                               grid.spacing, q1, q2, qa, qb, fd, self.quadrature_dy, fr.scale,
                               use)
        return [float(x) for x in fd.sum(axis=1)]

    def read_spacings(self, kernel: Kernel) -> tuple[float, float]:
        """(node spacing of ``kernel``'s point fields, of its CDF part): m h and h, m = 1 but
        for the wider kernels of a width scan (:meth:`_raw`)."""
        return self._every[id(kernel)][0] * self.grid.spacing, self.grid.spacing

    # ---------------------------------------------------------------- at the end
    def fields(self, bins: np.ndarray, kernel: Kernel | None = None, with_blocks: bool = False):
        """(mean columns, error columns, block info) on the bin centres ``bins``, for ``kernel``
        (one of the accumulator's kernels; default the first). ``with_blocks``: a fourth item,
        every column's values in each time block (name -> (blocks, bins)), the values whose
        spread gives the errors (written beside the table: docs/contracts.md "Field table")."""
        if kernel is None:
            kernel = self.kernel
        elif not any(kernel is k for k in self.kernels):
            raise ValueError(f"kernel {kernel.name} w = {kernel.width:g}: not one of this "
                             "accumulator's kernels (" + ", ".join(
                                 f"{k.name} w = {k.width:g}" for k in self.kernels) + ")")
        if self.sums.frames == 0:
            raise DumpError("no frames in the averaging window")
        bins = np.asarray(bins, dtype=float)
        # (on a coarsened sub-grid, the deposits clipped to the end nodes, or below its first
        # node, are moved onto its end nodes: those must be beyond every band)
        margin = (self._every[id(kernel)][0] - 1) * self.grid.spacing
        lo, hi = self.grid.origin + margin, self.grid.end - margin
        if bins.min() - kernel.cutoff < lo or bins.max() + kernel.cutoff > hi:
            raise DumpError(f"bins [{bins.min():.3f}, {bins.max():.3f}] reach beyond the sub-grid "
                            f"[{lo:.3f}, {hi:.3f}] set from the first "
                            "frame; the wall moved too far")
        length, tau, enough = self.series.block_length(self.sums.frames)
        if not enough:
            warnings.warn(f"averaging window of {self.sums.frames} frames holds fewer than 5 "
                          f"blocks of 3 tau_int ({tau:.1f} frames): errors may be underestimated",
                          stacklevel=2)
        raw, nblocks = self._raw(bins, length, kernel)
        derived = self._derive(raw, bins)  # every column (1 + blocks, bins): mean, then blocks
        mean = {k: v[0] for k, v in derived.items()}
        if nblocks:  # one standard_error call over all columns: (blocks, columns, bins)
            keys = list(derived)
            se = standard_error(np.stack([derived[k][1:] for k in keys], axis=1))
            err = dict(zip(keys, se, strict=True))
        else:
            err = {k: np.full_like(mean[k], np.nan) for k in mean}
        info = {"tau_int_frames": tau, "block_frames": max(length, self.sums.block_len),
                "blocks": nblocks}
        if with_blocks:
            return mean, err, info, {k: v[1:] for k, v in derived.items()}
        return mean, err, info

    def _bands(self, bins: np.ndarray, kern: Kernel, grid: SubGrid, kinds: str):
        """(kernel samples on every bin's band of nodes of ``grid``: [value, gradient] for
        ``kinds`` "point", [CDF] for "cdf", all three for "all"; band starts; their dense tiles):
        cached per kernel, grid and kinds for repeated calls with the same bins."""
        key = (id(kern), grid.origin, grid.spacing, grid.size, kinds)
        cached = self._band_cache.get(key)
        if cached is not None and cached[0] == bins.tobytes():
            return cached[1]
        start, u = band_offsets(bins, grid.origin, grid.spacing, grid.size,
                                kern.cutoff + 2 * grid.spacing)
        vals = [] if kinds == "cdf" else list(kern.node_samples(u, grid.spacing))
        if kinds != "point":
            vals.append(kern.cdf(u))
        bands = (vals, start, BandTiles(vals, start))
        self._band_cache[key] = (bins.tobytes(), bands)
        return bands

    def _columns(self, length: int):
        """(point (nodes, 1 + groups, channels), gradient (nodes, 1 + groups, 2), CDF (nodes,
        1 + groups, channels), CDF running sums along the nodes (nodes + 1, ...), groups): the
        window mean (k = 0) and the means of consecutive complete groups of blocks of ``length``
        frames (a trailing partial block is left out) of the deposits, node-major; the same for
        every kernel, so cached for the frames summed so far."""
        key = (self.sums.frames, length)
        if self._columns_cache is not None and self._columns_cache[0] == key:
            return self._columns_cache[1]
        lay, grid, sums = self.layout, self.grid, self.sums
        npt = len(lay.point)
        group = max(1, math.ceil(length / sums.block_len))
        if self._compiled:  # node-major columns in one compiled pass
            stored = sums.blocks
            ngroups = len(stored) // group
            partial = sums.target((grid.size, lay.width))
            xv, xg, xc, prefix = deposit.group_columns(stored, partial, sums.frames, group,
                                                       ngroups, group * sums.block_len, npt,
                                                       lay.grad)
        else:  # numpy: (1 + blocks, nodes, ch) -> (nodes, 1 + blocks, ch)
            deps = np.concatenate([sums.mean()[None], sums.block_means(length)])
            ngroups = len(deps) - 1
            x = deps.transpose(1, 0, 2)
            xv = np.ascontiguousarray(x[:, :, :npt])
            xg = np.ascontiguousarray(x[:, :, lay.grad])
            xc = np.ascontiguousarray(x[:, :, lay.sl_cdf])
            prefix = None
        out = (xv, xg, xc, prefix, ngroups)
        self._columns_cache = (key, out)
        return out

    def _raw(self, bins: np.ndarray, length: int, kernel: Kernel):
        """(raw sums: name -> (1 + blocks, bins), number of blocks): the bin values of the window
        mean (row 0) and of the block means (:meth:`_columns`), banded products for all of them
        at once. The point deposits are read on the kernel's (possibly coarsened) sub-grid; the
        CDF deposits always on the finest: a wider kernel of a width scan gets, through the
        CDF, the segments between the finest kernel's quadrature threshold and its own, whose
        1 / (y1 - y2) would amplify the coarse spacing's interpolation error (docs/coarsegrain.md
        "Width scan")."""
        lay = self.layout
        every, first = self._every[id(kernel)]
        grid = coarsened(self.grid, every, first)
        xv, xg, xc, prefix, ngroups = self._columns(length)
        if every > 1:
            xv, xg = (restrict(x, every, first, self._compiled) for x in (xv, xg))
        if prefix is None and lay.cdf:  # the CDF's constant tail below a band: running sums
            prefix = np.concatenate([np.zeros((1,) + xc.shape[1:]), np.cumsum(xc, axis=0)])
        nbins, nblk = len(bins), 1 + ngroups
        if every == 1:  # one set of bands for all the products
            point_bands = cdf_bands = self._bands(bins, kernel, grid,
                                                  "all" if lay.cdf else "point")
        else:
            point_bands = self._bands(bins, kernel, grid, "point")
            cdf_bands = self._bands(bins, kernel, self.grid, "cdf") if lay.cdf else None

        def apply(bands, which, x, size):  # (nodes, 1 + blocks, ch) -> (ch, 1 + blocks, bins)
            prod = bands[2].apply(which, x.reshape(size, -1))  # BLAS on dense tiles
            return prod.reshape(nbins, nblk, -1).transpose(2, 1, 0)

        vals = apply(point_bands, 0, xv, grid.size)
        grads = apply(point_bands, 1, xg, grid.size)
        if lay.cdf:
            which = 2 if every == 1 else 0
            cdfv = apply(cdf_bands, which, xc, self.grid.size)
            cdfv += prefix[cdf_bands[1]].transpose(2, 1, 0)
        else:
            cdfv = np.zeros((0, nblk, nbins))
        raw = {name: vals[i] for name, i in lay.index.items()}
        for i, name in enumerate(lay.cdf):
            raw[name] = raw[name] + cdfv[i]
        raw["grad_m"], raw["grad_f"] = grads[0], grads[1]
        return raw, ngroups

    def _derive(self, raw: dict[str, np.ndarray], bins: np.ndarray) -> dict[str, np.ndarray]:
        """Continuum fields of (block or window) means of the raw profiles
        (:func:`.fields.from_profile_sums`)."""
        return from_profile_sums(raw, bins, self.coords, self.comps, self.layout.flow_name,
                              spin=self.have_spin, contacts=self.have_contacts,
                              virial=self.have_virial, grain_d=self.grain_d, rho_s=self.rho_s)


def checked_contact_rows(atoms: Frame, contacts: Frame, use_compiled=None) -> np.ndarray:
    """Atom rows of the first grain of each contact, after the checks (required columns, known
    ids, no duplicate pairs); shared by the profiles and the 2D grids."""
    contacts.require(CONTACT_COLUMNS_REQUIRED)
    rows1, status = contact_rows(atoms.col("id"), contacts.col("id1"), contacts.col("id2"),
                                 use_compiled)
    if status:
        raise contact_error(atoms, contacts, status)
    return rows1


def contact_error(atoms: Frame, contacts: Frame, status: int) -> DumpError:
    """The error of a failed contact id check (:func:`.deposit.contact_rows` status 1 or 2)."""
    if status == 1:
        return DumpError(f"{contacts.source}: frame step {contacts.step}: contact with an atom "
                         f"id that is not in {atoms.source}")
    return DumpError(f"{contacts.source}: frame step {contacts.step}: a contact pair is "
                     "listed twice (newton_pair off?); each pair must appear once")


def _virial_pairs():
    return [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)]

