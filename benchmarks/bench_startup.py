"""Start-up of the three command lines, and ``coarsegrain profile`` end to end on small runs.

    python benchmarks/bench_startup.py [--run DIR] [--small-run DIR] [--repeat 5] [--before TREE]
                                       [--no-runs]

Rows (wall and CPU seconds of a fresh ``python -m ...`` process, median of ``--repeat``):
``--help`` of ``coarsegrain`` and its ``profile``, ``grid``, ``scan-width``, of ``continuum`` and
each of its subcommands, of ``dem_inputs``; argument errors (a missing input, ``continuum solve
--nodes 2``); ``python -m continuum solve CASE --out P.csv`` end to end (a plane shear, nonlocal
and local, tests/data/tiny_plane_shear.yaml; an annulus, tests/data/henann_annular_nograv.yaml),
then the imports of the plane-shear solve (``-X importtime``) and, in this process, its imports,
first solve less the second (the banded solver's import) and second solve (the work); and
``python -m coarsegrain profile RUN --out F.csv`` on a tiny run and on a small one
(``--no-runs``: not these, nor what follows them). ``--run DIR``: the tiny DEM run directory
(default: tests/data/tiny_plane_shear.yaml, 261 grains, 14 frames in the window, run once with
``python -m dem_inputs run`` into a temporary directory, ~10 s); ``--small-run DIR``: the small one
(default: benchmarks/cases/startup_plane_shear.yaml, 1046 grains, 51 frames, ~30 s: the size of
issue 20's MercuryCG figure, 0.66 s end to end). Then, in this process, where a profile's time
goes: the imports (``coarsegrain.pipeline`` and what it pulls in), the first ``coarse_grain`` call
less the second (one-time set-up) and the second call (the work: read, deposit, fields, no
writing); the cost of the compiled deposits' set-up in a fresh process (numba's import and first
dispatch of its cached kernels); and the work per particle-frame of the small run with the numpy
and with the compiled deposits, whose difference sets the break-even window size
``profile.COMPILED_FROM`` (set-up / difference).

``--before TREE``: a copy of an older tree of the project (e.g. ``git archive COMMIT | tar -x -C
/tmp/old``); every command row is timed for it too, interleaved (same machine state), with
PYTHONPATH=TREE.
"""

from __future__ import annotations

import argparse
import math
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def timed(cmd: list[str], tree: Path, cwd: Path) -> tuple[float, float]:
    """(wall s, CPU s of the child) of one run of ``cmd`` with PYTHONPATH=tree."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(cmd, cwd=cwd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                   check=False)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def import_costs(cmd: list[str], tree: Path, cwd: Path) -> dict[str, float]:
    """Seconds each heavy package's first import took in ``cmd`` (``python -X importtime``: the
    cumulative time of its first import, what it pulled in included)."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    err = subprocess.run([cmd[0], "-X", "importtime", *cmd[1:]], cwd=cwd, env=env,
                         capture_output=True, text=True, check=False).stderr
    out = {}
    for line in err.splitlines():
        if not line.startswith("import time:") or "|" not in line:
            continue
        _, cumulative, name = line.split("|")
        name = name.strip()
        if name in HEAVY and name not in out and cumulative.strip().isdigit():
            out[name] = int(cumulative) * 1e-6
    return out


HEAVY = ("numpy", "yaml", "pandas", "numba", "scipy", "scipy.sparse", "scipy.special",
         "scipy.integrate", "scipy.linalg", "scipy.optimize")


def in_process_breakdown(run: Path) -> dict[str, float]:
    """Seconds of: importing the pipeline, the first coarse_grain less the second, the second
    (the deposits as chosen by the window's size)."""
    sys.path.insert(0, str(ROOT))
    t0 = time.perf_counter()
    from coarsegrain.pipeline import coarse_grain
    from granular_case.case import load_case

    t1 = time.perf_counter()
    case = load_case(run / "case.yaml")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t2 = time.perf_counter()
        coarse_grain([run], case, as_dataframe=False)
        t3 = time.perf_counter()
        coarse_grain([run], case, as_dataframe=False)
        t4 = time.perf_counter()
    return {"imports": t1 - t0, "first call - second (one-time set-up)": (t3 - t2) - (t4 - t3),
            "second call (work)": t4 - t3}


