"""Shared pytest fixtures: real tiny DEM runs, each run once per test session into a temporary
directory (the run directory of docs/contracts.md: manifest.json, thermo.csv,
dumps/atoms.<step>.bin, dumps/contacts.<step>.bin (LAMMPS binary, the default run.dump_format),
...). Skipped when no LAMMPS executable is found.

- ``tiny_plane_shear_run``: tests/data/tiny_plane_shear.yaml (~250 disks, H = 12, L = 20, V = 1 so
  I ~ 0.08, strain 3, 20 frames; a few seconds on one core).
- ``long_plane_shear_run``: the same case sheared 4x longer (strain 12, 400 frames): time averages
  good to a few % for the momentum-balance checks of coarse-graining.
- ``long_annular_run``: a tiny 2D annular shear run long enough for a steady window
  (~300 disks, strain 5, 100 frames; ~45 s).
- ``long_inclined_chute_run``: a tiny 2D inclined chute flowing for 80 sqrt(d/g) (~130 disks,
  160 frames; ~12 s).
"""

from pathlib import Path

import pytest

DATA = Path(__file__).parent / "data"


def run_tiny_case(tmp_path_factory, case_file: Path) -> Path:
    """Run the case in ``case_file`` with the project's LAMMPS; return its run directory."""
    from continuum.case import load_case
    from dem_inputs import run_case
    from dem_inputs.engine import EngineError, find_lammps

    try:
        find_lammps()
    except EngineError as exc:
        pytest.skip(str(exc))
    out = tmp_path_factory.mktemp("dem") / case_file.stem
    run_case(load_case(case_file), out, say=lambda line: None)
    return out


@pytest.fixture(scope="session")
def tiny_plane_shear_case_file() -> Path:
    return DATA / "tiny_plane_shear.yaml"


@pytest.fixture(scope="session")
def tiny_plane_shear_run(tmp_path_factory, tiny_plane_shear_case_file) -> Path:
    return run_tiny_case(tmp_path_factory, tiny_plane_shear_case_file)


@pytest.fixture(scope="session")
def long_plane_shear_run(tmp_path_factory) -> Path:
    return run_tiny_case(tmp_path_factory, DATA / "long_plane_shear.yaml")


@pytest.fixture(scope="session")
def long_annular_run(tmp_path_factory) -> Path:
    return run_tiny_case(tmp_path_factory, DATA / "long_annular.yaml")


@pytest.fixture(scope="session")
def long_inclined_chute_run(tmp_path_factory) -> Path:
    return run_tiny_case(tmp_path_factory, DATA / "long_inclined_chute.yaml")
