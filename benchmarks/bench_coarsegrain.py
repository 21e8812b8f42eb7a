"""Particle-frames per second: reading alone vs reading + coarse-graining (text.gz and binary).

    python benchmarks/bench_coarsegrain.py [--grains 5000] [--frames 20] [--before DIR]
        [--repeat 3] [--only SUBSTRING]

``--before DIR``: DIR is a copy of an older coarsegrain package (any folder name, e.g. /tmp/old/cg);
every row (but the MDAnalysis ones) is then timed for it too, interleaved with the current one
(same run), each version with its own readers, geometry and kernel objects (a reader's frame
layout is part of its version); the current version on its compiled deposits (a large run's:
``ProfileAccumulator(compiled=True)``), whatever the window's size.
``--only``: time only the rows whose label contains SUBSTRING (e.g. ``--only "coarse-grain only"``;
the MDAnalysis comparison is skipped unless it matches). These rows time the current package
only: the width scan (``--only "width scan"``: w = 0.5, 1, 2 in one pass vs a pass per width);
``paired ratios`` (the goal's (read + cg) / read within rounds of back-to-back passes, median
and quartiles over the rounds, and where a pass spends its time); ``deposit loops alone`` (only
the compiled kernels of each frame: the contact id check, the point and the segment deposits,
the floor of the per-frame work, on frames in memory, and the same on two threads taking
alternate frames: how far a second core takes them);
and the ``read-ahead thread`` rows (the pipeline's reading, ``readers.run_frames``: a second
thread reads the next frames while the compiled loops run). The ``from storage`` rows read
files whose pages were evicted from the page cache before each pass (``posix_fadvise``
DONTNEED). One BLAS thread: the goal is per core (all other rows use one thread).

Writes synthetic 2D plane-shear dumps (flowing grains between two wall rows, plus a contact dump of
~2 contacts per grain) into a temporary directory, then times one pass of each.
"""

from __future__ import annotations

import os

# one core: the goal is per core, and the end-of-window products use BLAS (set before numpy)
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import functools  # noqa: E402
import gzip  # noqa: E402
import importlib  # noqa: E402
import inspect  # noqa: E402
import struct  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import threading  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from coarsegrain import readers  # noqa: E402
from coarsegrain.geometry import profile_geometry  # noqa: E402
from coarsegrain.kernels import make_kernel  # noqa: E402
from coarsegrain.profile import ProfileAccumulator  # noqa: E402
from dem_inputs.dumps import write_binary_dump  # noqa: E402

COLS = "id type radius mass x y z vx vy vz omegax omegay omegaz vxx vyy vzz vxy vxz vyz".split()


