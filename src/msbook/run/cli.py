"""The ``msbook`` command line: JSON on stdout, one-line errors on stderr with exit status 2.

msbook theory --setting well-specified --a 0.5 --H 5
msbook theory --system system.json --H 5
msbook advise --system system.json --H 5 --N 500
msbook forecast --data series.csv --H 5 --N 500
msbook control --setting well-specified --a 0.9 --H 20
msbook reproduce fig1 --scale paper --out results
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import textwrap
from collections.abc import Sequence
from pathlib import Path
from typing import NoReturn

import numpy as np

from msbook import experiments  # its modules load on first use (advise --data, --monte-carlo)
from msbook.models.lags import minimum_lagged_length
from msbook.models.predictors import ESTIMATORS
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
from msbook.theory.finite_sample import finite_sample_constants
from msbook.theory.limits import (
    multi_step_bias_paper,
    paper_single_step_coefficient,
    single_step_bias_paper,
    single_step_spectral_radius,
    system_limits,
)

__all__ = [
    "ADVISE_INTRO",
    "ADVISE_KEYS",
    "ADVISE_MAX_HORIZON",
    "ADVISE_OUTPUT",
    "BRIEF_KEYS",
    "COMMANDS",
    "COMMAND_LINE_MAX_HORIZON",
    "CONTROL_OUTPUT",
    "CONTROL_SETTINGS",
    "FIXED_SETTINGS",
    "FORECAST_OUTPUT",
    "INTERRUPTED",
    "NOT_CONVERGED",
    "QUICK_XLA_FLAGS",
    "SETTINGS",
    "THEORY_DEPRECATED_KEYS",
    "THEORY_OUTPUT",
    "main",
]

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


class _UsageError(Exception):
    """Bad command-line input; reported as one line on stderr with exit status 2."""


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line and exit status 2, never a traceback."""

    def error(self, message: str) -> NoReturn:
        raise _UsageError(message)


def _horizon(command: str, largest: int):
    """An argparse type: the horizon H of ``command``, an integer from 1 to ``largest``."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"H must be an integer, got {text!r}") from None
        if not 1 <= value <= largest:
            raise argparse.ArgumentTypeError(
                f"H must be at least 1 and at most {largest} for {command}, got {value}"
            )
        return value

    return parse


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
_lag_order = _integer("--lags", 1, "from 1 to 10")


def _lags(text: str) -> int | str:
    """An argparse type: a lag order p in 1..10, or "auto" (the order of least BIC)."""
    if text == "auto":
        return text
    value = _lag_order(text)
    if value > 10:
        raise argparse.ArgumentTypeError(f"--lags must be from 1 to 10 or auto, got {value}")
    return value


_length = _integer("N", 1, "a positive integer")


def _add_system_arguments(
    command: argparse.ArgumentParser,
    settings: list[str],
    setting_help: str,
    max_horizon: int = COMMAND_LINE_MAX_HORIZON,
) -> argparse._MutuallyExclusiveGroup:
    """--setting | --system, --a and --H (1 to ``max_horizon``): how a subcommand names a system.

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
    command.add_argument(
        "--H",
        type=_horizon(command.prog.split()[-1], max_horizon),
        required=True,
        help=f"the horizon H, from 1 to {max_horizon} (Python: horizon)",
    )
    return source


