"""Tests of the DEM runner's engines, MPI split and restarts (dem_inputs.runner, engine, deck).

Pure-Python tests check the rendered lines (processors grid, legacy-LAMMPS syntax, continuation
deck). Tests marked ``dem`` run LAMMPS: continuation of a killed run and extension of a finished
one (from a copy of the session's tiny run, conftest.py), a 2-rank run, and the tiny case on
Debian's LAMMPS 29 Sep 2021 (/usr/bin/lmp; skipped when absent).
"""

import copy
import gzip
import json
import os
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from continuum.case import load_case
from dem_inputs import dumps, render, run_case
from dem_inputs.deck import continuation_deck, finalize_decks, legacy_syntax, processor_grid
from dem_inputs.dumps import read_dump
from dem_inputs.runner import continuation_point, restart_files
from dem_inputs.steady_state import block_standard_error

CASE_FILE = Path(__file__).parent / "data" / "tiny_plane_shear.yaml"
DEBIAN_LMP = Path("/usr/bin/lmp")


@pytest.fixture
def case():
    return load_case(CASE_FILE)


def frame_steps(run_dir: Path) -> list[int]:
    return dumps.frame_steps(run_dir / "dumps", "atoms")


def frame_file(run_dir: Path, kind: str, step: int) -> Path:
    return dumps.frame_path(run_dir / "dumps", kind, step)


def frame_text(run_dir: Path, kind: str, step: int) -> bytes:
    """The frame's content: binary bytes, or the decompressed text."""
    path = frame_file(run_dir, kind, step)
    return gzip.decompress(path.read_bytes()) if path.name.endswith(".gz") else path.read_bytes()


# ---- rendered lines (no LAMMPS needed) -----------------------------------------------------

@pytest.mark.parametrize("boundary, dim, grid", [
    ("p f p", 2, "* 1 1"),   # plane shear 2D: split along the flow (x)
    ("p f p", 3, "* 1 *"),   # plane shear 3D: x and the periodic width z
    ("m p p", 2, "1 * 1"),   # vertical chute: along the flow (y)
    ("p p m", 3, "* * 1"),   # inclined chute 3D: downslope and width, not the free surface
    ("f f p", 2, "* * 1"),   # no periodic in-plane direction (annulus): split the plane
])
def test_processor_grid_splits_periodic_in_plane_directions(boundary, dim, grid):
    assert processor_grid(boundary, dim) == grid


def test_legacy_syntax_of_the_rendered_decks(case, tmp_path):
    params = render(case, tmp_path)
    finalize_decks(tmp_path, params, "legacy")
    prepare = (tmp_path / "in.prepare.lammps").read_text()
    shear = (tmp_path / "in.shear.lammps").read_text()
    for text in (prepare, shear):  # the grid comes before the box is read
        assert text.index("processors      * 1 1") < min(
            text.find(w) for w in ("read_data", "read_restart") if w in text)
    assert "set             group all density/disc 1\n" in prepare and "radius^2" not in prepare
    assert "compute         contact all pair/local fx fy fz p1 p2 p3\n" in shear
    assert "colname" not in shear and "cutoff radius" not in shear
    assert "dumps/raw/atoms.*.bin" in shear and "c_contact[7]" not in shear
    # idempotent: a second pass finds nothing left to change
    finalize_decks(tmp_path, params, "legacy")
    assert (tmp_path / "in.shear.lammps").read_text() == shear
    # a line the rules do not know is refused, naming the deck and the feature
    with pytest.raises(ValueError, match=r"in.x: needs compute pair/local dx dy dz"):
        legacy_syntax("compute c all pair/local dx dy dz eng\n", "in.x")
    # the chute's free surface and the annulus' spin angular momentum read radius in atom-style
    # variables, which the 2021 build refuses at run time: refused before anything runs
    with pytest.raises(ValueError, match=r"in.y: needs atom-style variables of radius"):
        legacy_syntax("variable        top_edge atom y+radius\n", "in.y")
    for geometry_case in ("tiny_inclined_chute", "tiny_annular"):
        with pytest.raises(ValueError, match="atom-style variables of radius"):
            params = render(load_case(CASE_FILE.parent / f"{geometry_case}.yaml"),
                            tmp_path / geometry_case)
            finalize_decks(tmp_path / geometry_case, params, "legacy")


def test_continuation_deck_starts_from_the_restart(case, tmp_path):
    render(case, tmp_path)
    shear = (tmp_path / "in.shear.lammps").read_text()
    text = continuation_deck(shear, "shear.restart.70000")
    assert "read_restart    shear.restart.70000\n" in text and "prepare.restart" not in \
        text.replace("continuation of in.shear.lammps", "")
    live = [line for line in text.splitlines() if not line.startswith("#")]
    assert not any(line.split()[:1] in (["velocity"], ["reset_timestep"]) for line in live)
    assert " file thermo.continue.raw.csv " in text and " file thermo.raw.csv " not in text
    assert "variable        frame loop ${first_frame} ${last_frame}" in text
    with pytest.raises(ValueError, match="cannot continue"):
        continuation_deck("read_data data.initial\nrun 10\n", "shear.restart.1")


