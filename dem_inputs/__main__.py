"""Command line: ``python -m dem_inputs run CASE.yaml --out DIR [--engine ENGINE] [--np N]``.

``--continue`` goes on with a killed run in DIR from its last restart file; ``--extend-strain S``
lengthens a finished (or killed) run by strain S (docs/dem.md, "Restarts").

Also ``python -m dem_inputs render CASE.yaml --out DIR`` (decks and initial data only, no run).
Exit status 0 on a complete run; 2 on bad input (case file, arguments), 1 when the run itself
fails (engine missing, a check failed: the manifest says ``failed``); each with a one-line reason
on stderr.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from granular_case.case import CaseError, load_case

# the runner (numpy, pandas, scipy) is imported once the arguments and the case file are read


class _OneLineParser(argparse.ArgumentParser):
    """argparse errors (unknown option, bad choice, ...) as one line on stderr, exit status 2."""

    def error(self, message: str):
        self.exit(2, f"dem_inputs: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    """The parser of ``run`` and ``render`` (light: the case contract only)."""
    parser = _OneLineParser(prog="python -m dem_inputs", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="render and run one case (preparation, then shear)")
    ren = sub.add_parser("render", help="write the decks and initial data only")
    for p in (run, ren):
        p.add_argument("case", type=Path, help="case YAML file")
        p.add_argument("--out", type=Path, required=True, help="run directory")
    run.add_argument("--engine", choices=("lammps", "liggghts"), help="override the case's engine")
    run.add_argument("--np", type=int, default=None, help="MPI ranks (default: case run.np or 1)")
    run.add_argument("--continue", dest="resume", action="store_true",
                     help="continue the run in --out from its last restart (killed runs)")
    run.add_argument("--extend-strain", type=float, default=None, metavar="S",
                     help="extend the run in --out by strain S (new frames appended)")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        case = load_case(args.case)
        if args.command == "render":
            from .runner import render

            params = render(case, args.out, str(args.case))
            print(f"{args.out}: {params['n_grains']} grains, dt {params['contact_law']['dt']:.4g}, "
                  f"{params['prepare_steps']} + {params['shear_steps']} steps")
            return 0
        np_ranks = args.np if args.np is not None else case.get("run", {}).get("np", 1)
        if np_ranks < 1:
            raise CaseError(f"--np {np_ranks}: must be a positive integer")
        if args.extend_strain is not None and not args.extend_strain > 0:
            raise CaseError(f"--extend-strain {args.extend_strain}: must be > 0")
        from .runner import run_case

        manifest = run_case(case, args.out, engine=args.engine, np=np_ranks,
                            source=str(args.case), resume=args.resume,
                            extend_strain=args.extend_strain)
    except CaseError as exc:  # bad input: before any run
        print(f"dem_inputs: {exc}", file=sys.stderr)
        return 2
    except Exception as exc:
        from .runner import DemRunError

        if not isinstance(exc, DemRunError):
            raise
        print(f"dem_inputs: {exc}", file=sys.stderr)  # the run failed (its manifest says so)
        return 1
    print(f"dem_inputs: case '{manifest['case']}' complete in {manifest['wall_clock_s']:.1f} s: "
          f"{args.out / 'manifest.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