THEORY_OUTPUT = (
    "Output, well-specified systems (C = I, D_v = 0): 'reducible_error' {SS, I, MS}, the "
    "reducible error v_X = lim N E[L(G_N) - L(G*)] of each predictor, and 'noise_floor', "
    "||Gamma_w||_F^2 = L(G*). Otherwise 'setting': "
    "'misspecified', 'bias' {SS, I, MS}, each lim E L(G_N) from stationary second moments "
    "(inputs allowed), 'rho_A', 'rho_single_step' and, when B = 0, the paper's formulas as "
    "printed; 'converged' says, per predictor, whether its population minimum converged. "
    "Deprecated: 'reducible', the previous name of 'reducible_error', with the same values, "
    "for one release ('deprecated_keys': each old key -> its new name)."
)
"""What ``msbook theory`` prints (its ``--help`` epilogue)."""
THEORY_DEPRECATED_KEYS = {"reducible": "reducible_error"}
"""Old key of ``msbook theory`` (well specified) -> its new name, printed for one release."""
CONTROL_OUTPUT = (
    "Output: the MPC gain of the true predictor with its closed-loop spectral radius, average "
    "cost and the LQR optimum, and 'second_order' {SS, I, MS}, the constants "
    "c_X of the corrected Prop. V.1: the second-order term of lim N E[J(K(G_N)) - J(K(G*))], "
    "as the component second_order is of the reducible error v_X of the forecast, with "
    "'cost_gradient_norm', the size of the first-order term it leaves out (well-specified); "
    "or the population-limit controllers of SS, I and MS under 'population' (misspecified; "
    "an unstable loop's cost is null)."
)
"""What ``msbook control`` prints (its ``--help`` epilogue)."""
ADVISE_INTRO = """\
Output: one JSON object, every key listed below (<X> is SS, I or MS; <pair> a crossover "X->Y",
X better below N*, Y above; <source> theory, simulation or backtest; <n> a model order).
With --setting or --system, the 1/N theory of the system (and with --monte-carlo its
simulation); with --data FILE.csv (a header row, one numeric column per signal, every column
not named in --inputs an output), the theory and the simulation of the model identified from
the series, a backtest on the series itself and a bootstrap of the identification. The keys
are the Python names: the theory's are the attributes of ms.advise(system, horizon=H,
length=N) (H and N: horizon and length), and ms.advise_series(ms.read_series(FILE.csv), H, N)
returns the whole object of --data."""
"""The opening of ``msbook advise --help``'s epilogue."""
ADVISE_KEYS = (
    (
        "setting",
        '"well-specified" (C = I, D_v = 0) or "misspecified": the system\'s, or the '
        "identified model's",
    ),
    ("H, N", "the horizon and the dataset length (Python: horizon, length)"),
    ("start", '"x_0 = 0" or "stationary" (--stationary-start, and always with --data)'),
    ("well_specified", "whether C = I and D_v = 0 (every predictor converges to the truth)"),
    (
        "bias.<X>",
        "B(X), the limit of the loss as N grows (null where its minimum did not converge)",
    ),
    (
        "reducible_error.<X>",
        "the reducible error v_X = lim N (E L - B(X)), the constant of the 1/N term",
    ),
    ("expected_loss.<X>", "the theory's E L = B(X) + v_X / N at N, to O(1/N)"),
    ("regret.<X>", "expected_loss less the theory's best's"),
    ("start_up_term.<X>", "the part of v_X from the start at x_0 = 0 (0 at stationarity)"),
    (
        "best",
        "the predictor to fit at N: the theory's, or with --monte-carlo the "
        "simulation's, or with --data by decision_rule (decided_by says which)",
    ),
    (
        "tied_with",
        "the predictors whose expected_loss is within 5 % of the smallest v_X / N of the "
        "theory's best's: a tie, below what the theory resolves (at H = 1 the three coincide)",
    ),
    ("crossovers.<pair>", "N*(X, Y) = (v_Y - v_X) / (B(X) - B(Y)) of each pair that crosses"),
    (
        "best_by_length[].best, .from_N, .to_N",
        "the theory's best on each range of N (to_N null: every longer N)",
    ),
    ("reliable_length", "the N from which the 1/N expansion is trusted (below it, a warning)"),
    ("converged.<X>", "whether the population minimum of X converged (exit status 3 if not)"),
    (
        "warnings",
        "where the advice should not be trusted: N below reliable_length, early "
        "crossovers, C B = 0, unconverged minima, autocorrelated inputs, refits that name "
        "another predictor than best",
    ),
    ("notes", "remarks: H = 1, a well-specified system, a tie, evidence that disagrees"),
    ("assumptions", "what the theory assumes"),
    ("decided_by", 'the evidence that best follows: "theory", "simulation" or "backtest"'),
    (
        "lags",
        "--data: p, the lag order of the predictors (--lags; 1: the paper's regressions on "
        "y_t); at p > 1 the theory is the p-lag one (stationary start, mean known) and neither "
        "the simulation nor the identification bootstrap runs",
    ),
    ("lag_selection.method", '--data: "user" (--lags P) or "BIC" (--lags auto)'),
    ("lag_selection.bic.<p>", "--lags auto: BIC of the one-step ARX(p) fit, p = 1..10"),
    ("theory_best", "the theory's best, where best follows the simulation or the backtest"),
    ("system.A, .B, .Bw, .C, .Dv", "--setting or --system: the system of eq. (1)"),
    ("a", "--setting: the parameter a"),
    (
        "monte_carlo",
        "the simulation at N (--monte-carlo DATASETS; with --data by default "
        "wherever N is below reliable_length, else null)",
    ),
    ("monte_carlo.datasets, .seed", "its simulated rollouts and their seed (--seed)"),
    (
        "monte_carlo.expected_loss.<X>.mean, .standard_error",
        "E L at N (the loss, not the excess) and its standard error",
    ),
    (
        "monte_carlo.best, .best_is_clear",
        "the simulation's best, and whether it leads each "
        "other predictor by more than 3 paired standard errors",
    ),
    (
        "monte_carlo.crossovers.<pair>.theory, .monte_carlo, .standard_error",
        "--setting or "
        "--system: N* of the theory and of the simulation, with its standard error (null where "
        "the simulation finds no sign change)",
    ),
    ("monte_carlo.unconverged_I_fits", "fits of I that did not converge"),
    (
        "decision.best, .decided_by, .clear",
        "--data: best, the evidence that decided it and "
        "whether its winner is clear there (null for the theory, which has no standard error)",
    ),
    ("decision.evidence.<source>.best, .clear", "each source's answer and whether it is clear"),
    ("decision.agree", "whether every source names the same predictor"),
    ("decision_rule", "how best follows from the evidence"),
    (
        "backtest",
        "--data: SS, I and MS fitted on rolling windows of N rows of the series and "
        "scored on the rows after them; null where the series holds fewer than 5 disjoint "
        "windows of N + H rows",
    ),
    (
        "backtest.N, .stride, .evaluation_length, .forecast_times, .disjoint_windows",
        "N, the "
        "rows between forecast times, the rows scored after each, the forecast times and the "
        "disjoint windows of N + H rows",
    ),
    (
        "backtest.loss.<X>.mean, .standard_error",
        "the mean loss over the forecast times and the standard error of the paired group t-test",
    ),
    (
        "backtest.difference.<pair>.mean, .block_mean, .standard_error, .statistic, "
        ".critical_value, .blocks, .significant",
        "X's loss less Y's: its mean, the test's block "
        "mean, standard error, statistic, critical value, blocks and verdict at 5 %",
    ),
    (
        "backtest.best, .best_is_clear, .effective_blocks, .unconverged_I_fits",
        "the backtest's "
        "best, whether it beats each other predictor significantly, the independent segments "
        "the test rests on, and fits of I that did not converge",
    ),
    (
        "identified.order, .criterion, .criterion_by_order.<n>, .samples",
        "--data: the model "
        "order n, the rule that chose it (--order, else BIC) with its value per order, and the "
        "rows",
    ),
    (
        "identified.innovations_form.A, .B, .C, .K, .innovation_covariance",
        "the identified model, x_{t+1} = A x_t + B u_t + K e_t, y_t = C x_t + e_t",
    ),
    ("identified.system.A, .B, .Bw, .C, .Dv", "the same model in the form of eq. (1)"),
    (
        "identified.one_step_explained_variance",
        "per output, the share of its variance that the model's one-step predictor explains",
    ),
    (
        "identified.output_mean, .output_scale, .input_mean, .input_scale, .units",
        "the centring and scales of the series the model is identified from, and what they mean",
    ),
    ("identified.output_names, .input_names", "the columns that are outputs and inputs"),
    ("loss_units", "--data: the units of every loss"),
    (
        "identification_bootstrap.replicates, .failed, .seed",
        "--data with --bootstrap > 0: the "
        "refits of the identified model (models identified again from series simulated from "
        "it), those that failed, and their seed",
    ),
    (
        "identification_bootstrap.refit_share.<X>",
        "the share of the refits that name X best or "
        "tied with the best (a tie counts for each tied predictor): how stable the model's "
        "answer is, not a probability that X wins",
    ),
    (
        "identification_bootstrap.tied_share, .resolution, .meaning",
        "the share of refits with "
        "a tie, the step of the shares (1 / successful refits) and what the shares mean",
    ),
    (
        "identification_bootstrap.crossovers.<pair>.share, .quantiles",
        "the share of refits in "
        "which the pair crosses, and the quantiles of their N* (null if none)",
    ),
    (
        "identification_bootstrap.crossovers.<pair>.quantiles.q05, .q50, .q95",
        "the 5 %, 50 % and 95 % quantiles",
    ),
    (
        "crossover_N, best_by_N, reliable_from_N, variance_constant, monte_carlo.crossover_N, "
        "identification_bootstrap.crossover_N",
        "deprecated: the previous names of crossovers, "
        "best_by_length, reliable_length, reducible_error and the nested crossovers, with the "
        "same values, for one release",
    ),
    ("deprecated_keys", "each deprecated key -> its new name (dotted: nested)"),
)
"""Every key that ``msbook advise`` prints, as (paths, meaning): a path's components are keys,
``[]`` a list's entries, ``<X>`` etc. placeholders; ``.key`` continues the previous path."""