# ---- restarts ------------------------------------------------------------------------------

@pytest.mark.dem
def test_continued_run_reproduces_the_uninterrupted_one(tiny_plane_shear_run, tmp_path, case):
    """A kill after frame 16 (restart at frame 10; frames 11..16 written; no manifest, thermo
    not cleaned): --continue redoes frames 11..20 from shear.restart.70000, bit for bit (serial,
    same executable: LAMMPS restarts keep positions, velocities and contact histories exactly)."""
    ref = tiny_plane_shear_run
    m = json.loads((ref / "manifest.json").read_text())
    every = m["dump_every"]
    assert [s for s, _ in restart_files(ref)] == [20 * every, 10 * every]
    out = tmp_path / "killed"
    shutil.copytree(ref, out)
    (out / "manifest.json").unlink()
    (out / f"shear.restart.{20 * every}").unlink()
    for step in range(17 * every, 21 * every, every):
        for kind in ("atoms", "contacts"):
            frame_file(out, kind, step).unlink()
    thermo = pd.read_csv(ref / "thermo.csv")
    thermo[thermo["step"] <= 16 * every + 3 * m["thermo_every"]].to_csv(
        out / "thermo.raw.csv", index=False)
    (out / "thermo.csv").unlink()
    assert continuation_point(out, every, 20) == (10 * every, out / f"shear.restart.{10 * every}")
    kept = frame_file(out, "atoms", 5 * every).stat().st_mtime_ns
    lines = []
    manifest = run_case(case, out, say=lines.append, resume=True)
    assert manifest["status"] == "complete" and all(c["pass"] for c in manifest["checks"].values())
    assert manifest["continued_from"] == {"restart": f"shear.restart.{10 * every}",
                                          "step": 10 * every, "first_frame": 11}
    assert any("frames 11..20 of 20" in line for line in lines)
    assert frame_file(out, "atoms", 5 * every).stat().st_mtime_ns == kept
    assert frame_steps(out) == frame_steps(ref)
    for step in range(11 * every, 21 * every, every):
        assert frame_text(out, "atoms", step) == frame_text(ref, "atoms", step)
        assert frame_text(out, "contacts", step) == frame_text(ref, "contacts", step)
    assert (out / "thermo.csv").read_text() == (ref / "thermo.csv").read_text()
    assert manifest["measured"] == m["measured"]
    assert manifest["steady_state"]["criteria"] == m["steady_state"]["criteria"]
    # a complete run is left alone
    assert run_case(case, out, say=lines.append, resume=True)["continued_from"]["step"] == \
        10 * every
    assert "nothing to continue" in lines[-1]


@pytest.mark.dem
def test_extension_appends_frames_and_redoes_the_steady_state(tiny_plane_shear_run, tmp_path,
                                                              case):
    ref = tiny_plane_shear_run
    m = json.loads((ref / "manifest.json").read_text())
    every = m["dump_every"]
    out = tmp_path / "extended"
    shutil.copytree(ref, out)
    per_frame = m["measured_phase"]["strain"] / 20
    manifest = run_case(case, out, say=lambda line: None, extend_strain=0.6)
    assert manifest["status"] == "complete" and all(c["pass"] for c in manifest["checks"].values())
    assert manifest["measured_phase"]["dumps"] == 24 == manifest["checks"]["dump_frames"]["value"]
    assert manifest["measured_phase"]["end_step"] == 24 * every == manifest["steps"]["shear"]
    assert manifest["measured_phase"]["strain"] == pytest.approx(24 * per_frame)
    assert manifest["continued_from"]["step"] == 20 * every
    assert manifest["steady_state"]["end_step"] == 24 * every
    assert frame_steps(out) == [every * k for k in range(1, 25)]
    for step in (every, 20 * every):  # the run's own frames are untouched
        assert frame_text(out, "atoms", step) == frame_text(ref, "atoms", step)
    thermo = pd.read_csv(out / "thermo.csv")
    assert (np.diff(thermo["step"]) == m["thermo_every"]).all()
    assert thermo["step"].iloc[-1] == 24 * every
    assert thermo["strain"].iloc[-1] == pytest.approx(24 * per_frame)
    assert [s for s, _ in restart_files(out)] == [24 * every, 20 * every]  # two kept
    _, last = read_dump(frame_file(out, "atoms", 24 * every))
    assert len(last) == m["n_grains"]


# ---- MPI -----------------------------------------------------------------------------------

