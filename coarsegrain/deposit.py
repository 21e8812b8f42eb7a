"""Per-frame scatter of weights onto the profile sub-grid (the hot path of profile.py).

Two interchangeable back ends with the same arithmetic (results agree to roundoff;
tests/test_coarsegrain.py::test_deposit_backends_agree):

* numba (used when ``import numba`` works): one compiled loop per call that adds straight into
  the frame's block-sum rows, no temporaries; contacts in ONE fused loop (Simpson's three point
  deposits for short segments, the two CDF deposits for long ones, all channels at once);
* numpy (fallback, or ``COARSEGRAIN_NUMPY=1``): a sparse (rows x nodes) CSR with two entries per
  row, transposed, times the (rows x channels) weights (an O(N) scatter-add, no sort).

Linear deposits: a weight at fractional node coordinate t = (y - origin) / h goes to nodes
k = min(floor t, size - 2) and k + 1 with fractions 1 - (t - k) and t - k. Point deposits off the
grid are dropped (psi = 0 on every bin there); CDF deposits are clipped to the end nodes (C is
constant beyond them). Every deposit is multiplied by ``scale`` (1 / cross-section).
"""

from __future__ import annotations

import os

import numpy as np
from scipy import sparse

try:  # pragma: no cover - exercised where numba is installed
    if os.environ.get("COARSEGRAIN_NUMPY"):
        raise ImportError
    import numba
except ImportError:  # pragma: no cover
    numba = None

HAVE_NUMBA = numba is not None


# ------------------------------------------------------------------------------------- numpy
def _np_scatter(out, col, origin, inv_h, pos, weights, scale, clip):
    size = out.shape[0]
    t = (np.asarray(pos, dtype=float) - origin) * inv_h
    top = size - 1.0
    if clip:
        np.clip(t, 0.0, top, out=t)
    else:
        inside = (t >= 0.0) & (t <= top)
        if not inside.all():
            t, weights = t[inside], weights[inside]
    k = np.minimum(t.astype(np.int64), size - 2)
    frac = t - k
    n = len(k)
    data = np.empty(2 * n)
    data[0::2], data[1::2] = (1.0 - frac) * scale, frac * scale
    idx = np.empty(2 * n, dtype=np.int64)
    idx[0::2], idx[1::2] = k, k + 1
    interp = sparse.csr_matrix((data, idx, np.arange(0, 2 * n + 1, 2)), shape=(n, size))
    out[:, col:col + weights.shape[1]] += interp.T @ weights


def _np_contacts(out, cpt, ccdf, origin, inv_h, q1, q2, qm, fd, thresh, scale):
    dq = q1 - q2
    short = np.abs(dq) < thresh
    # Simpson's rule on short segments: weights 1/6, 4/6, 1/6 at q2, midpoint, q1
    qs = fd[short] * (1.0 / 6.0)
    _np_scatter(out, cpt, origin, inv_h, np.concatenate([q2[short], qm[short], q1[short]]),
                np.concatenate([qs, 4.0 * qs, qs]), scale, False)
    # CDF route on long segments: +fd/dq at q2, -fd/dq at q1
    long_ = ~short
    ql = fd[long_] / dq[long_, None]
    _np_scatter(out, ccdf, origin, inv_h, np.concatenate([q2[long_], q1[long_]]),
                np.concatenate([ql, -ql]), scale, True)


