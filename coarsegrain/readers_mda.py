"""Optional per-atom reader through MDAnalysis (``--reader mdanalysis``; extra ``mda``).

For formats the fast reader (:mod:`.readers`) lacks. A LAMMPS text dump (``dump custom``, also
gzipped) is read with MDAnalysis' ``LAMMPSDUMP`` reader and ``additional_columns=True`` (it needs
the x, y, z columns); any other file goes to ``MDAnalysis.Universe(path)`` (or ``topology,
trajectory`` given as ``TOPOLOGY::TRAJECTORY``), with the columns its topology and trajectory
have: ids, types, masses, radii, positions, velocities, forces, and extra per-atom arrays.

Differences from the fast reader (docs/coarsegrain.md): MDAnalysis keeps positions, velocities
and forces in float32 (relative error ~6e-8); it moves the box origin to 0 (positions relative
to the box's low corner, box [0, L]: every coarse-graining coordinate is origin-free); dump
local files (contacts) and LAMMPS binary dumps are not read by MDAnalysis: contacts always go
through the fast reader. About 10x slower than the fast reader (benchmarks/bench_coarsegrain.py).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np

from .readers import DumpError, Frame, is_binary


def available() -> bool:
    try:
        import MDAnalysis  # noqa: F401
    except ImportError:
        return False
    return True


def _universe(path: Path):
    try:
        import MDAnalysis as mda
    except ImportError:
        raise DumpError(f"{path}: --reader mdanalysis needs MDAnalysis (pip install -e '.[mda]' "
                        "in this repository, or pip install MDAnalysis)") from None
    spec = str(path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # guessed masses/elements etc.
        try:
            if "::" in spec:
                top, traj = spec.split("::", 1)
                return mda.Universe(top, traj)
            if _is_lammps_text(path):
                return mda.Universe(spec, format="LAMMPSDUMP", topology_format="LAMMPSDUMP",
                                    additional_columns=True)
            return mda.Universe(spec)
        except Exception as e:  # MDAnalysis raises many kinds: report them as one line
            msg = str(e).splitlines()[0] if str(e) else type(e).__name__
            raise DumpError(f"{path}: MDAnalysis cannot read it: {msg}") from None


def _is_lammps_text(path: Path) -> bool:
    if not path.is_file() or is_binary(path):
        return False
    import gzip
    with open(path, "rb") as f:
        gz = f.read(2) == b"\x1f\x8b"
    with (gzip.open(path, "rb") if gz else open(path, "rb")) as f:
        return f.read(14) == b"ITEM: TIMESTEP"


def iter_mda_dump(path: str | Path, keep: Callable[[int], bool] | None = None
                  ) -> Iterator[Frame]:
    """Frames of one per-atom trajectory file read by MDAnalysis (docstring of the module)."""
    path = Path(path)
    u = _universe(path)
    atoms = u.atoms
    n = atoms.n_atoms
    static: dict[str, np.ndarray] = {"id": np.asarray(atoms.ids, dtype=float)}
    try:
        static["type"] = np.asarray(atoms.types, dtype=float)
    except (ValueError, AttributeError):
        pass
    for name, attr in (("mass", "masses"), ("radius", "radii")):
        if hasattr(atoms, attr):
            static[name] = np.asarray(getattr(atoms, attr), dtype=float)
    frames = iter(u.trajectory)
    nframes = max(1, len(u.trajectory))
    index = -1
    while True:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # e.g. the dump reader's time = step * dt notice
            ts = next(frames, None)
        if ts is None:
            return
        index += 1
        step = int(ts.data.get("step", index))
        dims = ts.dimensions
        if dims is None:
            raise DumpError(f"{path}: frame step {step}: no box dimensions")
        if not np.allclose(dims[3:], 90.0):
            raise DumpError(f"{path}: frame step {step}: triclinic box (angles "
                            f"{dims[3:].tolist()}): not supported")
        box = np.column_stack([np.zeros(3), np.asarray(dims[:3], dtype=float)])
        if keep is not None and not keep(step):  # header only, as the fast reader
            yield Frame(step, "atoms", box, "pp pp pp", [], np.empty((0, 0)), str(path),
                        (index + 1) / nframes)
            continue
        cols = dict(static)
        pos = np.asarray(ts.positions, dtype=float)
        cols.update(x=pos[:, 0], y=pos[:, 1], z=pos[:, 2])
        if ts.has_velocities:
            vel = np.asarray(ts.velocities, dtype=float)
            cols.update(vx=vel[:, 0], vy=vel[:, 1], vz=vel[:, 2])
        if ts.has_forces:
            frc = np.asarray(ts.forces, dtype=float)
            cols.update(fx=frc[:, 0], fy=frc[:, 1], fz=frc[:, 2])
        for key, val in ts.data.items():
            arr = np.asarray(val)
            if arr.shape == (n,) and np.issubdtype(arr.dtype, np.number):
                cols[key] = arr.astype(float)
        names = list(cols)
        data = np.empty((n, len(names)), order="F")
        for i, name in enumerate(names):
            data[:, i] = cols[name]
        yield Frame(step, "atoms", box, "pp pp pp", names, data, str(path),
                    (index + 1) / nframes)
