"""Finding and running the DEM engine (LAMMPS), with progress lines and error detection.

Discovery order for LAMMPS: the path in the environment variable DEM_INPUTS_LMP (if set, it must
exist); the ``lmp`` beside ``sys.executable`` (the PyPI ``lammps[mpi]`` wheel, whose ``mpirun`` sits
beside it); an ``lmp`` on PATH (e.g. Debian's package; OpenMPI's mpirun as root then needs
OMPI_ALLOW_RUN_AS_ROOT=1, which is set). LIGGGHTS: see dem_inputs/liggghts.py.
"""

from __future__ import annotations

import csv
import os
import re
import shutil
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path


class EngineError(RuntimeError):
    """The engine is missing or a run of it failed; the message names the log and the case."""


@dataclass
class Engine:
    name: str
    executable: Path
    version: str
    mpirun: Path | None = None
    env: dict = field(default_factory=dict)
    prefix: list[str] = field(default_factory=list)  # e.g. stdbuf -oL (LIGGGHTS)
    # LAMMPS input syntax the decks use: "modern" (2022+: dump_modify colname, compute pair/local
    # dx dy dz ... cutoff radius, atom variables of radius) or "legacy" (29 Sep 2021, Debian 12);
    # dem_inputs.deck.finalize_decks renders legacy lines, the runner converts the raw columns
    syntax: str = "modern"

    def command(self, deck: str, log: str, np: int = 1,
                variables: dict | None = None) -> list[str]:
        base = [*self.prefix, str(self.executable), "-in", deck, "-log", log, "-nocite"]
        for name, value in (variables or {}).items():  # index variables of the deck
            base += ["-var", name, str(value)]
        if np <= 1:
            return base
        if self.mpirun is None:
            raise EngineError(f"no mpirun found beside {self.executable} or on PATH for --np {np}")
        return [str(self.mpirun), "-np", str(np), *base]


def _lammps_version(executable: Path) -> str:
    try:
        proc = subprocess.run([str(executable), "-h"], capture_output=True, text=True, timeout=60)
    except OSError as exc:
        raise EngineError(f"LAMMPS executable {executable} cannot be started ({exc})") from None
    match = re.search(r"Large-scale Atomic/Molecular Massively Parallel Simulator - (.+)",
                      proc.stdout)
    if not match:
        raise EngineError(f"{executable} -h does not identify itself as LAMMPS")
    return match.group(1).strip()


# Probe decks (run once per executable): the modern syntax, else the legacy one, else the feature
# the legacy decks need is named in the error. Each probe is a two-disk system and a 'run 0'.
_PROBE_HEAD = """units lj
dimension 2
boundary p f p
atom_style sphere
region box block 0 4 0 4 -0.5 0.5
create_box 1 box
create_atoms 1 single 1 1 0
create_atoms 1 single 1.9 1 0
set group all diameter 1.0
comm_modify vel yes
"""
PROBES = {
    "pair_style gran/hooke/history (GRANULAR package)": "pair_style gran/hooke/history 1e4 5e3 "
    "10 5 0.4 1\npair_coeff * *\nfix 1 all nve/sphere disc\n",
    "compute pair/local p1 p2 p3 and property/local patom1 patom2": "compute c all pair/local "
    "fx fy fz p1 p2 p3\ncompute i all property/local patom1 patom2\n",
    "gzip dumps (dump custom *.gz)": "compute v all stress/atom NULL virial\n"
    "dump a all custom 1 probe.*.gz id radius mass x c_v[1]\ndump_modify a sort id format float "
    "%.12g\n",
    "set density/disc": "set group all density/disc 1.0\n",
    "shell mv, fix print append, variable loop N1 N2, if": "variable f loop 2 3\n"
    "fix p all print 1 \"x\" append probe.csv screen no\nif \"$(v_f % 2) == 0\" then "
    "\"shell mv probe.csv probe2.csv\"\n",
}
MODERN_PROBE = ("variable m atom PI*radius^2\ncompute c all pair/local dx dy dz fx fy fz p1 p2 p3 "
                "cutoff radius\ncompute i all property/local patom1 patom2 cutoff radius\n"
                "dump a all custom 1 probe.*.gz id x\ndump_modify a colname x xx\n")
_SYNTAX_CACHE: dict[tuple, str] = {}


def _probe(executable: Path, body: str) -> str | None:
    """None if the deck runs, else its ERROR line ("no banner": the executable did not read it
    as LAMMPS does, e.g. a wrapper or a test stand-in)."""
    import tempfile

    with tempfile.TemporaryDirectory(prefix="dem_probe_") as tmp:
        (Path(tmp) / "in.probe").write_text(_PROBE_HEAD + body + "run 0 post no\n")
        try:
            proc = subprocess.run([str(executable), "-in", "in.probe", "-log", "none",
                                   "-nocite"], cwd=tmp, capture_output=True, text=True,
                                  timeout=60, stdin=subprocess.DEVNULL)
        except (OSError, subprocess.TimeoutExpired) as exc:
            return f"cannot run ({exc})"
        error = next((line for line in proc.stdout.splitlines() if line.startswith("ERROR")),
                     None)
        if error is None and "LAMMPS (" not in proc.stdout:
            return "no banner"
        return error or (None if proc.returncode == 0 else f"exit status {proc.returncode}")


def _version_date(version: str):
    import datetime

    try:
        return datetime.datetime.strptime(" ".join(version.split()[:3]), "%d %b %Y").date()
    except ValueError:
        return None


