"""The ``msbook`` command line: JSON on stdout, one-line errors on stderr with exit status 2.

msbook theory --setting well-specified --a 0.5 --H 5
msbook theory --system system.json --H 5
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Sequence
from typing import NoReturn

import numpy as np

from msbook.asymptotics import irreducible_error, reducible_errors
from msbook.systems import LinearSystem, load_system, well_specified_system

MAX_HORIZON = 1000
"""Largest H accepted on the command line (the closed forms cost O(H^2) blocks)."""


class UsageError(Exception):
    """Bad command-line input; reported as one line on stderr with exit status 2."""


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line and exit status 2, never a traceback."""

    def error(self, message: str) -> NoReturn:
        raise UsageError(message)


def _horizon(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"H must be an integer, got {text!r}") from None
    if not 1 <= value <= MAX_HORIZON:
        raise argparse.ArgumentTypeError(f"H must be between 1 and {MAX_HORIZON}, got {value}")
    return value


def _finite_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not np.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``msbook`` and its subcommands."""
    parser = _Parser(prog="msbook", description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    theory = commands.add_parser(
        "theory",
        help="closed-form asymptotic errors of SS, I and MS",
        description="Closed-form errors of the single-step (SS), intermediate (I) and "
        "multi-step (MS) predictors, Props III.1-III.3.",
    )
    source = theory.add_mutually_exclusive_group(required=True)
    source.add_argument(
        "--setting",
        choices=["well-specified"],
        help="a system of the paper (with --a)",
    )
    source.add_argument(
        "--system",
        metavar="FILE.json",
        help='a JSON file {"A": ..., "B": ..., "Bw": ..., "C": ..., "Dv": ...} of nested lists',
    )
    theory.add_argument("--a", type=_finite_float, help="the parameter a of the paper's system")
    theory.add_argument("--H", type=_horizon, required=True, help="the horizon H >= 1")
    return parser


def _theory_system(args: argparse.Namespace) -> LinearSystem:
    if args.system is not None:
        if args.a is not None:
            raise UsageError("--a applies to --setting, not to --system")
        return load_system(args.system)
    if args.a is None:
        raise UsageError(f"--setting {args.setting} needs --a")
    return well_specified_system(args.a)


def theory(args: argparse.Namespace) -> dict:
    """The ``msbook theory`` report as a JSON-ready dict."""
    system = _theory_system(args)
    if not system.is_well_specified:
        raise UsageError(
            "this system is misspecified (C != I or D_v != 0); only the well-specified "
            "closed forms of Section III are implemented so far"
        )
    reducible = reducible_errors(system, args.H)
    report = {
        "setting": "well-specified",
        "H": args.H,
        "reducible": reducible,
        "irreducible": irreducible_error(system, args.H),
        "ordering_SS_le_I_le_MS": bool(reducible["SS"] <= reducible["I"] <= reducible["MS"]),
        "rho_A": system.spectral_radius,
        "system": system.to_dict(),
    }
    if args.a is not None:
        report["a"] = args.a
    return report


COMMANDS = {"theory": theory}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``msbook`` console script; returns the exit status."""
    try:
        args = build_parser().parse_args(argv)
        report = COMMANDS[args.command](args)
    except (UsageError, ValueError) as error:
        message = " ".join(str(error).split())
        print(f"msbook: error: {message}", file=sys.stderr)
        return 2
    try:
        sys.stdout.write(json.dumps(report, indent=2) + "\n")
        sys.stdout.flush()
    except BrokenPipeError:  # e.g. piped into `head`: the reader has gone, nothing to report
        sys.stdout = open(os.devnull, "w")  # noqa: SIM115
    return 0


if __name__ == "__main__":
    sys.exit(main())
