"""The ``msbook`` command line: JSON on stdout, one-line errors on stderr with exit status 2.

msbook theory --setting well-specified --a 0.5 --H 5
msbook theory --system system.json --H 5
msbook advise --system system.json --H 5 --N 500
msbook control --setting well-specified --a 0.9 --H 20
msbook reproduce fig1 --scale paper --out results
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import NoReturn

import numpy as np

from msbook import experiments  # its modules load on first use (advise --data, --monte-carlo)
from msbook.fit.estimators import ESTIMATORS
from msbook.models.rollout import true_predictor
from msbook.models.systems import (
    LinearSystem,
    example_system,
    load_system,
    misspecified_controlled_system,
    misspecified_system,
    well_specified_system,
)
from msbook.run.compilation_cache import enable_compilation_cache
from msbook.theory import advice, control_asymptotics
from msbook.theory import control as control_module
from msbook.theory.asymptotics import noise_floor, reducible_errors
from msbook.theory.limits import (
    multi_step_bias_paper,
    paper_single_step_coefficient,
    single_step_bias_paper,
    single_step_spectral_radius,
    system_limits,
)

SETTINGS = {
    "well-specified": well_specified_system,
    "misspecified": misspecified_system,
    "example": example_system,
}
"""The paper's systems: Section III-C, Section IV-B (both with --a) and the Example of IV."""
FIXED_SETTINGS = {"example"}
"""Settings that take no --a."""
CONTROL_SETTINGS = {
    "well-specified": well_specified_system,
    "misspecified": misspecified_controlled_system,
}
"""The systems of Section V: the misspecified one gets the input B = [0, 1]^T."""

COMMAND_LINE_MAX_HORIZON = 1000
"""Largest H that `theory` and `control` accept (the closed forms cost O(H^2) blocks)."""
ADVISE_MAX_HORIZON = 80
"""Largest H of ``msbook advise`` (its lag sums cost O(H^3): about 2 s at H = 80 on the paper's
systems, on one core)."""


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
    if not 1 <= value <= COMMAND_LINE_MAX_HORIZON:
        raise argparse.ArgumentTypeError(
            f"H must be between 1 and {COMMAND_LINE_MAX_HORIZON}, got {value}"
        )
    return value


