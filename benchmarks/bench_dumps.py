"""File size and read speed of the DEM frame files: binary (.bin) against text gz (.dump.gz).

Usage: python benchmarks/bench_dumps.py RUN_BINARY RUN_TEXT
(two run directories of the same case, the second run with ``run.dump_format: text``; e.g.
``python -m dem_inputs run CASE.yaml --out A``, then the same case with the key into B). Prints the
bytes per atom / contact row of each, and the best of 3 reading times of every frame with the
coarse-graining reader (coarsegrain.readers.iter_run_frames: atoms + contacts) and with the
runner's ``dem_inputs.dumps.read_dump`` (pandas tables).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from coarsegrain.readers import dump_files, iter_run_frames
from dem_inputs.dumps import dump_count, read_dump


def best_of(fn, repeat: int = 3) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main(runs: list[str]) -> None:
    for run in map(Path, runs):
        atoms, contacts = dump_files(run)
        n_atoms = sum(dump_count(p) for p in atoms)
        n_contacts = sum(dump_count(p) for p in contacts)
        size_a = sum(p.stat().st_size for p in atoms)
        size_c = sum(p.stat().st_size for p in contacts)
        t_cg = best_of(lambda a=atoms, c=contacts: sum(len(x) for x, _ in iter_run_frames(a, c)))
        t_pd = best_of(lambda a=atoms, c=contacts: [read_dump(p) for p in a + c])
        rows = n_atoms + n_contacts
        print(f"{run}: {len(atoms)} frames ({atoms[0].name}), {n_atoms // len(atoms)} atoms and "
              f"~{n_contacts // max(1, len(contacts))} contacts per frame")
        print(f"  size: atoms {size_a / 1e6:.2f} MB ({size_a / n_atoms:.0f} B/atom), contacts "
              f"{size_c / 1e6:.2f} MB ({size_c / max(1, n_contacts):.0f} B/contact)")
        print(f"  read (coarsegrain iter_run_frames): {t_cg:.3f} s = {rows / t_cg / 1e6:.2f} M "
              f"rows/s; read_dump (pandas): {t_pd:.3f} s = {rows / t_pd / 1e6:.2f} M rows/s")


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    main(sys.argv[1:])