def solve_breakdown(case: Path) -> dict[str, float]:
    """Seconds of: importing the steady solver (numpy), the first solve less the second (what
    the first nonlocal solve imports: scipy.linalg), the second solve (the work) and writing."""
    sys.path.insert(0, str(ROOT))
    t0 = time.perf_counter()
    from continuum.steady import solve
    from granular_case.case import load_case

    t1 = time.perf_counter()
    data = load_case(case)
    t2 = time.perf_counter()
    solve(data)
    t3 = time.perf_counter()
    profile = solve(data)
    t4 = time.perf_counter()
    with tempfile.TemporaryDirectory() as folder:
        profile.write(Path(folder) / "p.csv")
    t5 = time.perf_counter()
    return {"imports (continuum.steady)": t1 - t0,
            "first solve - second (scipy.linalg's import)": (t3 - t2) - (t4 - t3),
            "second solve (work)": t4 - t3, "writing the CSV and JSON": t5 - t4}


COMPILED_SETUP = """
import time
t0 = time.perf_counter()
import numpy as np
from coarsegrain import deposit
t1 = time.perf_counter()
k = deposit.compiled()
out = np.zeros((8, 4))
x = np.array([1.0, 2.0])
deposit.points(out, 0, 0.0, 1.0, x, np.ones((2, 2)), 1.0, False, True)
deposit.segments(out, 0, 2, 0.0, 1.0, x, x - 0.1, x, x, np.ones((2, 2)), 0.5, 1.0, True)
deposit.contact_rows(x, x, x[::-1], True)
deposit.group_columns(np.zeros((2, 8, 4)), np.zeros((8, 4)), 2, 1, 2, 1, 2, (0, 1))
deposit.gather_columns(np.zeros((3, 4)), [0, 2])
print(time.perf_counter() - t1)
"""


