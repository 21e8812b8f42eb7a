"""Start-up of the three command lines: ``--help`` of every subcommand, and bad arguments, build
the parsers and answer without importing the heavy modules (scipy, pandas, numba, matplotlib;
numpy too for ``continuum`` and ``dem_inputs``). A functional test of the lazy imports, not a
timing: the timings are benchmarks/bench_startup.py's (benchmarks/README.md)."""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CASE = ROOT / "tests/data/tiny_plane_shear.yaml"
HEAVY = ("scipy", "pandas", "numba", "matplotlib")
# what each command line imports before its work: the case contract (yaml); coarsegrain's option
# checks numpy as well (its readers' and kernels' names)
LIGHT_EXTRA = {"continuum": ("numpy",), "dem_inputs": ("numpy",), "coarsegrain": ()}

PROBE = """
import json, runpy, sys
sys.argv = {argv!r}
status = 0
try:
    runpy.run_module({package!r}, run_name="__main__", alter_sys=True)
except SystemExit as exc:
    status = exc.code
print(json.dumps({{"status": status, "heavy": [m for m in {heavy!r} if m in sys.modules]}}))
"""


def probe(package: str, *args: str, cwd: Path) -> tuple[int, list[str], str]:
    """(exit status, the heavy modules imported, stderr) of ``python -m package args``."""
    heavy = HEAVY + LIGHT_EXTRA[package]
    code = PROBE.format(argv=[package, *map(str, args)], package=package, heavy=heavy)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=cwd,
                          env={**os.environ, "PYTHONPATH": str(ROOT)}, check=False)
    result = json.loads(done.stdout.splitlines()[-1])
    return result["status"], result["heavy"], done.stderr


def subcommands(package: str) -> list[str]:
    """The subcommands of a command line, read from its own parser."""
    if package == "continuum":
        from continuum.__main__ import build_parser
    elif package == "coarsegrain":
        from coarsegrain.cli import build_parser
    else:
        from dem_inputs.__main__ import build_parser
    parser = build_parser()
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return list(action.choices)


HELP = [(package, sub) for package in ("continuum", "coarsegrain", "dem_inputs")
        for sub in [None, *subcommands(package)]]


def test_every_subcommand_is_probed():
    assert {sub for package, sub in HELP if package == "continuum"} == {
        None, "solve", "calibrate", "compare", "summarize", "hstop", "evolve"}
    assert {sub for package, sub in HELP if package == "coarsegrain"} == {
        None, "profile", "scan-width", "grid", "convert-contacts"}


@pytest.mark.parametrize("package, sub", HELP)
def test_help_imports_no_heavy_module(tmp_path, package, sub):
    status, heavy, err = probe(package, *([sub] if sub else []), "--help", cwd=tmp_path)
    assert status == 0, err
    assert heavy == [], f"python -m {package} {sub or ''} --help imported {heavy}"


@pytest.mark.parametrize("package, args, says", [
    ("continuum", ["solve", "nowhere.yaml", "-o", "p.csv"], "nowhere.yaml: no such file"),
    ("continuum", ["solve", CASE, "-o", "p.csv", "--model", "viscous"], "--model"),
    ("continuum", ["solve", CASE, "-o", "p.csv", "--nodes", "2"], "--nodes: 2: must be >= 3"),
    ("continuum", ["solve", CASE, "-o", "p.csv", "--drive", "stress"], "needs --dem-fields"),
    ("continuum", ["solve", CASE, "-o", "p.csv", "--calibration", "none.json"],
     "none.json: no such file"),
    ("continuum", ["calibrate", "nowhere.csv", "-o", "c.json"], "nowhere.csv: no such file"),
    ("continuum", ["calibrate", CASE, "-o", "c.json", "--law", "cubic"], "--law"),
    ("continuum", ["compare", "--dem", "nowhere.csv", "--model", "a=b.csv", "--out", "c.json"],
     "nowhere.csv: no such file"),
    ("continuum", ["summarize", "nowhere.json", "--out", "s.json"], "nowhere.json: no such"),
    ("continuum", ["hstop", CASE, "--nodes", "1"], "--nodes: 1: must be >= 3"),
    ("continuum", ["evolve", CASE, "-o", "p.csv", "--growth", "0.5"], "--growth: 0.5: must be"),
    ("continuum", ["evolve", CASE, "-o", "p.csv", "--t0", "-1"], "--t0: -1: must be > 0"),
    ("continuum", ["evolve", CASE, "-o", "p.csv", "--max-steps", "x"], "'x': not an integer"),
    ("coarsegrain", ["profile", "nowhere", "--out", "f.csv"], "nowhere: no such file"),
    ("coarsegrain", ["grid", "nowhere", "--out", "f.csv"], "nowhere: no such file"),
    ("coarsegrain", ["scan-width", "nowhere", "--widths", "1", "--out", "s"], "no such file"),
    ("coarsegrain", ["profile", ROOT / "tests/data", "--bins", "0", "--out", "f.csv"],
     "--bins 0: must be >= 1"),
    ("coarsegrain", ["grid", ROOT / "tests/data", "--kernel", "box", "--out", "f.csv"],
     "--kernel"),
    ("dem_inputs", ["run", "nowhere.yaml", "--out", "x"], "nowhere.yaml"),
    ("dem_inputs", ["run", CASE, "--out", "x", "--np", "0"], "--np 0"),
])
def test_bad_arguments_are_one_line_before_heavy_imports(tmp_path, package, args, says):
    status, heavy, err = probe(package, *args, cwd=tmp_path)
    assert status == 2 and says in err and len(err.strip().splitlines()) == 1, err
    assert heavy == [], f"python -m {package} {' '.join(map(str, args))} imported {heavy}"
    assert not any(tmp_path.iterdir())  # nothing written


@pytest.mark.parametrize("model, imported", [("nonlocal", ["numpy", "scipy.linalg"]),
                                             ("local", ["numpy"])])
def test_solve_imports_only_what_its_work_needs(tmp_path, model, imported):
    """``continuum solve`` end to end: numpy, and scipy.linalg for the banded solve of the
    nonlocal model only; no pandas (the profile is written by granular_case.io.write_table_csv),
    no scipy.optimize (continuum.roots.brent)."""
    watched = ("numpy", "scipy.linalg", "scipy.optimize", "pandas", "numba", "matplotlib")
    code = PROBE.format(argv=["continuum", "solve", str(CASE), "-o", "p.csv", "--model", model],
                        package="continuum", heavy=watched)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=tmp_path, env={**os.environ, "PYTHONPATH": str(ROOT)}, check=False)
    result = json.loads(done.stdout.splitlines()[-1])
    assert result["status"] == 0, done.stderr
    assert result["heavy"] == imported
    assert (tmp_path / "p.csv").read_text().startswith("y,v,g,g_loc,xi,gamma_dot,mu,p,tau,I\n")