def lammps_syntax(executable: Path, version: str) -> str:
    """"modern" or "legacy" input syntax of this LAMMPS; EngineError naming a missing feature."""
    import datetime

    key = (str(executable), executable.stat().st_mtime_ns)
    if key not in _SYNTAX_CACHE:
        modern = _probe(executable, PROBES["pair_style gran/hooke/history (GRANULAR package)"]
                        + MODERN_PROBE)
        if modern is None:
            _SYNTAX_CACHE[key] = "modern"
        elif modern == "no banner":  # cannot probe: by the version's date (colname: 2022)
            date = _version_date(version)
            return "legacy" if date and date < datetime.date(2022, 5, 4) else "modern"
        elif _probe(executable, "".join(PROBES.values())) is None:
            _SYNTAX_CACHE[key] = "legacy"
        else:  # name the first missing feature
            base = PROBES["pair_style gran/hooke/history (GRANULAR package)"]
            for feature, body in PROBES.items():
                error = _probe(executable, body if body == base else base + body)
                if error:
                    raise EngineError(f"LAMMPS {executable} ({version}) cannot run the DEM decks: "
                                      f"it lacks {feature}: {error}")
            raise EngineError(f"LAMMPS {executable} ({version}) fails the legacy-syntax probe "
                              "of dem_inputs.engine.PROBES")
    return _SYNTAX_CACHE[key]


def find_lammps(candidates: list[Path] | None = None) -> Engine:
    """The LAMMPS engine, from ``candidates`` (default: the discovery order above)."""
    if candidates is None:
        explicit = os.environ.get("DEM_INPUTS_LMP")
        if explicit:
            candidates = [Path(explicit)]
        else:
            candidates = [Path(sys.executable).parent / "lmp"]
            on_path = shutil.which("lmp")
            if on_path:
                candidates.append(Path(on_path))
    for exe in candidates:
        if exe.is_file() and os.access(exe, os.X_OK):
            beside = exe.parent / "mpirun"
            mpirun = beside if beside.is_file() else shutil.which("mpirun")
            env = {"OMPI_ALLOW_RUN_AS_ROOT": "1", "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1"}
            version = _lammps_version(exe)
            return Engine("lammps", exe, version, Path(mpirun) if mpirun else None, env,
                          syntax=lammps_syntax(exe, version))
    tried = ", ".join(str(c) for c in candidates) or "nothing"
    raise EngineError(f"engine not found: no LAMMPS executable 'lmp' (tried {tried}); install "
                      "lammps[mpi] in this Python environment or set DEM_INPUTS_LMP")


def find_engine(name: str) -> Engine:
    if name == "lammps":
        return find_lammps()
    if name == "liggghts":
        from .liggghts import find_liggghts  # engine-specific module (imports Engine from here)

        return find_liggghts()
    raise EngineError(f"unknown engine {name!r} (allowed: lammps, liggghts)")


def _last_row(path: Path) -> dict | None:
    try:
        with path.open() as fh:
            lines = fh.read().splitlines()
    except OSError:
        return None
    if len(lines) < 2:
        return None
    header = lines[0].lstrip("# ").split(",")
    row = next(csv.reader([lines[-1]]))
    return dict(zip(header, row, strict=False)) if len(row) == len(header) else None


def first_error_line(log: Path) -> str | None:
    """The first 'ERROR' line of a LAMMPS log (or screen capture), if any."""
    try:
        for line in log.read_text(errors="replace").splitlines():
            if line.startswith("ERROR") or " ERROR" in line[:20]:
                return line.strip()
    except OSError:
        return None
    return None


def run_engine(engine: Engine, deck: str, log: str, cwd: Path, np: int, case_name: str,
               progress_file: Path, describe: Callable[[dict], str],
               say: Callable[[str], None] = print, every_s: float = 5.0,
               variables: dict | None = None) -> float:
    """Run one deck in ``cwd``; print progress every ``every_s`` seconds; return wall seconds.

    ``variables``: index variables of the deck, set with ``-var`` (e.g. first_frame, last_frame).
    Raises EngineError (naming the log and the case) if the engine exits non-zero or logs an ERROR.
    """
    screen = cwd / (Path(log).stem + ".screen")
    env = {**os.environ, **engine.env}
    start = time.monotonic()
    last_report = start
    with screen.open("w") as out:
        proc = subprocess.Popen(engine.command(deck, log, np, variables), cwd=cwd, stdout=out,
                                stderr=subprocess.STDOUT, env=env)
        try:
            while proc.poll() is None:
                time.sleep(0.2)
                if time.monotonic() - last_report >= every_s:
                    last_report = time.monotonic()
                    row = _last_row(progress_file)
                    if row:
                        say(f"[{case_name}] {describe(row)}  ({last_report - start:.0f} s)")
        except BaseException:
            proc.kill()
            proc.wait()
            raise
    wall = time.monotonic() - start
    error = first_error_line(cwd / log) or first_error_line(screen)
    if error or proc.returncode != 0:
        kind = "lost atoms" if error and "Lost atoms" in error else "engine error"
        detail = error or f"exit status {proc.returncode} (see {screen})"
        raise EngineError(f"case '{case_name}': {kind} in {cwd / log}: {detail}")
    if np > 1:
        ranks = processor_grid_ranks(cwd / log)
        if ranks is not None and ranks != np:
            raise EngineError(
                f"case '{case_name}': --np {np}, but {cwd / log} reports {ranks} MPI rank(s): "
                f"{engine.mpirun} does not belong to the MPI library {engine.executable} was "
                "built with (each rank ran its own serial copy, writing the same files)")
    return wall


def processor_grid_ranks(log: Path) -> int | None:
    """The number of MPI ranks a LAMMPS/LIGGGHTS log reports ('A by B by C MPI processor grid',
    the first one), or None if it reports none."""
    try:
        text = log.read_text(errors="replace")
    except OSError:
        return None
    match = re.search(r"(\d+) by (\d+) by (\d+) MPI processor grid", text)
    return int(match[1]) * int(match[2]) * int(match[3]) if match else None