def make_frame(n, rng, lx, h):
    data = np.zeros((n, len(COLS)))
    data[:, 0] = np.arange(1, n + 1)
    data[:, 1] = 1
    data[: n // 20, 1], data[n // 20: n // 10, 1] = 2, 3
    data[:, 2] = rng.uniform(0.4, 0.6, n)
    data[:, 3] = np.pi * data[:, 2] ** 2
    data[:, 4] = rng.uniform(0, lx, n)
    data[:, 5] = rng.uniform(0.5, h - 0.5, n)
    data[: n // 20, 5], data[n // 20: n // 10, 5] = 0.0, h
    data[:, 7] = data[:, 5] / h + rng.normal(0, 0.05, n)
    data[:, 8] = rng.normal(0, 0.05, n)
    data[:, 13:] = rng.normal(0, 0.1, (n, 6))
    return data


def write_text(path, step, data, box, columns, item="ATOMS"):
    with gzip.open(path, "wt", compresslevel=1) as f:
        f.write(f"ITEM: TIMESTEP\n{step}\nITEM: NUMBER OF {item}\n{len(data)}\n"
                "ITEM: BOX BOUNDS pp ff pp\n")
        f.write("".join(f"{lo:.16e} {hi:.16e}\n" for lo, hi in box))
        f.write(f"ITEM: {item} {' '.join(columns)}\n")
        np.savetxt(f, data, fmt="%.6g")


def write_binary(f, step, data, box):
    magic = b"DUMPCUSTOM"
    cols = " ".join(COLS).encode()
    f.write(struct.pack("<q", -len(magic)) + magic + struct.pack("<ii", 1, 2))
    f.write(struct.pack("<qqi", step, len(data), 0) + struct.pack("<6i", 0, 0, 1, 1, 0, 0))
    f.write(struct.pack("<6d", *box.ravel()) + struct.pack("<i", len(COLS)))
    f.write(struct.pack("<i", 0) + struct.pack("<b", 0) + struct.pack("<i", len(cols)) + cols)
    f.write(struct.pack("<ii", 1, data.size) + data.astype("<f8").tobytes())


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--grains", type=int, default=5000)
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--before", type=Path, default=None,
                    help="folder holding an older copy of the coarsegrain package")
    ap.add_argument("--repeat", type=int, default=3,
                    help="timed passes per row (best is reported: the core is shared)")
    ap.add_argument("--only", default=None, help="time only the rows whose label contains this")
    args = ap.parse_args()
    geo, kern = profile_geometry("plane_shear"), make_kernel("gaussian", 1.0)
    # the current package on its compiled deposits (a large run's route; the bench's windows are
    # below profile.COMPILED_FROM, where the automatic choice would take numpy)
    current = functools.partial(ProfileAccumulator, compiled=True)
    accs = {"": (current, geo, kern, readers)}
    if args.before is not None:
        sys.path.insert(0, str(args.before.resolve().parent))
        old = importlib.import_module(f"{args.before.name}.profile")
        old_geo = importlib.import_module(f"{args.before.name}.geometry")
        old_kern = importlib.import_module(f"{args.before.name}.kernels")
        old_readers = importlib.import_module(f"{args.before.name}.readers")
        old_cls = old.ProfileAccumulator  # on its compiled deposits too, where it has the choice
        if "compiled" in inspect.signature(old_cls).parameters:
            old_cls = functools.partial(old_cls, compiled=True)
        accs = {" [before]": (old_cls, old_geo.profile_geometry("plane_shear"),
                              old_kern.make_kernel("gaussian", 1.0), old_readers),
                " [after]": accs[""]}
    n, nf = args.grains, args.frames
    lx = np.sqrt(n / 0.8)
    h = n / 0.8 / lx
    rng = np.random.default_rng(0)
    box = np.array([[0, lx], [-1, h + 1], [-0.5, 0.5]])
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        (d / "dumps").mkdir()
        (d / "bin").mkdir()
        with open(d / "atoms.bin", "wb") as fb:
            for s in range(nf):
                data = make_frame(n, rng, lx, h)
                write_text(d / "dumps" / f"atoms.{s}.dump.gz", s, data, box, COLS)
                i1 = np.tile(np.arange(1, n + 1), 2)  # pairs (i, i+1) and (i, i+2): unique
                i2 = (i1 - 1 + np.repeat([1, 2], n)) % n + 1
                c = np.column_stack([i1, i2, rng.normal(0, 0.7, (2 * n, 2)), np.zeros(2 * n),
                                     rng.normal(0, 1, (2 * n, 2)), np.zeros(2 * n)])
                write_text(d / "dumps" / f"contacts.{s}.dump.gz", s, c, box,
                           "id1 id2 dx dy dz fx fy fz".split(), item="ENTRIES")
                # the DEM runner's binary contact frame (dem_inputs.dumps, magic DUMPLOCAL)
                write_binary_dump(d / "bin" / f"contacts.{s}.bin", s,
                                  "id1 id2 dx dy dz fx fy fz".split(), c, box, "pp ff pp",
                                  kind="local")
                write_binary(fb, s, data, box)
        atoms = sorted((d / "dumps").glob("atoms.*"), key=lambda p: int(p.name.split(".")[1]))
        contacts = sorted((d / "dumps").glob("contacts.*"),
                          key=lambda p: int(p.name.split(".")[1]))
        def rate(label, frames_iter, cg, current_only=False, before_pass=None):
            """Best of ``--repeat`` passes (frames_iter(readers module): a fresh iterator);
            with --before, every row (unless ``current_only``) is timed for both versions,
            each with its own readers, interleaved; ``before_pass()`` runs, untimed, before
            each pass. Returns the seconds per frame of the current version (None for a row
            left out by --only)."""
            if args.only is not None and args.only not in label:
                return None
            best = {}
            versions = list(accs.items())[-1:] if current_only else accs.items()
            for _ in range(args.repeat):
                for tag, (cls, geo_, kern_, rd) in versions:
                    acc = cls(geo_, kern_, 2, grid_lo=0, grid_hi=h) if cg else None
                    if before_pass is not None:
                        before_pass()
                    t0 = time.perf_counter()
                    count = 0
                    for a, c in frames_iter(rd):
                        if cg:
                            acc.add(a, c)
                        count += 1
                    if cg:
                        window_fields(acc, h)
                    dt = (time.perf_counter() - t0) / count
                    best[tag] = min(best.get(tag, dt), dt)
            for tag, dt in best.items():
                print(f"{label + tag:55s} {n / dt / 1e6:7.2f} M particle-frames/s "
                      f"({dt * 1e3:6.2f} ms/frame)")
            return best[list(best)[-1]]

        def in_memory(make):
            """Frames read once per version by its own readers (their layout is part of the
            version); each pass gets them with no columns gathered yet (Frame.gather: a copy
            made for the coarse-graining, so part of its cost)."""
            kept = {rd: list(make(rd)) for (_, _, _, rd) in accs.values()}

            def frames_iter(rd):
                for a, c in kept[rd]:
                    for fr in (a, c):
                        if fr is not None and hasattr(fr, "_gathered"):
                            fr._gathered.clear()
                    yield a, c
            return frames_iter

        def binary_atoms(rd):
            return ((a, None) for a in rd.iter_dump(d / "atoms.bin"))

        bin_contacts = sorted((d / "bin").glob("contacts.*"),
                              key=lambda p: int(p.name.split(".")[1]))
        print(f"{n} grains, {nf} frames, ~{2 * n} contacts/frame, gaussian w = 1, H = {h:.1f}")
        t_ra = rate("read text.gz atoms",
                    lambda rd: ((a, None) for p in atoms for a in rd.iter_dump(p)), False)
        t_rc = rate("read text.gz atoms + contacts",
                    lambda rd: rd.iter_run_frames(atoms, contacts), False)
        t_cg = rate("read + coarse-grain text.gz (+contacts)",
                    lambda rd: rd.iter_run_frames(atoms, contacts), True)
        t_rb = rate("read binary atoms", binary_atoms, False)
        rate("read + coarse-grain binary (no contacts)", binary_atoms, True)
        t_bc = rate("read binary atoms + text.gz contacts",
                    lambda rd: rd.iter_run_frames([d / "atoms.bin"], contacts), False)
        t_bcg = rate("read + coarse-grain binary (+ text.gz contacts)",
                     lambda rd: rd.iter_run_frames([d / "atoms.bin"], contacts), True)
        t_bb = rate("read binary atoms + binary contacts",
                    lambda rd: rd.iter_run_frames([d / "atoms.bin"], bin_contacts), False)
        t_bbcg = rate("read + coarse-grain binary (+ binary contacts)",
                      lambda rd: rd.iter_run_frames([d / "atoms.bin"], bin_contacts), True)
        # the pipeline's way: frames read ahead by a second thread (readers.run_frames), which
        # the accumulator's compiled loops (nogil) leave the GIL to; the current package only
        def all_binary_frames(rd):
            return rd.iter_run_frames([d / "atoms.bin"], bin_contacts)

        def ahead(rd):
            return readers.run_frames([d / "atoms.bin"], bin_contacts)

        t_bbra = rate(READ_AHEAD_LABEL, ahead, True, current_only=True)
        # the same files read from storage: their pages evicted from the page cache before
        # each pass (a campaign's dumps outgrow the cache; the DEM runner's fresh ones are in it)
        all_binary = [d / "atoms.bin", *bin_contacts]
        t_sb = rate("read binary atoms + binary contacts, from storage", all_binary_frames,
                    False, before_pass=lambda: evict(all_binary))
        t_sbcg = rate("read + coarse-grain binary (+ binary contacts), from storage",
                      all_binary_frames, True, before_pass=lambda: evict(all_binary))
        t_sbra = rate(READ_AHEAD_LABEL + ", from storage", ahead, True, current_only=True,
                      before_pass=lambda: evict(all_binary))
        if args.only is None or args.only in PAIRED_LABEL:
            paired_ratios(args, n, h, [d / "atoms.bin"], bin_contacts)
        if args.only is None or args.only in SCAN_LABEL:
            width_scan(args, n, h, lambda: readers.iter_run_frames([d / "atoms.bin"],
                                                                   bin_contacts))
        if args.only is None or "in memory" in args.only or "coarse-grain only" in args.only:
            rate("coarse-grain only (in memory, no contacts)", in_memory(binary_atoms), True)
            t_c = rate("coarse-grain only (in memory, + contacts)", in_memory(
                lambda rd: rd.iter_run_frames([d / "atoms.bin"], bin_contacts)), True)
        else:
            t_c = None
        t_loops = None
        if args.only is None or args.only in LOOPS_LABEL:
            t_loops = deposit_loops(args, n, h, list(readers.iter_run_frames(
                [d / "atoms.bin"], bin_contacts)))
        try:
            if args.only is not None and args.only not in "read text.gz atoms, MDAnalysis":
                raise ImportError("left out by --only")
            import MDAnalysis as mda

            from coarsegrain.readers_mda import iter_mda_dump
        except ImportError as e:
            print(f"MDAnalysis reader comparison skipped ({e})")
        else:
            def plain_mda():  # a plain MDAnalysis loop: one Universe per file, arrays per frame
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    for p in atoms:
                        u = mda.Universe(str(p), format="LAMMPSDUMP",
                                         topology_format="LAMMPSDUMP", additional_columns=True)
                        for ts in u.trajectory:
                            yield (ts.positions, ts.velocities, ts.data["radius"]), None
            t_m = rate("read text.gz atoms, plain MDAnalysis loop", lambda rd: plain_mda(), False,
                       current_only=True)
            rate("read text.gz atoms, --reader mdanalysis",
                 lambda rd: ((a, None) for p in atoms for a in iter_mda_dump(p)), False,
                 current_only=True)
            if t_m is not None and t_ra is not None:
                print(f"fast reader / plain MDAnalysis loop: {t_m / t_ra:.1f}x faster")
        if None not in (t_ra, t_rc, t_cg, t_rb, t_bc, t_bcg, t_c):
            print(f"ratios: (read+cg)/read text.gz {t_cg / t_rc:.2f}; binary+contacts "
                  f"{t_bcg / t_bc:.2f}; cg alone / read text.gz {t_c / t_rc:.2f}; "
                  f"text.gz atoms read / binary read {t_ra / t_rb:.0f}")
        if None not in (t_bb, t_bbcg):
            print(f"all binary (atoms + contacts): (read+cg)/read {t_bbcg / t_bb:.2f}; "
                  f"coarse-graining beyond the read / read {(t_bbcg - t_bb) / t_bb:.2f}")
        if None not in (t_bb, t_bbra):
            print(f"all binary, read-ahead thread: (read+cg)/read {t_bbra / t_bb:.2f}")
        if None not in (t_sb, t_sbcg, t_sbra, t_bb):
            print(f"all binary, from storage: (read+cg)/read {t_sbcg / t_sb:.2f}, with the "
                  f"read-ahead thread {t_sbra / t_sb:.2f} (read from storage / from the page "
                  f"cache {t_sb / t_bb:.1f}x"
                  + ("; eviction had no effect: a RAM file system?)" if t_sb < 2 * t_bb
                     else ")"))
        if None not in (t_bb, t_loops):
            print(f"all binary: the compiled deposit loops alone / read {t_loops / t_bb:.2f}")


def evict(paths):
    """Drop the files' pages from the page cache (written back first: dirty pages stay), so the
    next read comes from storage (``posix_fadvise`` DONTNEED; no effect on a RAM file system)."""
    for p in paths:
        fd = os.open(p, os.O_RDONLY)
        try:
            os.fsync(fd)
            os.posix_fadvise(fd, 0, 0, os.POSIX_FADV_DONTNEED)
        finally:
            os.close(fd)


def window_fields(acc, h, kernel=None):
    """The end-of-window fields of ``acc`` as every row computes them: bins 0.25 apart across
    the gap H = ``h``, the short window's warning (few blocks) silenced."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        bins = np.linspace(0.25, h - 0.25, int(h / 0.25))
        return acc.fields(bins) if kernel is None else acc.fields(bins, kernel)


READ_AHEAD_LABEL = "read + coarse-grain binary (+ binary contacts), read-ahead thread"
LOOPS_LABEL = "deposit loops alone (compiled, in memory, + contacts)"
PAIRED_LABEL = "paired ratios (all binary)"
SCAN_WIDTHS = (0.5, 1.0, 2.0)
SCAN_LABEL = f"width scan w = {', '.join(f'{w:g}' for w in SCAN_WIDTHS)} (all binary)"


def paired_ratios(args, n, h, atom_files, contact_files):
    """(read + cg) / read for both frames binary, from the page cache and from storage, with
    and without the reading thread, as ratios within each round: a round times, back to back,
    a read and the coarse-graining passes that it divides (current package), so a drift of the
    machine's speed between rows cancels. Prints the median and the quartiles of the per-round
    ratios over ``max(--repeat, 9)`` rounds, the median times, and where a coarse-graining
    pass spends them: waiting for the next frame, in ``add`` and in the end-of-window
    ``fields`` (with the reading thread, a wait means the reading is the slower of the two)."""
    geo, kern = profile_geometry("plane_shear"), make_kernel("gaussian", 1.0)
    files = [*atom_files, *contact_files]
    cls = functools.partial(ProfileAccumulator, compiled=True)
    clock = time.perf_counter

    def one(cg, ahead, cold):  # seconds per frame: (pass, waiting for frames, add, fields)
        if cold:
            evict(files)
        acc = cls(geo, kern, 2, grid_lo=0, grid_hi=h) if cg else None
        frames = (readers.run_frames if ahead else readers.iter_run_frames)(atom_files,
                                                                           contact_files)
        t0 = clock()
        count, wait, add, t = 0, 0.0, 0.0, t0
        for a, c in frames:
            t1 = clock()
            wait += t1 - t
            if cg:
                acc.add(a, c)
            count += 1
            t = clock()
            add += t - t1
        t1 = clock()
        if cg:
            window_fields(acc, h)
        t = clock()
        return np.array([t - t0, wait, add, t - t1]) / count

    cases = {"page cache": False, "from storage": True}
    kinds = {"one thread": False, "reading thread": True}
    times = {(where, kind): [] for where in cases for kind in ("read", *kinds)}
    for _ in range(max(args.repeat, 9)):
        for where, cold in cases.items():
            times[where, "read"].append(one(False, False, cold))
            for kind, ahead in kinds.items():
                times[where, kind].append(one(True, ahead, cold))
    for where in cases:
        read = np.array(times[where, "read"])[:, 0]
        print(f"{PAIRED_LABEL}, {where}: read {np.median(read) * 1e3:.2f} ms/frame")
        for kind in kinds:
            t = np.array(times[where, kind])
            q1, q2, q3 = np.percentile(t[:, 0] / read, [25, 50, 75])
            m = np.median(t, axis=0) * 1e3
            print(f"  read + cg, {kind}: {m[0]:.2f} ms/frame (waiting for frames {m[1]:.2f}, "
                  f"add {m[2]:.2f}, fields {m[3]:.2f}); (read + cg) / read {q2:.2f} "
                  f"(quartiles {q1:.2f}-{q3:.2f})")


def deposit_loops(args, n, h, frames):
    """The floor of the per-frame work: only the compiled kernels of a frame (contact id check,
    the grains' and the virial's point deposits, the contacts' segment deposits:
    deposit.contact_rows, points, segments), on frames in memory with their weights and branch
    nodes made beforehand, into one block; no other Python around them, no end-of-window fields
    (current package). Returns the seconds per frame."""
    from coarsegrain import deposit

    geo = profile_geometry("plane_shear")
    acc = ProfileAccumulator(geo, make_kernel("gaussian", 1.0), 2, grid_lo=0, grid_hi=h,
                             compiled=True)
    acc.add(*frames[0])  # sets the layout (channels)
    lay, grid = acc.layout, acc.grid
    out = np.zeros((grid.size, lay.width))
    ng = len(lay.grains)
    prepared = []
    for a, c in frames:  # the frame's origin shift as the profile takes it (mean low-wall line)
        typ, y = a.col("type"), a.col("y")
        origin = grid.origin + y[typ == 2].mean()
        flow = typ == 1
        w = np.random.default_rng(0).normal(size=(ng, int(flow.sum())))  # the grain weights
        wv = np.stack([a.col(k) for k in ("vxx", "vxy", "vyy")])
        d = np.stack([c.col("dx"), c.col("dy")])
        f = np.stack([c.col("fx"), c.col("fy")])
        rows, _ = deposit.contact_rows(a.col("id"), c.col("id1"), c.col("id2"), True)
        q1, q2, qa, qb, fd = geo.coords(2).frame(a, 2).contacts(y[rows], rows, d, f)
        prepared.append((a, c, origin, y[flow].copy(), w, y.copy(), wv, (q1, q2, qa, qb, fd)))

    def loops(frames, into):
        for a, c, origin, yf, w, y, wv, seg in frames:
            deposit.contact_rows(a.col("id"), c.col("id1"), c.col("id2"), True)
            deposit.points(into, lay.sl_grains.start, origin, grid.spacing, yf, w, 0.1, False,
                           True)
            deposit.points(into, lay.sl_virial.start, origin, grid.spacing, y, wv, 0.1, False,
                           True)
            deposit.segments(into, lay.sl_point_c.start, lay.sl_cdf.start, origin,
                             grid.spacing, *seg, acc.quadrature_dy, 0.1, True)

    outs = [np.zeros_like(out), np.zeros_like(out)]

    def two_threads():  # alternate frames, each thread its own rows (the loops are nogil)
        threads = [threading.Thread(target=loops, args=(prepared[i::2], outs[i]))
                   for i in range(2)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()

    best, speedups = None, []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        loops(prepared, out)
        t1 = time.perf_counter()
        two_threads()
        t2 = time.perf_counter()
        dt = (t1 - t0) / len(prepared)
        best = dt if best is None else min(best, dt)
        speedups.append((t1 - t0) / (t2 - t1))
    print(f"{LOOPS_LABEL:55s} {n / best / 1e6:7.2f} "
          f"M particle-frames/s ({best * 1e3:6.2f} ms/frame)")
    q1, q2, q3 = np.percentile(speedups, [25, 50, 75])
    print(f"  the same loops on two threads (alternate frames): {q2:.2f}x one thread "
          f"(quartiles {q1:.2f}-{q3:.2f}, per pass; {os.cpu_count()} CPUs)")
    return best


def width_scan(args, n, h, frames_iter, widths=SCAN_WIDTHS):
    """A width scan on the all-binary dumps (current package): every width from one pass over
    the frames (shared deposits, as ``scan-width``) vs a pass per width (read + coarse-grain
    each time), best of ``--repeat``, interleaved."""
    geo = profile_geometry("plane_shear")
    best = {}

    def one_pass(kernels):
        acc = ProfileAccumulator(geo, kernels, 2, grid_lo=0, grid_hi=h, compiled=True)
        count = 0
        for a, c in frames_iter():
            acc.add(a, c)
            count += 1
        for k in kernels:
            window_fields(acc, h, k)
        return count

    for _ in range(args.repeat):
        t0 = time.perf_counter()
        count = one_pass([make_kernel("gaussian", w) for w in widths])
        t1 = time.perf_counter()
        for w in widths:
            one_pass([make_kernel("gaussian", w)])
        t2 = time.perf_counter()
        for tag, dt in (("one pass", t1 - t0), ("a pass per width", t2 - t1)):
            best[tag] = min(best.get(tag, dt), dt / count)
    label = SCAN_LABEL + ", "
    for tag, dt in best.items():
        print(f"{label + tag:55s} {n / dt / 1e6:7.2f} M particle-frames/s "
              f"({dt * 1e3:6.2f} ms/frame)")
    ratio = best["a pass per width"] / best["one pass"]
    print(f"width scan: a pass per width / one pass {ratio:.2f}")


if __name__ == "__main__":
    main()
