"""The command line's defaults are the library's: each default of ``python -m continuum
<subcommand>`` equals the default of the function or options dataclass it is passed to (both read
:mod:`continuum.options`), so that changing one side alone fails here."""

from __future__ import annotations

import argparse
import dataclasses
import inspect

import pytest

from continuum.__main__ import INVERSE_DRIVES, build_parser


def defaults(sub: str) -> dict:
    """dest -> default of the subcommand's options."""
    parser = build_parser()
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return {a.dest: a.default for a in action.choices[sub]._actions}


def signature_defaults(function) -> dict:
    return {name: p.default for name, p in inspect.signature(function).parameters.items()
            if p.default is not inspect.Parameter.empty}


def field_defaults(cls) -> dict:
    return {f.name: f.default for f in dataclasses.fields(cls)}


def test_calibrate_defaults_are_the_library_defaults():
    from continuum.calibration import bulk_point, calibrate
    from continuum.xi_direct import DirectOptions
    from continuum.xi_inverse import InverseOptions

    cli = defaults("calibrate")
    library = signature_defaults(calibrate)
    direct, inverse = field_defaults(DirectOptions), field_defaults(InverseOptions)
    pairs = {  # option dest: (its default in the library, where)
        "law": (library["law"], "calibrate(law)"),
        "wall_margin": (library["wall_margin"], "calibrate(wall_margin)"),
        "method": (library["method"], "calibrate(method)"),
        "bootstrap": (library["bootstrap"], "calibrate(bootstrap)"),
        "bootstrap_seed": (library["bootstrap_seed"], "calibrate(bootstrap_seed)"),
        "xi_window": (direct["window"], "DirectOptions.window"),
        "xi_wall_margin": (direct["wall_margin"], "DirectOptions.wall_margin"),
        "xi_significance": (direct["z"], "DirectOptions.z"),
        "xi_noise_replicas": (direct["noise_replicas"], "DirectOptions.noise_replicas"),
        "A_bounds": (inverse["A_bounds"], "InverseOptions.A_bounds"),
        "rate_floor": (inverse["rate_floor"], "InverseOptions.rate_floor"),
        "inverse_drive": (inverse["drive"], "InverseOptions.drive"),
    }
    for dest, (expected, where) in pairs.items():
        got = cli[dest]
        assert (tuple(got) if dest == "A_bounds" else got) == expected, (dest, got, where)
    # --xi-wall-margin feeds both fits; the local bulk's margin is calibrate's and bulk_point's
    assert inverse["wall_margin"] == direct["wall_margin"]
    assert signature_defaults(bulk_point)["wall_margin"] == library["wall_margin"]
    assert cli["inverse_drive"] in INVERSE_DRIVES
    assert cli["no_kinematic_g"] is (not library["kinematic_g"])
    assert cli["no_xi_kernel_correction"] is (not direct["kernel_correction"])


def test_evolve_and_hstop_defaults_are_the_library_defaults():
    from continuum.dynamic import relax, setup_from_case
    from continuum.hstop import hstop_case, hstop_numeric

    cli, library = defaults("evolve"), signature_defaults(relax)
    for dest in ("t0", "dt", "growth", "tol", "max_steps"):
        assert cli[dest] == library[dest], (dest, cli[dest], library[dest])
    assert cli["form"] == signature_defaults(setup_from_case)["form"]
    assert cli["nodes"] == signature_defaults(setup_from_case)["nodes"]
    hstop = defaults("hstop")
    assert hstop["nodes"] == signature_defaults(hstop_case)["nodes"] == \
        signature_defaults(hstop_numeric)["nodes"]


def test_solve_defaults_are_the_library_defaults():
    from continuum.steady import solve

    cli, library = defaults("solve"), signature_defaults(solve)
    assert (cli["model"], cli["nodes"]) == (library["model"], library["nodes"])


@pytest.mark.parametrize("sub", ["calibrate", "evolve", "hstop", "solve"])
def test_the_library_defaults_come_from_continuum_options(monkeypatch, sub):
    """The parser reads its defaults from continuum.options at build time: a changed constant
    changes the option (the library's side is checked against the parser above)."""
    import continuum.__main__ as cli

    names = {"calibrate": ("XI_WINDOW", "xi_window"), "evolve": ("RELAX_DT", "dt"),
             "hstop": ("HSTOP_NODES", "nodes"), "solve": ("DEFAULT_NODES", "nodes")}
    constant, dest = names[sub]
    monkeypatch.setattr(cli, constant, 12345)
    assert defaults(sub)[dest] == 12345