def _key_lines(keys: tuple[tuple[str, str], ...]) -> str:
    """The key list of an epilogue: each entry's paths, then its meaning, indented."""
    lines = []
    for paths, meaning in keys:
        if len(paths) <= 24:
            wrapped = textwrap.wrap(meaning, 70)
            lines.append(f"  {paths:<24}  {wrapped[0]}")
            lines.extend(" " * 28 + line for line in wrapped[1:])
        else:
            lines.append(f"  {paths}")
            lines.extend(
                textwrap.wrap(meaning, 98, initial_indent=" " * 6, subsequent_indent=" " * 6)
            )
    return "\n".join(lines)


ADVISE_OUTPUT = ADVISE_INTRO + "\n\n" + _key_lines(ADVISE_KEYS)
"""What ``msbook advise`` prints (its ``--help`` epilogue)."""


def _build_parser() -> argparse.ArgumentParser:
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
        formatter_class=argparse.RawDescriptionHelpFormatter,  # the key list as written
    )
    source = _add_system_arguments(
        advise_command,
        sorted(SETTINGS),
        "a system of the paper: well-specified or misspecified (with --a), or example",
        ADVISE_MAX_HORIZON,
    )
    source.add_argument(
        "--data",
        metavar="FILE.csv",
        help=_data_help(),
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
        "--outputs",
        metavar="COL,...",
        help="--data: the columns that are outputs y_t (default: every column not in --inputs, "
        "where an evenly spaced column, such as a row number or a time stamp, is refused)",
    )
    advise_command.add_argument(
        "--delimiter",
        type=_delimiter,
        help="--data: the cells' delimiter, comma, tab or semicolon (default: sniffed from the "
        "first lines)",
    )
    advise_command.add_argument(
        "--order",
        type=_integer("--order", 1, "at least 1"),
        help="--data: the model order n (default: chosen by BIC among 1..6)",
    )
    advise_command.add_argument(
        "--lags",
        type=_lags,
        default=1,
        metavar="P",
        help="--data: the lag order p of the predictors, 1..10 (regressions on y_t, ..., "
        "y_{t-p+1}), or auto (least BIC of the one-step fit); default 1",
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
        "--brief",
        action="store_true",
        help="print only " + ", ".join(BRIEF_KEYS) + " (those the report has)",
    )
    advise_command.add_argument(
        "--no-progress",
        action="store_true",
        help="--data: no progress bars (by default the bootstrap and the simulation show one "
        "on stderr)",
    )
    advise_command.add_argument(
        "--stationary-start",
        action="store_true",
        help="--setting or --system: the data start at stationarity (default: from x_0 = 0, as "
        "the book simulates); implied by --data, which refuses it (a recorded series starts "
        "wherever it starts)",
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
    forecast = commands.add_parser(
        "forecast",
        help="the next H values of a recorded series by SS, I or MS, with intervals",
        description="Fit the chosen predictor on the last N rows of a recorded series (centred "
        "by their mean, as advise --data's backtest fits a window) and print the next H values "
        "of every output with prediction intervals. auto takes the decision of advise --data "
        "(without its bootstrap). The intervals are split-conformal quantiles of the "
        "predictor's own k-step errors on a past-only rolling origin of the series with the "
        "same N (the latest 199 forecast times, H rows apart) where it has at least 40, else "
        "Gaussian from the in-sample k-step residual variance.",
        epilog=FORECAST_OUTPUT,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    forecast.add_argument(
        "--data",
        metavar="FILE.csv",
        required=True,
        help="the recorded series (header row, one column per signal), a file or '-' "
        "(standard input), as advise --data reads it",
    )
    forecast.add_argument(
        "--H", type=_horizon("forecast", ADVISE_MAX_HORIZON), required=True, help="the horizon H"
    )
    forecast.add_argument("--N", type=_length, help="fit on the last N rows (default: every row)")
    forecast.add_argument(
        "--predictor",
        choices=("auto", *ESTIMATORS),
        default="auto",
        help="auto (the decision of advise --data, default), SS, I or MS",
    )
    forecast.add_argument(
        "--lags",
        type=_lags,
        default=1,
        metavar="P",
        help="the lag order p, 1..10: SS is the recursive AR(p) (ARX(p) with inputs), MS the "
        "direct one, I the AR(p) fitted on the H-step loss; auto: least BIC; default 1",
    )
    forecast.add_argument("--inputs", metavar="COL,...", help="the columns that are inputs u_t")
    forecast.add_argument(
        "--outputs",
        metavar="COL,...",
        help="the columns that are outputs y_t (default: every column not in --inputs)",
    )
    forecast.add_argument(
        "--delimiter",
        type=_delimiter,
        help="the cells' delimiter, comma, tab or semicolon (default: sniffed)",
    )
    forecast.add_argument(
        "--future-inputs",
        metavar="FILE.csv",
        help="with --inputs: the inputs of the H rows forecast, H rows with the --inputs "
        "columns (by name); the forecast of step k regresses on the inputs up to row k - 1, "
        "so the last row enters none",
    )
    forecast.add_argument(
        "--level",
        type=_level,
        nargs="+",
        default=[80, 95],
        metavar="L",
        help="interval levels in percent, each strictly between 0 and 100 (default 80 95)",
    )
    forecast.add_argument("--json", action="store_true", help="one JSON object instead of CSV")
    forecast.add_argument(
        "--seed", type=int, default=0, help="seed of the advice's simulation (auto; default 0)"
    )
    forecast.add_argument(
        "--no-progress",
        action="store_true",
        help="nothing on stderr but errors (no summary line, no progress bar)",
    )
    reproduce = commands.add_parser(
        "reproduce",
        help="a figure of the paper at reduced or paper scale (resumable)",
        description="Compute a figure's Monte Carlo in chunks (resumable; sharded over all JAX "
        "devices) and write results.npz, summary.json and the figure (PNG, SVG) to DIR/FIGURE. "
        "After Ctrl-C, the same command resumes; one run at a time writes a DIR/FIGURE (another "
        "is refused), and a stored chunk that is unreadable is computed again.",
    )
    reproduce.add_argument(
        "figure",
        metavar="FIGURE",
        help="fig1 ... fig6, crossovers, finite_n, control_constants, all (these), "
        "real-series, identifier-comparison or forecast-coverage",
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
            raise _UsageError("--a applies to --setting, not to --system")
        return load_system(args.system)
    if args.setting in FIXED_SETTINGS:
        if args.a is not None:
            raise _UsageError(f"--setting {args.setting} is a fixed system and takes no --a")
        return settings[args.setting]()
    if args.a is None:
        raise _UsageError(f"--setting {args.setting} needs --a")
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


def _theory(args: argparse.Namespace) -> dict:
    """The ``msbook theory`` report as a JSON-ready dict."""
    system = _resolve_system(args, SETTINGS)
    if not system.is_well_specified:
        report = _misspecified_report(system, args.H)
        report["system"] = system.to_dict()
        if args.a is not None:
            report["a"] = args.a
        return report
    constants = finite_sample_constants(system, args.H)  # Section III's closed forms
    reducible = constants.reducible_error
    report = {
        "setting": "well-specified",
        "H": args.H,
        "reducible_error": reducible,
        "noise_floor": constants.bias["MS"],  # ||Gamma_w||_F^2, the same for every X
        "ordering_SS_le_I_le_MS": _ordered(reducible, ESTIMATORS),
        "rho_A": system.spectral_radius,
        "system": system.to_dict(),
        "reducible": dict(reducible),  # deprecated (THEORY_DEPRECATED_KEYS)
        "deprecated_keys": dict(THEORY_DEPRECATED_KEYS),
    }
    if args.a is not None:
        report["a"] = args.a
    return report


def _data_help() -> str:
    """The help of --data, with the limits of what it reads and advises on."""
    from msbook.experiments import data_advice, series_file

    return (
        "a recorded series (header row, one column per signal): the theory and the simulation "
        "of a model identified from it, and a backtest on it; best by a stated rule. A regular "
        f"file or '-' (standard input) of at most {series_file.MAX_FILE_BYTES:,} bytes, its "
        "cells separated by commas, tabs or semicolons; at most "
        f"{data_advice.MAX_OUTPUTS} outputs, {data_advice.MAX_INPUTS} inputs, "
        f"{data_advice.MAX_ROWS:,} rows and {data_advice.MAX_CELLS:,} values, and H at most "
        f"{data_advice.largest_horizon(data_advice.MAX_OUTPUTS)} for "
        f"{data_advice.MAX_OUTPUTS} outputs, {data_advice.largest_horizon(5)} for 5 "
        "(d_y^2 (d_y + d_u)^3.5 H^2.5 at most "
        f"{data_advice.ADVICE_WORK_LIMIT:,}: about a minute of closed-form advice)"
    )


_DELIMITERS = {"comma": ",", ",": ",", "tab": "\t", "\\t": "\t", "\t": "\t"}
_DELIMITERS |= {"semicolon": ";", ";": ";"}


def _delimiter(text: str) -> str:
    try:
        return _DELIMITERS[text]
    except KeyError:
        raise argparse.ArgumentTypeError(
            f"the delimiter is comma, tab or semicolon, got {text!r}"
        ) from None


def _column_names(text: str) -> tuple[str, ...]:
    """The names of a comma-separated --inputs or --outputs list, each stripped."""
    return tuple(name.strip() for name in text.split(","))


def _advise_data(args: argparse.Namespace) -> dict:
    """``msbook advise --data``: :func:`msbook.experiments.data_advice.advise_from_series`."""
    if args.a is not None:
        raise _UsageError("--a applies to --setting, not to --data")
    if args.stationary_start:
        raise _UsageError("--stationary-start is implied by --data (a recorded series)")
    names = _column_names(args.inputs) if args.inputs is not None else ()
    outputs = _column_names(args.outputs) if args.outputs is not None else None
    series = experiments.data_advice.read_series(args.data, names, outputs, args.delimiter)
    _check_data_length(series, args.H, args.N, 1 if args.lags == "auto" else args.lags)
    return experiments.data_advice.advise_from_series(
        series,
        args.H,
        args.N,
        args.order,
        bootstrap=args.bootstrap,
        seed=args.seed,
        progress=not args.no_progress,
        monte_carlo=args.monte_carlo,
        lags=args.lags,
    )


def _check_data_length(series, horizon: int, length: int | None, lags: int = 1) -> None:
    """Refuse an N below :func:`msbook.models.systems.minimum_length` of the series' dimensions.

    p d_y + H d_u + H + p (d_y + H d_u + H + 1 at p = 1) depends on the dimensions only, not
    on the model, so the check runs before the identification, which takes long (N = None:
    every row).
    """
    outputs, inputs = series.outputs.shape[1], series.inputs.shape[1]
    smallest = minimum_lagged_length(outputs, inputs, horizon, lags)
    at_lags = "" if lags == 1 else f" at p = {lags} lags"
    dimensions = f"for H = {horizon} with {outputs} outputs and {inputs} inputs{at_lags}"
    rows = series.outputs.shape[0]
    if length is None and rows < smallest:
        raise _UsageError(
            f"the data have {rows} rows, fewer than {smallest}, the smallest N {dimensions} (the "
            "Gram matrices are singular below)"
        )
    if length is not None and length < smallest:
        raise _UsageError(
            f"N must be an integer >= {smallest} {dimensions} (the Gram matrices are singular "
            f"below), got {length}"
        )


BRIEF_KEYS = (
    "H",
    "N",
    "best",
    "decided_by",
    "theory_best",
    "tied_with",
    "expected_loss",
    "crossovers",
    "reliable_length",
    "converged",
    "warnings",
    "notes",
)
"""The keys of ``msbook advise --brief``, where the report has them."""


def _advise(args: argparse.Namespace) -> dict:
    """The ``msbook advise`` report as a JSON-ready dict (:func:`msbook.theory.advice.advise`).

    With --brief only the keys of :data:`BRIEF_KEYS`.
    """
    report = _advise_report(args)
    if args.brief:
        return {key: report[key] for key in BRIEF_KEYS if key in report}
    return report


def _advise_report(args: argparse.Namespace) -> dict:
    """The whole ``msbook advise`` report, from --data or from a system."""
    if args.H > ADVISE_MAX_HORIZON:
        raise _UsageError(f"H must be at most {ADVISE_MAX_HORIZON} for advise, got {args.H}")
    if args.data is not None:
        enable_compilation_cache()  # a second call on data of the same shapes compiles nothing
        return _advise_data(args)
    for option in ("inputs", "outputs", "delimiter", "order"):
        if getattr(args, option) is not None:
            raise _UsageError(f"--{option} applies to --data")
    if args.lags != 1:
        raise _UsageError("--lags applies to --data")
    if args.N is None:
        raise _UsageError("--N is required with --setting or --system")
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


def _control(args: argparse.Namespace) -> dict:
    """The ``msbook control`` report as a JSON-ready dict."""
    system = _resolve_system(args, CONTROL_SETTINGS)
    if system.input_dim == 0 or not np.any(system.B):
        raise _UsageError("B: control needs a system with inputs (B != 0)")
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


def _reproduce(args: argparse.Namespace) -> dict:
    """``msbook reproduce``: run (or resume) each requested figure, return their summaries."""
    # imported here: the other commands start without the runs' machinery
    from msbook.run import reproduce as reproduce_module

    def path_error(error: OSError) -> ValueError:
        """A file that cannot be written or read, as one line naming it."""
        if error.filename is None:
            return reproduce_module.ReproduceError(f"{error}; choose another --out")
        reason = error.strerror or str(error)
        inside = Path(str(error.filename)).resolve().is_relative_to(Path(args.out).resolve())
        hint = "; choose another --out" if inside else ""
        return reproduce_module.ReproduceError(f"cannot use {error.filename}: {reason}{hint}")

    enable_compilation_cache()  # reruns and resumed runs load compiled programs from disk
    if args.figure in reproduce_module.JOBS:
        if args.scale != "reduced" or args.datasets or args.chunk_size or args.every_n:
            raise _UsageError(f"{args.figure} has one scale and takes no dataset options")
        progress = not args.no_progress
        try:
            job = reproduce_module.JOBS[args.figure]
            summary = job(Path(args.out), args.seed, progress)
        except OSError as error:
            raise path_error(error) from None
        return {args.figure: summary}
    figures = list(reproduce_module.FIGURES) if args.figure == "all" else [args.figure]
    runs = [
        reproduce_module.make_run(
            figure, args.scale, args.seed, args.every_n, args.datasets, args.chunk_size
        )
        for figure in figures
    ]
    if args.workers is not None and args.workers < 1:
        raise reproduce_module.ReproduceError(f"--workers must be >= 1, got {args.workers}")
    try:
        return {
            run.figure: reproduce_module.execute(
                run, Path(args.out), progress=not args.no_progress, workers=args.workers
            )
            for run in runs
        }
    except OSError as error:
        raise path_error(error) from None


FORECAST_OUTPUT = """output (CSV, default): a header and one row per step and output:
  step       k = 1..H: the k-th row after the file's last
  output     the output column's name
  mean       the point forecast
  lower_L, upper_L
             the bounds of the interval of level L percent, for each --level
  (the predictor, what decided it and the interval method: one line on stderr,
  unless --no-progress)
output (--json): one object:
  predictor        SS, I or MS
  decided_by       user (--predictor given), or the evidence of advise --data that
                   decided: backtest, simulation or theory
  interval_method  empirical (split-conformal quantiles of past k-step errors) or
                   gaussian (from the in-sample k-step residual variance)
  interval_errors  the past k-step errors each empirical quantile rests on (0: gaussian)
  N                the rows fitted
  lags             p, the lag order (--lags; auto: the order of least BIC)
  levels           the levels, in percent
  fit_converged    whether the fit on the last N rows converged (I; SS and MS always do):
                   where it did not, every number is null (CSV: empty) and the exit
                   status is 3
  forecasts        one entry per step and output: {"step": k, "output": NAME,
                   "mean": ..., "lower": {"80": ..., "95": ...}, "upper": {...}}"""
"""The output of ``msbook forecast``, as its ``--help`` states it."""


def _level(text: str) -> float:
    """An argparse type: an interval level in percent, strictly between 0 and 100."""
    value = _finite_float(text)
    if not 0 < value < 100:
        raise argparse.ArgumentTypeError(
            f"a level must lie strictly between 0 and 100 (percent), got {text}"
        )
    return value


def _future_inputs(args: argparse.Namespace, names: tuple[str, ...]) -> np.ndarray | None:
    """The --future-inputs file's columns ``names`` (None without inputs)."""
    if not names:
        if args.future_inputs is not None:
            raise _UsageError("--future-inputs applies with --inputs")
        return None
    if args.future_inputs is None:
        raise _UsageError(
            f"--future-inputs is required with --inputs: the inputs of the {args.H} rows forecast"
        )
    future = experiments.series_file.read_series(args.future_inputs, (), names, args.delimiter)
    return future.outputs


def _forecast(args: argparse.Namespace) -> dict | str:
    """``msbook forecast``: CSV text, or with --json the forecast's JSON object."""
    enable_compilation_cache()  # a second call on data of the same shapes compiles nothing
    names = _column_names(args.inputs) if args.inputs is not None else ()
    outputs = _column_names(args.outputs) if args.outputs is not None else None
    series = experiments.series_file.read_series(args.data, names, outputs, args.delimiter)
    future = _future_inputs(args, names)
    result = experiments.forecasting.forecast_series(
        series.outputs,
        series.inputs if names else None,
        args.H,
        args.N,
        args.predictor,
        args.level,
        future,
        args.seed,
        series.output_names,
        series.input_names,
        args.lags,
    )
    report = result.to_json() if args.json else result.to_csv()
    if not result.converged:
        raise _NotConvergedError(report, f"the fit of {result.predictor} on the last N rows")
    if args.json:
        return report
    if not args.no_progress:
        print(
            f"msbook: {result.predictor} (decided by {result.decided_by}), "
            f"{result.interval_method} intervals from {result.interval_errors} errors, "
            f"N = {result.length}, p = {result.lags}",
            file=sys.stderr,
        )
    return report


class _NotConvergedError(Exception):
    """A command's report whose fit did not converge: printed without its numbers, status 3."""

    def __init__(self, report: dict | str, what: str) -> None:
        super().__init__(what)
        self.report = report
        self.what = what


COMMANDS = {
    "theory": _theory,
    "advise": _advise,
    "control": _control,
    "forecast": _forecast,
    "reproduce": _reproduce,
}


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
    """Entry point of the ``msbook`` console script; returns the exit status.

    Ctrl-C ends any command with one line on stderr and exit status 130; the console script
    then leaves at once (``os._exit``), without tearing down XLA's threads, which can crash
    the interpreter's exit while a computation is in flight.

    Parameters
    ----------
    argv : sequence of str, optional
        The arguments after ``msbook`` (e.g. ``["theory", "--setting", "example", "--H",
        "3"]``); None: the console script's ``sys.argv[1:]``.

    Returns
    -------
    int
        The exit status: 0, 2 for bad input, :data:`NOT_CONVERGED` where a reported population
        minimum did not converge, :data:`INTERRUPTED` after Ctrl-C.
    """
    try:
        try:
            args = _build_parser().parse_args(argv)
            if argv is None and args.command != "reproduce":  # the console script, not a caller
                _quick_compilation()
            report = COMMANDS[args.command](args)
        except _NotConvergedError as failure:
            text = failure.report
            sys.stdout.write(text if isinstance(text, str) else json.dumps(text, indent=2) + "\n")
            print(
                f"msbook: error: {failure.what} did not converge (its numbers are left out)",
                file=sys.stderr,
            )
            return NOT_CONVERGED
        except (_UsageError, ValueError) as error:
            message = " ".join(str(error).split())
            print(f"msbook: error: {message}", file=sys.stderr)
            return 2
        try:
            text = report if isinstance(report, str) else json.dumps(report, indent=2) + "\n"
            sys.stdout.write(text)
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
    except KeyboardInterrupt:
        command = list(sys.argv[1:] if argv is None else argv)[:1]
        resume = "; rerun the same command to resume" if command == ["reproduce"] else ""
        try:
            print(f"msbook: interrupted{resume}", file=sys.stderr, flush=True)
            sys.stdout.flush()
        except (OSError, ValueError):  # a closed or broken stream: nothing more to say
            pass
        if argv is None:
            os._exit(INTERRUPTED)
        return INTERRUPTED


NOT_CONVERGED = 3
"""Exit status when a reported population minimum did not converge (2 is bad input)."""
INTERRUPTED = 130
"""Exit status after Ctrl-C (SIGINT), the shell's 128 + 2."""


def _unconverged(report: dict | str) -> list[str]:
    """Names of the predictors whose population minimum did not converge, if any."""
    if isinstance(report, str):
        return []
    flags = dict(report.get("converged", {}))
    for name, entry in report.get("population", {}).items():
        flags[name] = entry.get("converged", True)
    return [name for name, ok in flags.items() if not ok]


if __name__ == "__main__":
    sys.exit(main())
