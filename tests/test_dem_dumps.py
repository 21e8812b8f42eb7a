"""The DEM run's frame files (dem_inputs/dumps.py, docs/contracts.md): LAMMPS binary atom frames,
the runner's binary contact frames (LAMMPS layout, magic DUMPLOCAL), text gz as the option
``run.dump_format: text``; both read by coarsegrain/readers.py.

The ``dem`` tests compare the session's tiny run (binary, conftest.py) with the same run redone
with text dumps: same trajectory (same preparation, deterministic serial run), so every frame agrees
to the text's %.12g and the coarse-grained fields agree."""

import copy
import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest

from coarsegrain.pipeline import coarse_grain
from coarsegrain.readers import DumpError, dump_files, iter_dump, iter_run_frames
from continuum.case import CaseError, load_case, validate_case
from dem_inputs import run_case
from dem_inputs.dumps import (
    CONTACT_COLUMNS,
    dump_count,
    frame_path,
    frame_paths,
    read_dump,
    write_binary_dump,
)

DATA = Path(__file__).parent / "data"



def test_binary_contact_frame_reads_back_exactly(tmp_path):
    rng = np.random.default_rng(1)
    data = rng.normal(size=(7, len(CONTACT_COLUMNS)))
    data[:, :2] = rng.integers(1, 300, size=(7, 2))
    box = np.array([[0.0, 20.0], [-1.2, 15.5], [-0.5, 0.5]])
    write_binary_dump(tmp_path / "contacts.10.bin", 10, CONTACT_COLUMNS, data, box, "pp ff pp",
                      kind="local")
    write_binary_dump(tmp_path / "contacts.20.bin", 20, CONTACT_COLUMNS, data[:0], box,
                      "pp ff pp", kind="local")
    frame, = iter_dump(tmp_path / "contacts.10.bin")
    assert (frame.kind, frame.step, frame.boundary) == ("local", 10, "pp ff pp")
    assert frame.columns == CONTACT_COLUMNS and np.array_equal(frame.data, data)
    assert np.array_equal(frame.box, box)
    empty, = iter_dump(tmp_path / "contacts.20.bin")
    assert empty.kind == "local" and len(empty) == 0 and empty.columns == CONTACT_COLUMNS
    header, table = read_dump(tmp_path / "contacts.10.bin")
    assert header["step"] == 10 and header["box_line"] == "ITEM: BOX BOUNDS pp ff pp"
    assert table["id1"].dtype == np.int64 and np.array_equal(table["fx"], data[:, 5])
    assert dump_count(tmp_path / "contacts.10.bin") == 7
    assert dump_count(tmp_path / "contacts.20.bin") == 0
    # sidecars and files being written are not frames
    (tmp_path / "atoms.10.bin").write_bytes((tmp_path / "contacts.10.bin").read_bytes())
    (tmp_path / "atoms.10.bin.columns").write_text(" ".join(CONTACT_COLUMNS))
    (tmp_path / "contacts.30.bin.partial").write_bytes(b"")
    atoms, contacts = dump_files(tmp_path)
    assert [p.name for p in atoms] == ["atoms.10.bin"]
    assert [p.name for p in contacts] == ["contacts.10.bin", "contacts.20.bin"]
    assert [p.name for p in frame_paths(tmp_path, "contacts")] == ["contacts.10.bin",
                                                                   "contacts.20.bin"]


@pytest.mark.parametrize("value, message", [
    ("hdf5", r"case.*key 'run.dump_format' = 'hdf5': must be one of binary, text"),
    (True, r"key 'run.dump_format' = True: must be one of binary, text"),
])
def test_dump_format_is_validated(value, message):
    case = load_case(DATA / "tiny_plane_shear.yaml")
    case["run"]["dump_format"] = value
    with pytest.raises(CaseError, match=message):
        validate_case(case)
    for fmt in ("text", "binary"):
        case["run"]["dump_format"] = fmt
        for engine in ("lammps", "liggghts"):  # LIGGGHTS: the runner converts its raw frames
            validate_case({**case, "engine": engine})


@pytest.fixture(scope="module")
def text_run(tiny_plane_shear_run, tmp_path_factory):
    """The tiny run's shear phase redone with run.dump_format: text (preparation reused)."""
    out = tmp_path_factory.mktemp("text") / "tiny_text"
    shutil.copytree(tiny_plane_shear_run, out)
    case = copy.deepcopy(load_case(DATA / "tiny_plane_shear.yaml"))
    case["run"]["dump_format"] = "text"
    manifest = run_case(case, out, say=lambda line: None)
    assert manifest["prepare_reused"] and manifest["dump_format"] == "text"
    return out


@pytest.mark.dem
def test_binary_frames_equal_text_frames_of_the_same_run(tiny_plane_shear_run, text_run):
    binary, text = dump_files(tiny_plane_shear_run), dump_files(text_run)
    assert all(p.name.endswith(".bin") for p in binary[0] + binary[1])
    assert all(p.name.endswith(".dump.gz") for p in text[0] + text[1])
    assert not list(tiny_plane_shear_run.glob("dumps/*.columns"))  # names are in the headers
    assert len(binary[0]) == len(binary[1]) == len(text[0]) == 20
    pairs = zip(iter_run_frames(*binary), iter_run_frames(*text), strict=True)
    for (atoms_b, contacts_b), (atoms_t, contacts_t) in pairs:
        for b, t in ((atoms_b, atoms_t), (contacts_b, contacts_t)):
            assert (b.step, b.kind, b.boundary, b.columns) == (t.step, t.kind, t.boundary,
                                                               t.columns)
            assert np.array_equal(b.box, t.box)
            # text holds %.12g of the same doubles
            np.testing.assert_allclose(t.data, b.data, rtol=1e-11,
                                       atol=1e-11 * np.abs(b.data).max())
    assert atoms_b.columns[-9:] == ["vxx", "vyy", "vzz", "vxy", "vxz", "vyz", "fx", "fy", "fz"]
    _, atoms = read_dump(frame_path(tiny_plane_shear_run / "dumps", "atoms", atoms_b.step))
    assert atoms["id"].dtype == np.int64 and len(atoms) == dump_count(binary[0][-1])


@pytest.mark.dem
def test_fields_from_binary_and_text_dumps_agree(tiny_plane_shear_run, text_run):
    case = load_case(tiny_plane_shear_run / "case.yaml")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fb, mb = coarse_grain([tiny_plane_shear_run], case, kernel="gaussian", width=1.0)
        ft, mt = coarse_grain([text_run], case, kernel="gaussian", width=1.0)
    assert list(fb.columns) == list(ft.columns) and len(fb) == len(ft)
    assert mb["window"] == mt["window"]
    for col in ("y", "phi", "v", "syy", "sxy", "p", "mu"):
        b, t = fb[col].to_numpy(), ft[col].to_numpy()
        np.testing.assert_allclose(b, t, rtol=1e-8, atol=1e-10 * np.nanmax(np.abs(b)))


@pytest.mark.dem
def test_truncated_binary_frame_names_file_and_frame(tiny_plane_shear_run, tmp_path):
    for kind in ("atoms", "contacts"):
        good = frame_path(tiny_plane_shear_run / "dumps", kind, 70000)
        cut = tmp_path / good.name
        cut.write_bytes(good.read_bytes()[:-50])
        with pytest.raises(DumpError, match=rf"{kind}.70000.bin: frame step 70000: truncated"):
            list(iter_dump(cut))
        cut.write_bytes(good.read_bytes()[:60])  # inside the header
        with pytest.raises(DumpError, match=rf"{kind}.70000.bin: frame step 70000: truncated"):
            list(iter_dump(cut))