def _finite_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not np.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def _integer(name: str, smallest: int, requirement: str):
    """An argparse type: an integer >= ``smallest`` (else "NAME must be <requirement>")."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be an integer, got {text!r}") from None
        if value < smallest:
            raise argparse.ArgumentTypeError(f"{name} must be {requirement}, got {value}")
        return value

    return parse


_datasets = _integer("DATASETS", 2, "at least 2")
_length = _integer("N", 1, "a positive integer")


def _add_system_arguments(
    command: argparse.ArgumentParser, settings: list[str], setting_help: str
) -> argparse._MutuallyExclusiveGroup:
    """--setting | --system, --a and --H: how every subcommand names its system.

    Returns the group of --setting and --system, for a subcommand that adds another source.
    """
    source = command.add_mutually_exclusive_group(required=True)
    source.add_argument("--setting", choices=settings, help=setting_help)
    source.add_argument(
        "--system",
        metavar="FILE.json",
        help='a JSON file {"A": ..., "B": ..., "Bw": ..., "C": ..., "Dv": ...} of nested lists',
    )
    command.add_argument("--a", type=_finite_float, help="the parameter a of the paper's system")
    command.add_argument("--H", type=_horizon, required=True, help="the horizon H >= 1")
    return source


THEORY_OUTPUT = (
    "Output, well-specified systems (C = I, D_v = 0): 'reducible' {SS, I, MS}, each "
    "lim N E[L(G_N) - L(G*)], and 'noise_floor', ||Gamma_w||_F^2 = L(G*). Otherwise 'setting': "
    "'misspecified', 'bias' {SS, I, MS}, each lim E L(G_N) from stationary second moments "
    "(inputs allowed), 'rho_A', 'rho_single_step' and, when B = 0, the paper's formulas as "
    "printed; 'converged' says, per predictor, whether its population minimum converged."
)
"""What ``msbook theory`` prints (its ``--help`` epilogue)."""
CONTROL_OUTPUT = (
    "Output: the MPC gain of the true predictor with its closed-loop spectral radius, average "
    "cost and the LQR optimum, and 'second_order' {SS, I, MS}, the constants "
    "c_X = lim N E[J(K(G_N)) - J(K(G*))] of the corrected Prop. V.1 with "
    "'cost_gradient_norm' (well-specified); or the population-limit controllers of SS, I and "
    "MS under 'population' (misspecified; an unstable loop's cost is null)."
)
"""What ``msbook control`` prints (its ``--help`` epilogue)."""
ADVISE_OUTPUT = (
    "Output: 'bias', 'variance_constant' and 'expected_loss' (each {SS, I, MS}), 'best', "
    "'crossover_N' (the pairs that cross, N* = (v_Y - v_X) / (B(X) - B(Y))), 'best_by_N', "
    "'well_specified', 'reliable_from_N' (below it the 1/N expansion is not to be trusted) and "
    "'warnings' (N below that length, C B = 0). With --monte-carlo DATASETS, 'monte_carlo': "
    "'expected_loss' {SS, I, MS} at N with standard errors, 'best', 'best_is_clear', and "
    "'crossover_N' with the theory's and the Monte Carlo's N* (and its standard error); "
    "'best' then follows the simulation ('decided_by': 'simulation', 'theory_best' keeps the "
    "theory's). With --data: the theory of the identified model with the mean estimated, the "
    "simulation of that model ('monte_carlo', by default wherever N is below reliable_from_N), "
    "a backtest on the series ('backtest': rolling windows of N rows scored on the rows after "
    "them, with a test calibrated for overlapping windows and its 'effective_blocks'), "
    "'best' by 'decision_rule' with 'decided_by' and 'decision' (each source's best and "
    "whether it is clear), 'identified', and 'identification_bootstrap' (the share of refits "
    "of the identified model naming each predictor; not a probability that it wins)."
)
"""What ``msbook advise`` prints (its ``--help`` epilogue)."""


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``msbook`` and its subcommands."""
    parser = _Parser(prog="msbook", description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    theory = commands.add_parser(
        "theory",
        help="closed-form asymptotic errors of SS, I and MS",
        description="Closed-form errors of the single-step (SS), intermediate (I) and "
        "multi-step (MS) predictors, Props III.1-III.3.",
        epilog=THEORY_OUTPUT,
    )
    _add_system_arguments(
        theory,
        sorted(SETTINGS),
        "a system of the paper: well-specified or misspecified (with --a), or example",
    )
    control = commands.add_parser(
        "control",
        help="MPC gains K(G) and their closed loops (Section V)",
        description="The MPC gain of the true predictor (well-specified) or of the population "
        "limits of SS, I and MS (misspecified), their closed-loop spectral radius and cost.",
        epilog=CONTROL_OUTPUT,
    )
    _add_system_arguments(
        control, sorted(CONTROL_SETTINGS), "the paper's system with input B = [0, 1]^T (with --a)"
    )
    advise_command = commands.add_parser(
        "advise",
        help="which predictor to fit on N samples: E L = B + v / N and the crossovers",
        description="The expected loss B(X) + v_X / N of SS, I and MS at the dataset length N, "
        "the best of the three, the lengths N* at which they cross, and warnings where the "
        "1/N expansion or the single-step model cannot be trusted (closed forms).",
        epilog=ADVISE_OUTPUT,
    )
    source = _add_system_arguments(
        advise_command,
        sorted(SETTINGS),
        "a system of the paper: well-specified or misspecified (with --a), or example",
    )
    source.add_argument(
        "--data",
        metavar="FILE.csv",
        help="a recorded series (header row, one column per signal): the theory and the "
        "simulation of a model identified from it, and a backtest on it; best by a stated rule",
    )
    advise_command.add_argument(
        "--N",
        type=_length,
        help="the dataset length N (one rollout); required unless --data, where it defaults "
        "to the number of rows",
    )
    advise_command.add_argument(
        "--inputs", metavar="COL,...", help="--data: the columns that are inputs u_t"
    )
    advise_command.add_argument(
        "--order",
        type=_integer("--order", 1, "at least 1"),
        help="--data: the model order n (default: chosen by BIC among 1..6)",
    )
    advise_command.add_argument(
        "--bootstrap",
        type=_integer("--bootstrap", 0, "at least 0"),
        default=20,
        metavar="REPLICATES",
        help="--data: refits of the identified model for 'identification_bootstrap' "
        "(default 20; 0: none)",
    )
    advise_command.add_argument(
        "--stationary-start",
        action="store_true",
        help="the data start at stationarity (default: from x_0 = 0, as the book simulates)",
    )
    advise_command.add_argument(
        "--monte-carlo",
        type=_datasets,
        metavar="DATASETS",
        help="also the finite-N answer by simulation on DATASETS datasets: E L at N and the "
        "crossovers, with standard errors (under 'monte_carlo'); best follows it (with --data: "
        "unless the backtest is clear)",
    )
    advise_command.add_argument(
        "--seed",
        type=int,
        default=0,
        help="seed of the simulations and the identification bootstrap (default 0)",
    )
    reproduce = commands.add_parser(
        "reproduce",
        help="a figure of the paper at reduced or paper scale (resumable)",
        description="Compute a figure's Monte Carlo in chunks (resumable; sharded over all JAX "
        "devices) and write results.npz, summary.json and the figure (PNG, SVG) to DIR/FIGURE.",
    )
    reproduce.add_argument(
        "figure",
        metavar="FIGURE",
        help="fig1 ... fig6, crossovers, finite_n, control_constants, all (these), or real-series",
    )
    reproduce.add_argument("--scale", default="reduced", help="reduced (default) or paper")
    reproduce.add_argument("--out", default="reproduce-results", metavar="DIR")
    reproduce.add_argument("--seed", type=int, default=0, help="seed of the datasets (default 0)")
    reproduce.add_argument(
        "--every-n", action="store_true", help="paper scale: every integer N, not 200+ values"
    )
    reproduce.add_argument("--datasets", type=int, help="override the number of datasets")
    reproduce.add_argument("--chunk-size", type=int, help="datasets per saved chunk")
    reproduce.add_argument(
        "--workers",
        type=int,
        help="processes computing chunks side by side (default: one per CPU core on a "
        "CPU-only JAX, else 1); the numbers do not depend on it",
    )
    reproduce.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser


def _resolve_system(args: argparse.Namespace, settings: dict) -> LinearSystem:
    """The system named by --system FILE, or by --setting (with --a unless it is fixed)."""
    if args.system is not None:
        if args.a is not None:
            raise UsageError("--a applies to --setting, not to --system")
        return load_system(args.system)
    if args.setting in FIXED_SETTINGS:
        if args.a is not None:
            raise UsageError(f"--setting {args.setting} is a fixed system and takes no --a")
        return settings[args.setting]()
    if args.a is None:
        raise UsageError(f"--setting {args.setting} needs --a")
    return settings[args.setting](args.a)


def _ordered(values: dict[str, float], order: tuple[str, ...], rtol: float = 1e-9) -> bool:
    """Whether values[order[0]] <= values[order[1]] <= ... up to rounding (relative rtol)."""
    scale = max(abs(v) for v in values.values())
    return all(
        values[low] <= values[high] + rtol * scale
        for low, high in zip(order[:-1], order[1:], strict=True)
    )


def _misspecified_report(system: LinearSystem, horizon: int) -> dict:
    """Section IV: the three biases B(X), by the direct route, and the paper's formulas."""
    limits = system_limits(system, horizon)
    errors, converged = limits.losses, limits.converged
    report = {
        "setting": "misspecified",
        "H": horizon,
        "bias": {name: value if converged[name] else None for name, value in errors.items()},
        "converged": converged,
        "ordering_MS_le_I_le_SS": _ordered(errors, ("MS", "I", "SS"))
        if all(converged.values())
        else None,
        "rho_A": system.spectral_radius,
        "rho_single_step": single_step_spectral_radius(system),
    }
    sensor = system.Dv @ system.Dv.T
    if not np.any(system.B) and np.linalg.matrix_rank(sensor) == system.output_dim:
        report["paper_formulas_as_written"] = {
            "bias_SS": single_step_bias_paper(system, horizon),
            "bias_MS": multi_step_bias_paper(system, horizon),
            "rho_single_step": float(
                np.max(np.abs(np.linalg.eigvals(paper_single_step_coefficient(system))))
            ),
        }
    return report


def theory(args: argparse.Namespace) -> dict:
    """The ``msbook theory`` report as a JSON-ready dict."""
    system = _resolve_system(args, SETTINGS)
    if not system.is_well_specified:
        report = _misspecified_report(system, args.H)
        report["system"] = system.to_dict()
        if args.a is not None:
            report["a"] = args.a
        return report
    reducible = reducible_errors(system, args.H)
    report = {
        "setting": "well-specified",
        "H": args.H,
        "reducible": reducible,
        "noise_floor": noise_floor(system, args.H),
        "ordering_SS_le_I_le_MS": _ordered(reducible, ESTIMATORS),
        "rho_A": system.spectral_radius,
        "system": system.to_dict(),
    }
    if args.a is not None:
        report["a"] = args.a
    return report


def _advise_data(args: argparse.Namespace) -> dict:
    """``msbook advise --data``: :func:`msbook.experiments.data_advice.advise_from_series`."""
    if args.a is not None:
        raise UsageError("--a applies to --setting, not to --data")
    if args.stationary_start:
        raise UsageError("--stationary-start is implied by --data (a recorded series)")
    names = tuple(name.strip() for name in args.inputs.split(",")) if args.inputs else ()
    series = experiments.data_advice.read_series(args.data, names)
    return experiments.data_advice.advise_from_series(
        series,
        args.H,
        args.N,
        args.order,
        bootstrap=args.bootstrap,
        seed=args.seed,
        monte_carlo=args.monte_carlo,
    )


def advise(args: argparse.Namespace) -> dict:
    """The ``msbook advise`` report as a JSON-ready dict (:func:`msbook.theory.advice.advise`)."""
    if args.H > ADVISE_MAX_HORIZON:
        raise UsageError(f"H must be at most {ADVISE_MAX_HORIZON} for advise, got {args.H}")
    if args.data is not None:
        enable_compilation_cache()  # a second call on data of the same shapes compiles nothing
        return _advise_data(args)
    for option in ("inputs", "order"):
        if getattr(args, option) is not None:
            raise UsageError(f"--{option} applies to --data")
    if args.N is None:
        raise UsageError("--N is required with --setting or --system")
    system = _resolve_system(args, SETTINGS)
    report = advice.advise(system, args.H, args.N, stationary_start=args.stationary_start).to_json()
    report["decided_by"] = "theory"
    if args.monte_carlo is not None:
        report["monte_carlo"] = experiments.finite_n_checks.monte_carlo_advice(
            system, args.H, args.N, args.monte_carlo, args.seed, args.stationary_start
        )
        # the simulation is the finite-N answer: best follows it, never the 1/N theory against it
        report["theory_best"] = report["best"]
        report["best"] = report["monte_carlo"]["best"]
        report["decided_by"] = "simulation"
    report["system"] = system.to_dict()
    if args.a is not None:
        report["a"] = args.a
    return report


def _loop_report(system: LinearSystem, K: np.ndarray) -> dict:
    loop = control_module.closed_loop(system, K)
    return {
        "K": np.asarray(K).tolist(),
        "rho": float(loop.spectral_radius),
        "stabilizing": bool(loop.spectral_radius < 1),
        "cost": advice.finite_or_none(loop.cost),
    }


def control(args: argparse.Namespace) -> dict:
    """The ``msbook control`` report as a JSON-ready dict."""
    system = _resolve_system(args, CONTROL_SETTINGS)
    if system.input_dim == 0 or not np.any(system.B):
        raise UsageError("B: control needs a system with inputs (B != 0)")
    d_y, d_u, horizon = system.output_dim, system.input_dim, args.H
    report: dict = {"H": horizon, "rho_A": system.spectral_radius}
    if args.a is not None:
        report["a"] = args.a
    if system.is_well_specified:
        G_star = true_predictor(system.A, system.B, horizon)
        K_star = np.asarray(control_module.feedback_gain(G_star, d_y, d_u))
        loop = _loop_report(system, K_star)
        K_lqr, lqr_cost = control_module.lqr(system)
        report["second_order"] = control_asymptotics.second_order_constants(system, horizon)
        report["cost_gradient_norm"] = control_asymptotics.cost_gradient_norm(system, horizon)
        report.update(
            setting="well-specified",
            K_star=loop["K"],
            rho_closed_loop=loop["rho"],
            stabilizing=loop["stabilizing"],
            cost=loop["cost"],
            lqr_gain=K_lqr.tolist(),
            lqr_cost=lqr_cost,
            cost_gap=None if loop["cost"] is None else loop["cost"] - lqr_cost,
        )
        return report
    report["setting"] = "misspecified"
    limits = system_limits(system, horizon)
    converged = limits.converged
    report["population"] = {
        name: {**_loop_report(system, K), "converged": converged[name]}
        if converged[name]
        else {"K": None, "rho": None, "stabilizing": None, "cost": None, "converged": False}
        for name, K in control_module.population_gains(system, horizon, limits).items()
    }
    return report


def reproduce(args: argparse.Namespace) -> dict:
    """``msbook reproduce``: run (or resume) each requested figure, return their summaries."""
    # imported here: the other commands start without the runs' machinery
    from msbook.run import real_series
    from msbook.run import reproduce as reproduce_module

    enable_compilation_cache()  # reruns and resumed runs load compiled programs from disk
    if args.figure == real_series.FIGURE:
        if args.scale != "reduced" or args.datasets or args.chunk_size or args.every_n:
            raise UsageError("real-series has one scale and takes no dataset options")
        progress = not args.no_progress
        return {args.figure: real_series.reproduce_real_series(Path(args.out), args.seed, progress)}
    figures = list(reproduce_module.FIGURES) if args.figure == "all" else [args.figure]
    runs = [
        reproduce_module.make_run(
            figure, args.scale, args.seed, args.every_n, args.datasets, args.chunk_size
        )
        for figure in figures
    ]
    if args.workers is not None and args.workers < 1:
        raise reproduce_module.ReproduceError(f"--workers must be >= 1, got {args.workers}")
    return {
        run.figure: reproduce_module.execute(
            run, Path(args.out), progress=not args.no_progress, workers=args.workers
        )
        for run in runs
    }


COMMANDS = {"theory": theory, "advise": advise, "control": control, "reproduce": reproduce}


QUICK_XLA_FLAGS = "--xla_backend_optimization_level=0 --xla_cpu_use_fusion_emitters=false"
"""XLA options for the commands that answer one question (``theory``, ``advise``, ``control``):
their programs run once, on small problems, so compiling in about half the time (no LLVM
optimisation, elemental emitters) matters more than how fast they run; the calls at scale of
the programs that stream over the data keep backend optimisation level 1
(:mod:`msbook.models.compile_options`). Set only where the user has set no ``XLA_FLAGS``, and
only before JAX starts its backend; the numbers differ from the defaults' by rounding."""


def _quick_compilation() -> None:
    """Compile fast for a one-question command (:data:`QUICK_XLA_FLAGS`), if still possible."""
    from jax._src import xla_bridge

    if "XLA_FLAGS" in os.environ or xla_bridge._backends:  # the user's choice, or too late
        return
    os.environ["XLA_FLAGS"] = QUICK_XLA_FLAGS
    os.environ.setdefault("MSBOOK_STREAMING_XLA_LEVEL", "1")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``msbook`` console script; returns the exit status."""
    try:
        args = build_parser().parse_args(argv)
        if argv is None and args.command != "reproduce":  # the console script, not a caller
            _quick_compilation()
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
    failed = _unconverged(report)
    if failed:
        print(
            f"msbook: error: the population minimum of {', '.join(failed)} did not converge "
            "(its numbers are reported as null)",
            file=sys.stderr,
        )
        return NOT_CONVERGED
    return 0


NOT_CONVERGED = 3
"""Exit status when a reported population minimum did not converge (2 is bad input)."""


def _unconverged(report: dict) -> list[str]:
    """Names of the predictors whose population minimum did not converge, if any."""
    flags = dict(report.get("converged", {}))
    for name, entry in report.get("population", {}).items():
        flags[name] = entry.get("converged", True)
    return [name for name, ok in flags.items() if not ok]


if __name__ == "__main__":
    sys.exit(main())