@pytest.mark.dem
def test_two_rank_run_splits_along_the_flow(tiny_plane_shear_run, tmp_path, case):
    """2 ranks, grid 2 x 1 x 1 (processors * 1 1), from the tiny run's preparation (reused: the
    decks do not depend on the rank count), a shorter measured phase (strain 1.05, 7 frames: the
    same steps per frame, hence the same thermo interval in the preparation deck)."""
    out = tmp_path / "np2"
    shutil.copytree(tiny_plane_shear_run, out)
    short = copy.deepcopy(case)
    short["run"].update(strain=1.05, dumps=7)
    manifest = run_case(short, out, np=2, say=lambda line: None)
    assert manifest["status"] == "complete" and manifest["np"] == 2 and manifest["prepare_reused"]
    assert all(c["pass"] for c in manifest["checks"].values()), manifest["checks"]
    assert manifest["checks"]["contact_force_balance"]["value"] < 1e-9
    assert "-np 2" in manifest["engine_command"]
    assert "2 by 1 by 1 MPI processor grid" in (out / "log.shear.lammps").read_text()
    assert manifest["dump_every"] == json.loads(
        (tiny_plane_shear_run / "manifest.json").read_text())["dump_every"]
    assert len(frame_steps(out)) == 7 and manifest["measured_phase"]["end_step"] == 7 * manifest[
        "dump_every"]


# ---- Debian's LAMMPS (29 Sep 2021 syntax) --------------------------------------------------

def mu_wall_series(run_dir: Path, transient_strain: float = 1.0) -> tuple[float, float]:
    """Mean wall friction -top_fx/top_fy over strain >= transient and its blocking error."""
    t = pd.read_csv(run_dir / "thermo.csv")
    t = t[t["strain"] >= transient_strain]
    mu = -(t["top_fx_per_length"] / t["top_fy_per_length"]).to_numpy()
    return float(mu.mean()), float(block_standard_error(mu))


@pytest.mark.dem
@pytest.mark.skipif(not DEBIAN_LMP.is_file(), reason="Debian's LAMMPS /usr/bin/lmp is absent "
                    "(apt-get install -y --no-install-recommends lammps)")
def test_tiny_case_on_debian_lammps(tiny_plane_shear_run, tmp_path, case):
    os.environ["DEM_INPUTS_LMP"] = str(DEBIAN_LMP)
    try:
        manifest = run_case(case, tmp_path / "debian", say=lambda line: None)
    finally:
        del os.environ["DEM_INPUTS_LMP"]
    assert manifest["engine_version"].startswith("29 Sep 2021")
    assert manifest["engine_syntax"] == "legacy"
    checks = manifest["checks"]
    assert all(c["pass"] for c in checks.values()), checks
    assert checks["contact_force_balance"]["value"] < 1e-9
    assert checks["pressure_servo"]["value"] < 0.03 and checks["dump_frames"]["value"] == 20
    # the converted contact frames have the contract's columns and only touching pairs
    header, contacts = read_dump(tmp_path / "debian" / "dumps" / "contacts.140000.bin")
    assert list(contacts.columns) == ["id1", "id2", "dx", "dy", "dz", "fx", "fy", "fz", "fnx",
                                      "fny", "fnz"]
    _, atoms = read_dump(tmp_path / "debian" / "dumps" / "atoms.140000.bin")
    assert not (tmp_path / "debian" / "dumps" / "raw").exists()
    assert {"vxx", "vyz"} <= set(atoms.columns)
    r = atoms.set_index("id")["radius"]
    dist = np.hypot(contacts["dx"], contacts["dy"])
    assert (dist < r[contacts["id1"]].to_numpy() + r[contacts["id2"]].to_numpy()).all()
    # steady wall friction: the same within the combined statistical error (3 sigma)
    mu_deb, err_deb = mu_wall_series(tmp_path / "debian")
    mu_whl, err_whl = mu_wall_series(tiny_plane_shear_run)
    assert 0.2 < mu_deb < 0.5
    assert abs(mu_deb - mu_whl) < 3 * np.hypot(err_deb, err_whl), (mu_deb, err_deb, mu_whl,
                                                                   err_whl)


def test_a_rank_count_the_log_does_not_report_is_an_error(tmp_path):
    """An mpirun of another MPI library starts np serial copies: each log says 1 rank. The
    runner reads the processor grid and fails with a message naming both executables."""
    from dem_inputs.engine import Engine, EngineError, processor_grid_ranks, run_engine

    log = tmp_path / "log.x.lammps"
    log.write_text("LAMMPS (29 Sep 2021)\n  2 by 3 by 1 MPI processor grid\n")
    assert processor_grid_ranks(log) == 6
    log.write_text("no grid here\n")
    assert processor_grid_ranks(log) is None
    # a fake 'mpirun' that runs one serial copy writing a 1-rank log
    fake = tmp_path / "mpirun"
    fake.write_text("#!/bin/sh\necho '  1 by 1 by 1 MPI processor grid' > log.x.lammps\n")
    fake.chmod(0o755)
    engine = Engine("lammps", Path("/bin/true"), "test", fake, {})
    with pytest.raises(EngineError, match=r"--np 2, but .*log.x.lammps reports 1 MPI rank"):
        run_engine(engine, "in.x.lammps", "log.x.lammps", tmp_path, 2, "fake", tmp_path / "none",
                   lambda row: "", say=lambda line: None)