def compiled_setup_seconds(tree: Path, cwd: Path, repeat: int) -> float:
    """Median seconds, in a fresh process, of importing the compiled kernels (numba) and their
    first dispatch (loaded from numba's cache): what a run's first compiled deposit costs."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    runs = [float(subprocess.run([sys.executable, "-c", COMPILED_SETUP], cwd=cwd, env=env,
                                 capture_output=True, text=True, check=True).stdout)
            for _ in range(repeat + 1)]
    return statistics.median(runs[1:])  # (the first run may compile into the cache)


def work_per_particle_frame(run: Path, repeat: int) -> dict[bool, float]:
    """Seconds per particle-frame of the small run's work (coarse_grain's second call, less
    nothing: reading and fields included) with the numpy (False) and the compiled (True)
    deposits, best of ``repeat``."""
    sys.path.insert(0, str(ROOT))
    from coarsegrain import pipeline, profile
    from granular_case.case import load_case

    case = load_case(run / "case.yaml")
    out, saved = {}, profile.COMPILED_FROM
    try:
        for compiled in (False, True):
            profile.COMPILED_FROM = 0 if compiled else 1 << 62
            best = math.inf
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                for _ in range(repeat + 1):
                    t0 = time.perf_counter()
                    _, meta = pipeline.coarse_grain([run], case, as_dataframe=False)
                    best = min(best, time.perf_counter() - t0)
            grains = meta["geometry_measured"].get("grains") or _grains(run)
            out[compiled] = best / (grains * meta["window"]["frames"])
    finally:
        profile.COMPILED_FROM = saved
    return out


def _grains(run: Path) -> int:
    """Atoms in the run's first atom frame."""
    from coarsegrain.readers import dump_files, iter_dump

    first = next(iter(iter_dump(dump_files(run)[0][0])))
    return len(first)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", type=Path, help="DEM run directory (default: a tiny plane shear)")
    ap.add_argument("--small-run", type=Path,
                    help="DEM run directory (default: benchmarks/cases/startup_plane_shear.yaml)")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--before", type=Path, metavar="TREE", help="an older tree, timed too")
    ap.add_argument("--no-runs", action="store_true",
                    help="only the --help and argument-error rows: no DEM run, no profile")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="bench_startup_"))
    py = sys.executable
    case = str(ROOT / "tests/data/tiny_plane_shear.yaml")
    annulus = str(ROOT / "tests/data/henann_annular_nograv.yaml")
    rows = [("coarsegrain --help", [py, "-m", "coarsegrain", "--help"]),
            *((f"coarsegrain {sub} --help", [py, "-m", "coarsegrain", sub, "--help"])
              for sub in ("profile", "grid", "scan-width")),
            ("continuum --help", [py, "-m", "continuum", "--help"]),
            *((f"continuum {sub} --help", [py, "-m", "continuum", sub, "--help"])
              for sub in ("solve", "calibrate", "compare", "summarize", "hstop", "evolve")),
            ("dem_inputs --help", [py, "-m", "dem_inputs", "--help"]),
            ("coarsegrain profile, missing input", [py, "-m", "coarsegrain", "profile",
                                                    str(tmp / "nowhere"), "--out", "f.csv"]),
            ("continuum solve, missing input", [py, "-m", "continuum", "solve",
                                                str(tmp / "nowhere.yaml"), "-o", "p.csv"]),
            ("continuum solve, --nodes 2", [py, "-m", "continuum", "solve", case, "-o",
                                            "p.csv", "--nodes", "2"]),
            ("continuum calibrate, missing input", [py, "-m", "continuum", "calibrate",
                                                    str(tmp / "nowhere.csv"), "-o", "c.json"]),
            ("continuum solve, plane shear end to end", [py, "-m", "continuum", "solve", case,
                                                         "-o", str(tmp / "plane.csv")]),
            ("continuum solve --model local, plane shear", [py, "-m", "continuum", "solve", case,
                                                            "-o", str(tmp / "local.csv"),
                                                            "--model", "local"]),
            ("continuum solve, annular end to end", [py, "-m", "continuum", "solve", annulus,
                                                     "-o", str(tmp / "annulus.csv")])]
    solve_row = rows[-3][1]
    if not args.no_runs:
        run = args.run or dem_run(ROOT / "tests/data/tiny_plane_shear.yaml", tmp / "run")
        small = args.small_run or dem_run(ROOT / "benchmarks/cases/startup_plane_shear.yaml",
                                          tmp / "small")
        rows += [("coarsegrain profile, tiny run end to end",
                  [py, "-m", "coarsegrain", "profile", str(run), "--out", str(tmp / "f.csv"),
                   "--quiet"]),
                 ("coarsegrain profile, small run end to end",
                  [py, "-m", "coarsegrain", "profile", str(small), "--out",
                   str(tmp / "g.csv"), "--quiet"])]
    trees = [("now", ROOT)] + ([("before", args.before.resolve())] if args.before else [])
    print(f"{'command':42s} " + " ".join(f"{name + ' wall/cpu s':>20s}" for name, _ in trees))
    for label, cmd in rows:
        cells = []
        for _, tree in trees:
            timed(cmd, tree, tmp)  # warm the page cache and the compiled caches
        samples = {name: [] for name, _ in trees}
        for _ in range(args.repeat):
            for name, tree in trees:  # interleaved
                samples[name].append(timed(cmd, tree, tmp))
        for name, _ in trees:
            wall = statistics.median(s[0] for s in samples[name])
            cpu = statistics.median(s[1] for s in samples[name])
            cells.append(f"{wall:9.2f} / {cpu:5.2f}    ")
        print(f"{label:42s} " + " ".join(f"{c:>20s}" for c in cells), flush=True)
    for name, tree in trees:
        costs = import_costs(solve_row, tree, tmp)
        print(f"\nimports of the plane-shear solve ({name}; -X importtime, cumulative, s): "
              + ", ".join(f"{k} {v:.2f}" for k, v in costs.items()))
    print("\nthe plane-shear solve in this process (current tree), seconds:")
    for key, value in solve_breakdown(Path(case)).items():
        print(f"  {key:48s} {value:6.3f}")
    if args.no_runs:
        return 0
    for name, tree in trees:
        costs = import_costs(rows[-1][1], tree, tmp)
        print(f"\nimports of the small profile ({name}; -X importtime, cumulative, s): "
              + ", ".join(f"{k} {v:.2f}" for k, v in costs.items()))
    for label, where in (("tiny", run), ("small", small)):
        print(f"\nthe {label} profile in this process (current tree), seconds:")
        for key, value in in_process_breakdown(where).items():
            print(f"  {key:48s} {value:6.3f}")
    setup = compiled_setup_seconds(ROOT, tmp, args.repeat)
    per = work_per_particle_frame(small, args.repeat)
    print(f"\ncompiled deposits' set-up in a fresh process (numba import + first dispatch): "
          f"{setup:.2f} s")
    print(f"work per particle-frame, small run: numpy {per[False] * 1e6:.2f} us, compiled "
          f"{per[True] * 1e6:.2f} us")
    gain = per[False] - per[True]
    if gain > 0:
        print(f"break-even window: {setup / gain:.3g} particle-frames (profile.COMPILED_FROM "
              f"is {_compiled_from():.3g})")
    else:
        print("the compiled deposits are no faster per particle-frame here: numpy throughout")
    return 0


def _compiled_from() -> int:
    from coarsegrain import profile

    return profile.COMPILED_FROM


def dem_run(case: Path, out: Path) -> Path:
    """Run ``case`` with ``python -m dem_inputs run`` into ``out``; returns ``out``."""
    print(f"running {case.relative_to(ROOT)} into {out} ...", file=sys.stderr)
    subprocess.run([sys.executable, "-m", "dem_inputs", "run", str(case), "--out", str(out)],
                   env={**os.environ, "PYTHONPATH": str(ROOT)}, check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return out


if __name__ == "__main__":
    sys.exit(main())