# ------------------------------------------------------------------------------------- numba
if HAVE_NUMBA:  # pragma: no cover - compiled code is not traced by coverage
    @numba.njit(cache=True, nogil=True, inline="always")
    def _nb_node(size, origin, inv_h, y, clip):
        """(k, frac): y lies at fraction frac between sub-grid nodes k and k + 1; y outside the
        grid goes to its end node (clip) or gives k = -1."""
        top = size - 1.0
        t = (y - origin) * inv_h
        if clip:
            t = min(max(t, 0.0), top)
        elif not (t >= 0.0 and t <= top):
            return -1, 0.0
        k = min(int(t), size - 2)
        return k, t - k

    @numba.njit(cache=True, nogil=True, inline="always")
    def _nb_point(out, col, origin, inv_h, y, w, i, factor, clip):
        """Add factor * w[i, :] at position y (linear split) into out[:, col:]."""
        k, frac = _nb_node(out.shape[0], origin, inv_h, y, clip)
        if k < 0:
            return
        a = (1.0 - frac) * factor
        b = frac * factor
        lo = out[k]
        hi = out[k + 1]
        for c in range(w.shape[1]):
            lo[col + c] += a * w[i, c]
            hi[col + c] += b * w[i, c]

    @numba.njit(cache=True, nogil=True)
    def _nb_scatter(out, col, origin, inv_h, pos, w, scale, clip):
        for i in range(pos.shape[0]):
            _nb_point(out, col, origin, inv_h, pos[i], w, i, scale, clip)

    @numba.njit(cache=True, nogil=True)
    def _nb_contacts(out, cpt, ccdf, origin, inv_h, q1, q2, qm, fd, thresh, scale):
        # Simpson: (fd / 6) at q2 and q1, 4 (fd / 6) at qm; CDF: +-(fd / dq) at q2, q1
        sixth = scale * (1.0 / 6.0)
        for i in range(q1.shape[0]):
            dq = q1[i] - q2[i]
            if abs(dq) < thresh:
                _nb_point(out, cpt, origin, inv_h, q2[i], fd, i, sixth, False)
                _nb_point(out, cpt, origin, inv_h, qm[i], fd, i, 4.0 * sixth, False)
                _nb_point(out, cpt, origin, inv_h, q1[i], fd, i, sixth, False)
            else:
                _nb_point(out, ccdf, origin, inv_h, q2[i], fd, i, scale / dq, True)
                _nb_point(out, ccdf, origin, inv_h, q1[i], fd, i, -scale / dq, True)


    @numba.njit(cache=True, nogil=True, inline="always")
    def _nb_point_t(out, col, origin, inv_h, y, fd, factor, clip):
        """_nb_point for a tuple ``fd`` (its length is known at compile time: the channel loop
        is unrolled and kept in registers)."""
        k, frac = _nb_node(out.shape[0], origin, inv_h, y, clip)
        if k < 0:
            return
        a = (1.0 - frac) * factor
        b = frac * factor
        for c in range(len(fd)):
            out[k, col + c] += a * fd[c]
            out[k + 1, col + c] += b * fd[c]

    @numba.njit(cache=True, nogil=True, inline="always")
    def _nb_segment(out, cpt, ccdf, origin, inv_h, y1, dq, fd, thresh, scale, sixth):
        """One contact segment q2 = y1 - dq -> y1 of weights ``fd`` (tuple): Simpson point
        deposits (short) or the two CDF deposits (long), as _nb_contacts."""
        y2 = y1 - dq
        if abs(y1 - y2) < thresh:
            _nb_point_t(out, cpt, origin, inv_h, y2, fd, sixth, False)
            _nb_point_t(out, cpt, origin, inv_h, y1 - 0.5 * dq, fd, 4.0 * sixth, False)
            _nb_point_t(out, cpt, origin, inv_h, y1, fd, sixth, False)
        else:
            dd = y1 - y2
            _nb_point_t(out, ccdf, origin, inv_h, y2, fd, scale / dd, True)
            _nb_point_t(out, ccdf, origin, inv_h, y1, fd, -scale / dd, True)

    @numba.njit(cache=True, nogil=True)
    def _nb_fd_sums(d, f, sums):
        """sums[a * dim + b] += sum_c f_a d_b (sequential over the contacts)."""
        dim = len(d)
        for a in range(dim):
            for b in range(dim):
                fa, db = f[a], d[b]
                s = 0.0
                for i in range(fa.shape[0]):
                    s += fa[i] * db[i]
                sums[a * dim + b] += s

    @numba.njit(cache=True, nogil=True)
    def _nb_contacts_cartesian2(out, cpt, ccdf, origin, inv_h, q1, d, f, axis, thresh, scale,
                                sums):
        """As _nb_contacts for a box-axis coordinate of a 2D frame, from the branch d and force f
        columns (tuples of 1D arrays): dq = d_axis, q2 = q1 - dq, qm = q1 - dq / 2,
        fd_ab = f_a d_b (cartesian.CartesianFrame.contacts, fused); adds sum_c fd_ab to
        ``sums``."""
        sixth = scale * (1.0 / 6.0)
        d0, d1, f0, f1, dq_ = d[0], d[1], f[0], f[1], d[axis]
        for i in range(q1.shape[0]):
            fd = (f0[i] * d0[i], f0[i] * d1[i], f1[i] * d0[i], f1[i] * d1[i])
            _nb_segment(out, cpt, ccdf, origin, inv_h, q1[i], dq_[i], fd, thresh, scale, sixth)
        _nb_fd_sums(d, f, sums)

    @numba.njit(cache=True, nogil=True)
    def _nb_contacts_cartesian3(out, cpt, ccdf, origin, inv_h, q1, d, f, axis, thresh, scale,
                                sums):
        """_nb_contacts_cartesian2 for 3D frames (nine channels f_a d_b)."""
        sixth = scale * (1.0 / 6.0)
        d0, d1, d2, f0, f1, f2, dq_ = d[0], d[1], d[2], f[0], f[1], f[2], d[axis]
        for i in range(q1.shape[0]):
            fd = (f0[i] * d0[i], f0[i] * d1[i], f0[i] * d2[i],
                  f1[i] * d0[i], f1[i] * d1[i], f1[i] * d2[i],
                  f2[i] * d0[i], f2[i] * d1[i], f2[i] * d2[i])
            _nb_segment(out, cpt, ccdf, origin, inv_h, q1[i], dq_[i], fd, thresh, scale, sixth)
        _nb_fd_sums(d, f, sums)

    @numba.njit(cache=True, nogil=True)
    def _nb_grains_cartesian(out, cg, cv, origin, inv_h, scale, q, typ, ftype, mass, radius, v,
                             spin, has_spin, vir, has_vir, flow_axis, sums):
        """Grain channels (n, m, vol, j_a, K_ab (a <= b), [m r^2, m r^2 omega]) of the flowing
        grains at out[:, cg:] and the virial channels (minus ``vir``) of all grains at
        out[:, cv:], box components (profile.py's numpy route, fused); ``sums`` gets
        sum m v_flow, sum m v.v and the virial sums."""
        size = out.shape[0]
        top = size - 1.0
        dim = len(v)
        nv = len(vir)
        for i in range(q.shape[0]):
            flowing = typ[i] == ftype
            if not flowing and not has_vir:
                continue
            if flowing:
                m = mass[i]
                for a in range(dim):
                    mva = m * v[a][i]
                    if a == flow_axis:
                        sums[0] += mva
                    sums[1] += mva * v[a][i]
            if has_vir:
                for p in range(nv):
                    sums[2 + p] += -vir[p][i]
            t = (q[i] - origin) * inv_h
            if not (t >= 0.0 and t <= top):
                continue
            k = min(int(t), size - 2)
            frac = t - k
            wa = (1.0 - frac) * scale
            wb = frac * scale
            lo = out[k]
            hi = out[k + 1]
            if flowing:
                m = mass[i]
                r = radius[i]
                lo[cg] += wa
                hi[cg] += wb
                lo[cg + 1] += wa * m
                hi[cg + 1] += wb * m
                vol = np.pi * (r * r) if dim == 2 else 4.0 / 3.0 * np.pi * r**3
                lo[cg + 2] += wa * vol
                hi[cg + 2] += wb * vol
                c = cg + 3
                for a in range(dim):
                    x = m * v[a][i]
                    lo[c] += wa * x
                    hi[c] += wb * x
                    c += 1
                for a in range(dim):
                    mva = m * v[a][i]
                    for b in range(a, dim):
                        x = mva * v[b][i]
                        lo[c] += wa * x
                        hi[c] += wb * x
                        c += 1
                if has_spin:
                    inertia = m * r * r
                    lo[c] += wa * inertia
                    hi[c] += wb * inertia
                    x = inertia * spin[i]
                    lo[c + 1] += wa * x
                    hi[c + 1] += wb * x
            if has_vir:
                for p in range(nv):
                    x = -vir[p][i]
                    lo[cv + p] += wa * x
                    hi[cv + p] += wb * x


    @numba.njit(cache=True, nogil=True)
    def _nb_block_layout(stored, partial, inv_frames, group, ngroups, inv_block, npt, g0, g1,
                         panels, prefix):
        """Window mean and group means of the stored block sums, written as column panels.

        Column (c, k) of a node is channel c of mean k: k = 1 + g the sum of the ``group``
        stored blocks of group g / block_frames (sequential over the blocks, as numpy's
        ``reshape(...).sum(axis=1)``), k = 0 the window mean (the group sums, the blocks after
        the last whole group and the partial block) / frames, one pass over the stored block
        sums in tiles of 32 nodes (one add per stored value). The columns c * nb + k
        (nb = 1 + ngroups) of four ranges, point channels (c < npt), gradient channels g0 and
        g1, CDF channels (c >= npt), are cut into panels of 8 (zero-padded per range):
        panels[p, node, 0:8], p counted over the ranges in that order. prefix[n, j, k] = sum of
        column (npt + j, k) over the nodes < n."""
        nst, nodes, width = stored.shape
        nb = 1 + ngroups
        p_grad0 = (npt * nb + 7) // 8
        p_grad1 = p_grad0 + (nb + 7) // 8
        p_cdf = p_grad1 + (nb + 7) // 8
        tile = 32
        acc = np.empty((tile, nb, width))  # [:, 0]: the blocks after the last whole group
        prefix[0] = 0.0
        for n0 in range(0, nodes, tile):
            n1 = min(n0 + tile, nodes)
            acc[:] = 0.0
            for s in range(nst):
                g = min(s // group, ngroups) + 1
                if g > ngroups:
                    g = 0
                for n in range(n0, n1):
                    for c in range(width):
                        acc[n - n0, g, c] += stored[s, n, c]
            for n in range(n0, n1):  # the window mean from the group sums: column 0
                for c in range(width):
                    tot = 0.0
                    for k in range(1, nb):
                        tot += acc[n - n0, k, c]
                    acc[n - n0, 0, c] = tot + acc[n - n0, 0, c] + partial[n, c]
            for c in range(width):
                for k in range(nb):
                    if c < npt:
                        col = c * nb + k
                        p0 = 0
                    else:
                        col = (c - npt) * nb + k
                        p0 = p_cdf
                    pp, t = p0 + col // 8, col % 8
                    for n in range(n0, n1):
                        if k == 0:
                            v = acc[n - n0, 0, c] * inv_frames
                        else:
                            v = acc[n - n0, k, c] * inv_block
                        panels[pp, n, t] = v
                        if c == g0:
                            panels[p_grad0 + k // 8, n, k % 8] = v
                        if c == g1:
                            panels[p_grad1 + k // 8, n, k % 8] = v
                        if c >= npt:
                            prefix[n + 1, c - npt, k] = prefix[n, c - npt, k] + v

    @numba.njit(cache=True, nogil=True, inline="always")
    def _nb_band_panels(panels, p0, p1, start, vals, out, ncols):
        """out[i, 8 (p - p0) + t] = sum_j vals[i, j] panels[p, start[i] + j, t] (j ascending)
        for the panels p0 .. p1 - 1 and the first ``ncols`` columns they hold."""
        length = vals.shape[1]
        for p in range(p0, p1):
            base = 8 * (p - p0)
            w = min(8, ncols - base)
            pan = panels[p]
            for i in range(start.shape[0]):
                s0 = start[i]
                a0 = a1 = a2 = a3 = a4 = a5 = a6 = a7 = 0.0
                for j in range(length):
                    kk = vals[i, j]
                    r = pan[s0 + j]
                    a0 += kk * r[0]
                    a1 += kk * r[1]
                    a2 += kk * r[2]
                    a3 += kk * r[3]
                    a4 += kk * r[4]
                    a5 += kk * r[5]
                    a6 += kk * r[6]
                    a7 += kk * r[7]
                o = out[i]
                res = (a0, a1, a2, a3, a4, a5, a6, a7)
                for t in range(w):
                    o[base + t] = res[t]

    @numba.njit(cache=True, nogil=True)
    def _nb_band_products(panels, start, vv, vd, vc, npt, ncdf, nb, outv, outd, outc):
        """Banded (bins x nodes) products of :func:`_nb_block_layout`'s panels: per bin i the
        nodes start[i] .. start[i] + L - 1 with the kernel samples vv (point columns -> outv
        (bins, npt nb)), vd (gradient columns -> outd (bins, 2 nb)), vc (CDF columns -> outc
        (bins, ncdf nb)); eight accumulators per panel, nodes in ascending order (the order of
        scipy's CSR products), single-threaded."""
        p_grad0 = (npt * nb + 7) // 8
        p_grad1 = p_grad0 + (nb + 7) // 8
        p_cdf = p_grad1 + (nb + 7) // 8
        _nb_band_panels(panels, 0, p_grad0, start, vv, outv, npt * nb)
        _nb_band_panels(panels, p_grad0, p_grad1, start, vd, outd[:, :nb], nb)
        _nb_band_panels(panels, p_grad1, p_cdf, start, vd, outd[:, nb:], nb)
        if ncdf:
            _nb_band_panels(panels, p_cdf, panels.shape[0], start, vc, outc, ncdf * nb)

    @numba.njit(cache=True, nogil=True)
    def _nb_contact_rows(ids, id1, id2):
        """(rows of id1 in ids, status): 0 ok, 1 unknown id, 2 a pair listed twice (an
        open-addressing hash set of min(id) * size + max(id))."""
        n = id1.shape[0]
        rows = np.empty(n, dtype=np.int64)
        size = 0
        for i in range(ids.shape[0]):
            size = max(size, int(ids[i]) + 1)
        lut = np.full(size, -1, dtype=np.int64)
        for i in range(ids.shape[0]):
            lut[int(ids[i])] = i
        slots = 1
        while slots < 2 * n:
            slots *= 2
        table = np.full(slots, -1, dtype=np.int64)
        for c in range(n):
            a = int(id1[c])
            b = int(id2[c])
            if a < 0 or a >= size or b < 0 or b >= size or lut[a] < 0 or lut[b] < 0:
                return rows, 1
            rows[c] = lut[a]
            key = min(a, b) * size + max(a, b)
            h = ((key * 0x9E3779B1) >> 7) & (slots - 1)
            while table[h] >= 0:
                if table[h] == key:
                    return rows, 2
                h = (h + 1) & (slots - 1)
            table[h] = key
        return rows, 0


# ------------------------------------------------------------------------------------- API
def _f64(a):
    return np.ascontiguousarray(a, dtype=np.float64)


def _f64_view(a):
    """float64 without a copy where it already is: a column of a dump's (rows x columns) table is
    read in place by the compiled loops (one pass over the frame's rows, each row's values
    together), instead of being copied out first."""
    a = np.asarray(a)
    return a if a.dtype == np.float64 else a.astype(np.float64)


def scatter(out, col, origin, spacing, pos, weights, scale=1.0, clip=False, backend=None):
    """out[:, col:col + channels] += the linear deposits of ``weights`` (rows, channels) at
    ``pos`` (rows) times ``scale``; ``out`` is (nodes, any) float64, C-contiguous."""
    weights = np.asarray(weights, dtype=float)
    weights = weights.reshape(len(pos), weights.shape[1] if weights.ndim == 2 else 1)
    inv_h = 1.0 / spacing
    if _use_numba(backend):
        _nb_scatter(out, col, float(origin), inv_h, _f64(pos), _f64(weights), float(scale),
                    bool(clip))
    else:
        _np_scatter(out, col, origin, inv_h, pos, weights, scale, clip)


def scatter_contacts(out, col_point, col_cdf, origin, spacing, q1, q2, qm, fd, thresh,
                     scale=1.0, backend=None):
    """Contact-segment deposits of f_a d_b (``fd``: contacts x channels) from q2 to q1: Simpson
    point deposits (1/6, 4/6, 1/6 at q2, qm, q1) into out[:, col_point:] for |q1 - q2| < thresh,
    else +fd/dq at q2 and -fd/dq at q1 into the CDF columns out[:, col_cdf:] (clipped)."""
    inv_h = 1.0 / spacing
    if _use_numba(backend):
        _nb_contacts(out, col_point, col_cdf, float(origin), inv_h, _f64(q1), _f64(q2), _f64(qm),
                     _f64(fd), float(thresh), float(scale))
    else:
        _np_contacts(out, col_point, col_cdf, origin, inv_h, np.asarray(q1, float),
                     np.asarray(q2, float), np.asarray(qm, float), np.asarray(fd, float),
                     thresh, scale)


def _use_numba(backend):
    if backend is None:
        return HAVE_NUMBA
    if backend == "numba" and not HAVE_NUMBA:
        raise RuntimeError("numba is not installed")
    return backend == "numba"


def scatter_contacts_cartesian(out, col_point, col_cdf, origin, spacing, q1, d_cols, f_cols,
                               axis, thresh, scale=1.0):
    """Numba only: :func:`scatter_contacts` with the Cartesian branch geometry computed in the
    loop (no (contacts x dim^2) temporaries); returns sum_c f_a d_b, (dim^2,)."""
    dim = len(d_cols)
    if dim not in (2, 3) or len(f_cols) != dim:
        raise ValueError(f"contact columns: need 2 or 3 branch and force components, got "
                         f"{len(d_cols)} and {len(f_cols)}")
    sums = np.zeros(dim * dim)
    kernel = _nb_contacts_cartesian2 if dim == 2 else _nb_contacts_cartesian3
    kernel(out, col_point, col_cdf, float(origin), 1.0 / spacing, _f64(q1),
           tuple(_f64_view(c) for c in d_cols), tuple(_f64_view(c) for c in f_cols), int(axis),
           float(thresh), float(scale), sums)
    return sums


def contact_rows(ids, id1, id2, backend=None):
    """(atom rows of the grains ``id1``, status): status 0 ok, 1 a contact names an id that is
    not in ``ids``, 2 a pair (in either order) is listed twice."""
    if _use_numba(backend) and len(id1):
        return _nb_contact_rows(_f64(ids), _f64(id1), _f64(id2))
    ids = np.asarray(ids).astype(np.int64)
    id1 = np.asarray(id1).astype(np.int64)
    id2 = np.asarray(id2).astype(np.int64)
    size = int(ids.max()) + 1
    lut = np.full(size, -1, dtype=np.int64)
    lut[ids] = np.arange(len(ids))
    known = (id1 >= 0) & (id1 < size) & (id2 >= 0) & (id2 < size)
    rows1 = lut[id1] if known.all() else None
    if rows1 is None or (rows1 < 0).any() or (lut[id2] < 0).any():
        return rows1, 1
    if has_duplicate(np.minimum(id1, id2) * size + np.maximum(id1, id2)):
        return rows1, 2
    return rows1, 0


def has_duplicate(key: np.ndarray) -> bool:
    """Whether an int64 array repeats a value: a hash-table count first (no full sort), then an
    exact sort of the keys that share a slot (a few percent of them)."""
    if key.size < 2:
        return False
    slots = 1 << int(4 * key.size).bit_length()
    h = ((key * np.int64(0x9E3779B1)) >> np.int64(7)) & np.int64(slots - 1)
    counts = np.bincount(h, minlength=slots)
    key = np.sort(key[counts[h] > 1])
    return bool((key[1:] == key[:-1]).any())


def scatter_grains_cartesian(out, col_grains, col_virial, origin, spacing, scale, q, typ,
                             flowing_type, mass, radius, v_cols, spin, virial_cols, flow_axis):
    """Numba only: the grain and virial deposits of a box-axis profile (no flow power) in one
    loop; ``spin`` / ``virial_cols`` None when absent (virial_cols: the per-atom virial columns
    in the order of the virial channels, as written, i.e. tensile-positive). Returns
    [sum m v_flow, sum m v.v, sums of the virial channels...]."""
    npair = len(v_cols) * (len(v_cols) + 1) // 2
    has_vir = virial_cols is not None
    q = _f64(q)
    typ = _f64_view(typ)
    vir = tuple(_f64_view(c) for c in virial_cols) if has_vir else tuple(typ for _ in range(npair))
    sums = np.zeros(2 + npair)
    _nb_grains_cartesian(out, col_grains, col_virial, float(origin), 1.0 / spacing, float(scale),
                         q, typ, float(flowing_type), _f64_view(mass), _f64_view(radius),
                         tuple(_f64_view(c) for c in v_cols), typ if spin is None else
                         _f64_view(spin), spin is not None, vir, has_vir, int(flow_axis), sums)
    return sums


def _npanels(npt, ncdf, nb):
    return (npt * nb + 7) // 8 + 2 * ((nb + 7) // 8) + (ncdf * nb + 7) // 8


def block_layout(stored, partial, frames, group, ngroups, block_frames, npt, grad):
    """Numba only: (panels, prefix) of the window mean and of the means of ``ngroups`` groups of
    ``group`` consecutive stored blocks (``block_frames`` frames each), from the stored block
    sums (blocks, nodes, channels) and the partial block (nodes, channels): the column panels
    of :func:`_nb_block_layout` and prefix (nodes + 1, channels - npt, 1 + ngroups), the
    running sums along the nodes of the CDF channels npt ..."""
    stored = np.ascontiguousarray(stored, dtype=np.float64)
    nst, nodes, width = stored.shape
    nb = 1 + ngroups
    panels = np.empty((_npanels(npt, width - npt, nb), nodes, 8))
    prefix = np.empty((nodes + 1, width - npt, nb))
    _nb_block_layout(stored, _f64(partial), 1.0 / frames, int(group), int(ngroups),
                     1.0 / block_frames, int(npt), int(grad[0]), int(grad[1]), panels, prefix)
    return panels, prefix


def band_products(panels, start, vv, vd, vc, npt, ncdf, nb):
    """Numba only: (point (bins, npt, nb), gradient (bins, 2, nb), CDF (bins, ncdf, nb))
    banded products of :func:`block_layout`'s panels with the kernel samples ``vv``, ``vd``,
    ``vc`` (bins, L) on the nodes start[i] .. start[i] + L - 1 (``vc`` unused without CDF
    channels)."""
    nbins = len(start)
    outv = np.empty((nbins, npt * nb))
    outd = np.empty((nbins, 2 * nb))
    outc = np.empty((nbins, ncdf * nb))
    _nb_band_products(panels, np.ascontiguousarray(start, dtype=np.int64), _f64(vv), _f64(vd),
                      _f64(vc), int(npt), int(ncdf), int(nb), outv, outd, outc)
    return (outv.reshape(nbins, npt, nb), outd.reshape(nbins, 2, nb),
            outc.reshape(nbins, ncdf, nb))
