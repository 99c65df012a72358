import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from msbook.models.seeds import shifted_seed
from msbook.models.systems import well_specified_system
from msbook.run.cli import main
from msbook.theory.asymptotics import noise_floor, reducible_errors
from msbook.theory.finite_sample import finite_sample_constants

ROOT = Path(__file__).resolve().parents[1]
MONTE_CARLO_ARGS = ("--setting misspecified --a 0.5 --H 5 --N 300 --monte-carlo").split()
"""advise's arguments up to the --monte-carlo value (the bad-input cases add it)."""


def run(capsys, *argv):
    status = main(list(argv))
    captured = capsys.readouterr()
    return status, captured.out, captured.err


def test_theory_well_specified(capsys):
    status, out, err = run(
        capsys, "theory", "--setting", "well-specified", "--a", "0.5", "--H", "5"
    )
    assert status == 0 and err == ""
    report = json.loads(out)
    assert report["setting"] == "well-specified" and report["H"] == 5
    assert report["reducible_error"]["SS"] == pytest.approx(116.55, abs=0.005)
    assert report["reducible_error"]["MS"] == pytest.approx(244.35, abs=0.005)
    assert report["reducible_error"]["SS"] < report["reducible_error"]["I"]
    assert report["reducible_error"]["I"] < report["reducible_error"]["MS"]
    assert report["ordering_SS_le_I_le_MS"] is True
    # the numbers of the one entry point; the previous key, deprecated, beside them
    constants = finite_sample_constants(well_specified_system(0.5), 5)
    assert report["reducible_error"] == constants.reducible_error
    assert report["reducible_error"] == reducible_errors(well_specified_system(0.5), 5)
    assert report["noise_floor"] == noise_floor(well_specified_system(0.5), 5)
    assert report["deprecated_keys"] == {"reducible": "reducible_error"}
    assert report["reducible"] == report["reducible_error"]
    # ||Gamma_w||_F^2 with B_w = I: block (i, j) of Gamma_w is A^{i-j}, present H - k times
    A = np.array(report["system"]["A"])
    expected = sum((5 - k) * np.sum(np.linalg.matrix_power(A, k) ** 2) for k in range(5))
    assert report["noise_floor"] == pytest.approx(expected, rel=1e-12)


def test_theory_system_file(capsys, tmp_path):
    path = tmp_path / "system.json"
    path.write_text(
        json.dumps(
            {
                "A": [[0.5, 1.0], [0.0, 0.75]],
                "B": [[0.0], [1.0]],
                "Bw": [[1, 0], [0, 1]],
                "C": [[1, 0], [0, 1]],
                "Dv": [[0, 0], [0, 0]],
            }
        )
    )
    status, out, _ = run(capsys, "theory", "--system", str(path), "--H", "5")
    assert status == 0
    assert json.loads(out)["reducible_error"]["SS"] == pytest.approx(116.5463168574, rel=1e-9)
    path.write_text(json.dumps({"A": [[0.5, 1.0], [0.0, 0.75]], "B": []}))
    status, out, _ = run(capsys, "theory", "--system", str(path), "--H", "2")
    assert status == 0 and json.loads(out)["H"] == 2


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["theory", "--setting", "well-specified", "--a", "1.5", "--H", "5"], "stable"),
        (["theory", "--setting", "well-specified", "--a", "0.5", "--H", "0"], "H must be"),
        (["theory", "--setting", "well-specified", "--a", "0.5", "--H", "x"], "H must be"),
        (["theory", "--setting", "well-specified", "--a", "nan", "--H", "3"], "finite"),
        (["theory", "--setting", "well-specified", "--H", "3"], "needs --a"),
        (["theory", "--setting", "sideways", "--a", "0.5", "--H", "3"], "invalid choice"),
        (["theory", "--system", "/nonexistent/system.json", "--H", "3"], "cannot be read"),
        (["theory", "--H", "3"], "required"),
        ([], "required"),
    ],
)
def test_bad_input_is_one_line_and_status_2(capsys, argv, message):
    status, out, err = run(capsys, *argv)
    assert status == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith("msbook: error:") and message in err


def test_bad_system_file(capsys, tmp_path):
    path = tmp_path / "system.json"
    for text, message in [
        ("[1, 2", "not valid JSON"),
        ('{"A": [[0.5, 1.0]]}', "square"),
        ('{"A": [[0.5, 1.0], [0.0, 0.75]], "B": [[1.0, 2.0, 3.0]]}', "B must have"),
    ]:
        path.write_text(text)
        status, _, err = run(capsys, "theory", "--system", str(path), "--H", "3")
        assert status == 2 and message in err and err.count("\n") == 1


def _console_script() -> str:
    """The msbook script of the running environment (the venv's bin/ need not be on PATH)."""
    beside = Path(sys.executable).with_name("msbook")
    return str(beside) if beside.exists() else (shutil.which("msbook") or "msbook")


def test_console_script_exit_status():
    ok = subprocess.run(
        [_console_script(), "theory", "--setting", "well-specified", "--a", "0.9", "--H", "3"],
        capture_output=True,
        text=True,
    )
    assert ok.returncode == 0 and json.loads(ok.stdout)["H"] == 3
    bad = subprocess.run(
        [_console_script(), "theory", "--setting", "well-specified", "--a", "2", "--H", "3"],
        capture_output=True,
        text=True,
    )
    assert bad.returncode == 2 and "Traceback" not in bad.stderr and bad.stderr.count("\n") == 1


def test_module_entry_point():
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "msbook.run.cli",
            "theory",
            "--setting",
            "well-specified",
            "--a",
            "0.5",
            "--H",
            "1",
        ],
        capture_output=True,
        text=True,
    )
    assert result.returncode == 0 and json.loads(result.stdout)["H"] == 1


def test_theory_misspecified(capsys):
    status, out, _ = run(capsys, "theory", "--setting", "misspecified", "--a", "0.5", "--H", "5")
    assert status == 0
    report = json.loads(out)
    assert report["setting"] == "misspecified" and report["H"] == 5
    errors = report["bias"]
    assert errors["MS"] <= errors["I"] <= errors["SS"] and report["ordering_MS_le_I_le_SS"]
    assert report["rho_A"] == pytest.approx(0.75)
    assert report["rho_single_step"] < 1
    assert report["paper_formulas_as_written"]["bias_MS"] == pytest.approx(errors["MS"])


def test_theory_example_and_misspecified_file(capsys, tmp_path):
    status, out, _ = run(capsys, "theory", "--setting", "example", "--H", "3")
    assert status == 0 and round(json.loads(out)["rho_single_step"], 2) == 0.99
    status, _, err = run(capsys, "theory", "--setting", "example", "--a", "0.5", "--H", "3")
    assert status == 2 and "no --a" in err
    path = tmp_path / "system.json"
    # partially observed, with an input, and D_v = 0 (no innovations form: direct route only)
    path.write_text(
        json.dumps({"A": [[0.5, 1], [0, 0.3]], "B": [[0], [1]], "C": [[1, 0]], "Dv": [[0]]})
    )
    status, out, _ = run(capsys, "theory", "--system", str(path), "--H", "3")
    report = json.loads(out)
    assert status == 0 and report["setting"] == "misspecified"
    assert "paper_formulas_as_written" not in report


def test_unconverged_population_minimum_is_reported_not_printed(capsys, monkeypatch):
    """A population minimum that did not converge: null in the JSON, a one-line message on
    stderr and exit status 3, for theory and for control."""
    from msbook.theory import limits

    real = limits.rolled_out_minimum

    def unconverged(*args, **kwargs):
        return real(*args, **kwargs)._replace(converged=False)

    monkeypatch.setattr(limits, "rolled_out_minimum", unconverged)
    status, out, err = run(capsys, "theory", "--setting", "misspecified", "--a", "0.5", "--H", "5")
    report = json.loads(out)
    assert status == 3 and report["bias"]["I"] is None and report["converged"]["I"] is False
    assert report["bias"]["MS"] is not None and err.count("\n") == 1 and "converge" in err
    status, out, err = run(capsys, "control", "--setting", "misspecified", "--a", "0.6", "--H", "5")
    report = json.loads(out)
    assert status == 3 and report["population"]["I"]["rho"] is None
    assert report["population"]["MS"]["converged"] is True and err.count("\n") == 1


def test_advise_paper_system(capsys):
    status, out, err = run(
        capsys, "advise", "--setting", "misspecified", "--a", "0.5", "--H", "5", "--N", "500"
    )
    assert status == 0 and err == ""
    report = json.loads(out)
    assert report["a"] == 0.5 and report["H"] == 5 and report["N"] == 500
    assert report["well_specified"] is False and report["setting"] == "misspecified"
    for name in ("SS", "I", "MS"):
        expected = report["bias"][name] + report["reducible_error"][name] / 500
        assert report["expected_loss"][name] == pytest.approx(expected, rel=1e-12)
    assert report["reducible_error"]["SS"] == pytest.approx(57.51, abs=0.005)
    assert report["best"] == "I"  # SS until N* = 145, I until 1096, then MS
    crossings = report["crossover_N"]
    assert set(crossings) == {"SS->I", "SS->MS", "I->MS"}
    assert [round(crossings[key]) for key in ("SS->I", "SS->MS", "I->MS")] == [145, 225, 1096]
    assert [entry["best"] for entry in report["best_by_N"]] == ["SS", "I", "MS"]
    assert report["best_by_N"][-1]["to_N"] is None
    assert report["reliable_from_N"] == 282
    assert any("least reliable" in text for text in report["warnings"])
    assert report["start_up_term"]["I"] == 0.0 and report["start_up_term"]["SS"] > 0


def test_advise_system_file_with_late_input(capsys, tmp_path):
    """C B = 0 (the control chapter's system): the relative-degree warning."""
    path = tmp_path / "system.json"
    system = {"A": [[0.75, 1], [0, 0.75]], "B": [[0], [1]], "C": [[1, 0]], "Dv": [[1]]}
    path.write_text(json.dumps(system))
    status, out, _ = run(capsys, "advise", "--system", str(path), "--H", "5", "--N", "2000")
    report = json.loads(out)
    assert status == 0 and report["best"] == "MS"
    assert any(text.startswith("C B = 0") for text in report["warnings"])
    assert report["system"]["C"] == [[1.0, 0.0]]


def test_advise_well_specified_and_horizon_one(capsys):
    status, out, _ = run(
        capsys, "advise", "--setting", "well-specified", "--a", "0.5", "--H", "5", "--N", "300"
    )
    report = json.loads(out)
    assert status == 0 and report["well_specified"] is True
    assert report["best"] == "SS" and report["crossover_N"] == {}
    assert report["reducible_error"]["MS"] == pytest.approx(244.35, abs=0.005)  # Prop III.1
    assert "Prop. III.4" in report["notes"][0]
    status, out, _ = run(
        capsys, "advise", "--setting", "misspecified", "--a", "0.9", "--H", "1", "--N", "50"
    )
    report = json.loads(out)
    assert report["best"] == "SS" and report["tied_with"] == ["I", "MS"]
    assert report["crossover_N"] == {} and "coincide" in report["notes"][0]


def test_advise_stationary_start_drops_the_start_up_term(capsys):
    argv = ["advise", "--setting", "misspecified", "--a", "0.75", "--H", "5", "--N", "500"]
    _, out, _ = run(capsys, *argv)
    _, stationary, _ = run(capsys, *argv, "--stationary-start")
    default, stationary = json.loads(out), json.loads(stationary)
    assert default["start_up_term"]["SS"] != 0 and stationary["start_up_term"]["SS"] == 0
    assert stationary["start"] == "stationary"
    assert stationary["bias"] == default["bias"]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--setting", "misspecified", "--a", "0.5", "--H", "5"], "--N is required"),
        (["--setting", "misspecified", "--a", "0.5", "--H", "5", "--N", "6"], "N must be"),
        (["--setting", "misspecified", "--a", "0.5", "--H", "5", "--N", "1e3"], "integer"),
        (["--setting", "misspecified", "--a", "0.5", "--H", "5", "--N", "-4"], "positive"),
        (["--setting", "misspecified", "--a", "0.5", "--H", "81", "--N", "500"], "at most 80"),
        (["--setting", "misspecified", "--H", "5", "--N", "500"], "needs --a"),
        (["--setting", "example", "--a", "0.5", "--H", "5", "--N", "500"], "no --a"),
        (["--setting", "misspecified", "--a", "1", "--H", "5", "--N", "500"], "stable"),
        (["--system", "/nonexistent/system.json", "--H", "3", "--N", "50"], "cannot be read"),
        ([*MONTE_CARLO_ARGS, "1"], "at least 2"),
        ([*MONTE_CARLO_ARGS, "many"], "must be an integer"),
    ],
)
def test_advise_bad_input_is_one_line_and_status_2(capsys, argv, message):
    status, out, err = run(capsys, "advise", *argv)
    assert status == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith("msbook: error:") and message in err


def test_advise_unconverged_intermediate_is_null_with_status_3(capsys, monkeypatch):
    from msbook.theory import limits

    real = limits.rolled_out_minimum

    def unconverged(*args, **kwargs):
        return real(*args, **kwargs)._replace(converged=False)

    monkeypatch.setattr(limits, "rolled_out_minimum", unconverged)
    argv = ["advise", "--setting", "misspecified", "--a", "0.5", "--H", "5", "--N", "500"]
    status, out, err = run(capsys, *argv)
    report = json.loads(out)
    assert status == 3 and err.count("\n") == 1 and "converge" in err
    assert report["expected_loss"]["I"] is None and report["best"] in ("SS", "MS")
    assert set(report["crossover_N"]) == {"SS->MS"} and report["best_by_N"] == []


@pytest.mark.checks("Crossover lengths N*")
def test_advise_monte_carlo_finds_the_paper_scale_crossovers(capsys):
    """advise --monte-carlo on 100 datasets (another seed than the committed run): every
    crossover within 4 combined standard errors of the paper-scale Monte Carlo, E L at N with
    its standard error for each predictor, and the theory's N* beside it. N is a length of
    the crossover grid, so the fits have the shapes of test_figures' small crossover run."""
    from msbook.experiments.finite_n_checks import crossover_grid
    from msbook.models.systems import misspecified_system
    from msbook.theory.finite_sample import finite_sample_constants

    system = misspecified_system(0.75)
    grid = crossover_grid(system, 5, finite_sample_constants(system, 5), 24)
    status, out, _ = run(
        capsys,
        "advise",
        "--setting",
        "misspecified",
        "--a",
        "0.75",
        "--H",
        "5",
        "--N",
        str(grid[12]),
        "--monte-carlo",
        "100",
        "--seed",
        "5",
    )
    assert status == 0
    full = json.loads(out)
    report = full["monte_carlo"]
    # best follows the simulation, never the 1/N theory against it
    assert (full["best"], full["decided_by"]) == (report["best"], "simulation")
    assert full["theory_best"] in ("SS", "I", "MS")
    assert report["datasets"] == 100 and report["unconverged_I_fits"] == 0
    assert set(report["expected_loss"]) == {"SS", "I", "MS"}
    committed = json.loads(
        (ROOT / "book" / "paper_scale" / "paper" / "crossovers.json").read_text()
    )["crossovers"]["0.75"]
    for key, entry in report["crossover_N"].items():
        reference = committed[key]
        assert entry["theory"] == pytest.approx(reference["theory"], rel=1e-9)
        spread = np.hypot(entry["standard_error"], reference["standard_error"])
        assert abs(entry["monte_carlo"] - reference["monte_carlo"]) < 4 * spread, key


def test_advise_monte_carlo_of_a_well_specified_system_is_the_loss_not_the_excess():
    """For a Monte Carlo that reports the excess loss as the loss (the noise floor left out):
    when well specified E L = ||Gamma_w||^2 + v_X / N + O(1/N^2), and there are no crossovers."""
    from msbook.experiments.finite_n_checks import monte_carlo_advice
    from msbook.models.systems import well_specified_system
    from msbook.theory.asymptotics import noise_floor, reducible_errors

    system, horizon, length = well_specified_system(0.5), 5, 300
    report = monte_carlo_advice(system, horizon, length, 200, seed=shifted_seed(1))
    assert report["crossover_N"] == {}
    floor, constants = noise_floor(system, horizon), reducible_errors(system, horizon)
    for name, entry in report["expected_loss"].items():
        excess = constants[name] / length
        assert abs(entry["mean"] - floor - excess) < 4 * entry["standard_error"] + 0.2 * excess


def test_advise_data_bootstrap_follows_the_seed(capsys, tmp_path):
    """advise --data --seed: the same seed gives the same bootstrap, another seed another
    one (an ARMA(1, 1) series, so that the identified model is misspecified and every
    refit has crossovers; N = T, so no simulation and no backtest run)."""
    rng = np.random.default_rng(3)
    noise = rng.standard_normal(1001)
    y = np.zeros(1000)
    for t in range(1, 1000):
        y[t] = 0.8 * y[t - 1] + noise[t] + 0.7 * noise[t - 1]
    path = tmp_path / "arma.csv"
    path.write_text("y\n" + "\n".join(f"{value:.9f}" for value in y) + "\n")
    argv = ["advise", "--data", str(path), "--H", "3", "--order", "1", "--bootstrap", "3"]

    def crossovers(seed):
        status, out, _ = run(capsys, *argv, "--seed", seed)
        assert status == 0
        bootstrap = json.loads(out)["identification_bootstrap"]
        assert bootstrap["seed"] == int(seed) and bootstrap["failed"] == 0
        return bootstrap["crossover_N"]

    first = crossovers("1")
    assert all(entry["quantiles"] is not None for entry in first.values())
    assert crossovers("1") == first
    assert crossovers("2") != first


@pytest.mark.parametrize(
    "argv, line",
    [
        (["theory", "--setting", "example", "--H", "3"], "msbook: interrupted\n"),
        (
            ["reproduce", "fig3", "--out", "unused"],
            "msbook: interrupted; rerun the same command to resume\n",
        ),
    ],
)
def test_ctrl_c_is_one_line_and_status_130(capsys, monkeypatch, argv, line):
    """A KeyboardInterrupt anywhere in a command (here at its start) is one line on stderr,
    no traceback, and exit status 130 (tests/test_reproduce.py sends a real SIGINT)."""
    from msbook.run import cli

    def interrupted(args):
        raise KeyboardInterrupt

    monkeypatch.setitem(cli.COMMANDS, argv[0], interrupted)
    try:
        result = run(capsys, *argv)
    except KeyboardInterrupt:
        pytest.fail("the KeyboardInterrupt left main")
    assert result == (130, "", line)


def test_real_series_bad_paths_are_one_line_naming_them(capsys, tmp_path):
    """reproduce real-series: --out a file, and a stored series that is not JSON (checked
    before any series is computed)."""
    from msbook.run.real_series import FIGURE, SETTINGS

    a_file = tmp_path / "a-file"
    a_file.write_text("")
    status, out, err = run(capsys, "reproduce", FIGURE, "--out", str(a_file), "--no-progress")
    assert (status, out) == (2, "") and err.count("\n") == 1 and str(a_file) in err
    stored = tmp_path / "out" / FIGURE / "series" / f"{next(iter(SETTINGS))}.json"
    stored.parent.mkdir(parents=True)
    stored.write_text('{"config_hash": "0123')  # cut short
    status, out, err = run(capsys, "reproduce", FIGURE, "--out", str(tmp_path / "out"))
    assert (status, out) == (2, "") and err.count("\n") == 1
    assert f"{stored} is not valid JSON" in err and "remove it" in err


# --- advise for a stranger: every key in --help, ties as ties, progress, early errors ---


def _arma_csv(path: Path, rows: int, seed: int = 3) -> Path:
    """An ARMA(1, 1) series, one output column: misspecified at any order, with crossovers."""
    rng = np.random.default_rng(seed)
    noise = rng.standard_normal(rows + 1)
    y = np.zeros(rows)
    for t in range(1, rows):
        y[t] = 0.8 * y[t - 1] + noise[t] + 0.7 * noise[t - 1]
    path.write_text("y\n" + "\n".join(f"{value:.9f}" for value in y) + "\n")
    return path


def _advise_help(capsys) -> str:
    with pytest.raises(SystemExit) as leaving:
        main(["advise", "--help"])
    assert leaving.value.code == 0
    return capsys.readouterr().out


def _documented_paths(help_text: str) -> set[str]:
    """The key paths of advise --help's key list, each with its prefixes."""
    listing = help_text[help_text.index("Output: one JSON object") :]
    paths: set[str] = set()
    for line in listing.splitlines():
        if not line.startswith("  ") or line.startswith("   "):
            continue  # a paragraph or a continued meaning
        first, *rest = line.strip().split("  ")[0].split(", ")
        base = first.rsplit(".", 1)[0] if "." in first else ""
        for path in [first, *(base + item if item.startswith(".") else item for item in rest)]:
            parts = path.split(".")
            paths.update(".".join(parts[: k + 1]) for k in range(len(parts)))
    return paths


def _printed_paths(report, stop: set[str], path: tuple[str, ...] = ()):
    """Every leaf key path of a report, predictors as <X>, pairs as <pair>, orders as <n>,
    the sources under decision.evidence as <source>, a list's entries as []."""
    dotted = ".".join(path)
    if dotted in stop:
        yield dotted
    elif isinstance(report, dict) and report:
        for key, item in report.items():
            if key in ("SS", "I", "MS"):
                key = "<X>"
            elif "->" in key:
                key = "<pair>"
            elif key.isdigit():
                key = "<n>"
            elif path and path[-1] == "evidence":
                key = "<source>"
            yield from _printed_paths(item, stop, (*path, key))
    elif isinstance(report, list) and report and all(isinstance(x, dict) for x in report):
        for item in report:
            yield from _printed_paths(item, stop, (*path[:-1], path[-1] + "[]"))
    else:
        yield dotted


def _undocumented(report: dict, documented: set[str]) -> list[str]:
    stop = {*report["deprecated_keys"], "deprecated_keys"}  # old names: documented as such
    return sorted(set(_printed_paths(report, stop)) - documented)


def test_advise_help_documents_every_key_it_prints(capsys, tmp_path):
    """Every key path that advise prints, with --setting and --monte-carlo and with --data
    (N below the reliable length: the simulation and the backtest run, with the bootstrap),
    is in --help's key list; and the deprecated keys are still printed, with the values of
    their new names. The --data run shows its progress bars on stderr."""
    documented = _documented_paths(_advise_help(capsys))
    assert {"backtest.difference.<pair>.block_mean", "identified.innovations_form.K"} <= documented
    # the shapes of test_advise_monte_carlo_finds_the_paper_scale_crossovers (compiled there)
    from msbook.experiments.finite_n_checks import crossover_grid
    from msbook.models.systems import misspecified_system
    from msbook.theory.finite_sample import finite_sample_constants

    system = misspecified_system(0.75)
    length = crossover_grid(system, 5, finite_sample_constants(system, 5), 24)[12]
    argv = ["--setting", "misspecified", "--a", "0.75", "--H", "5", "--N", str(length)]
    status, out, _ = run(capsys, "advise", *argv, "--monte-carlo", "100", "--seed", "5")
    assert status == 0
    on_a_system = json.loads(out)
    assert _undocumented(on_a_system, documented) == []
    for old, new in on_a_system["deprecated_keys"].items():
        if old.split(".")[0] in on_a_system:
            assert _value(on_a_system, old) == _value(on_a_system, new), old
    path = _arma_csv(tmp_path / "arma.csv", 400)
    argv = ["--data", str(path), "--H", "2", "--N", "30", "--order", "1", "--bootstrap", "2"]
    status, out, err = run(capsys, "advise", *argv)
    assert status == 0
    on_data = json.loads(out)
    assert on_data["monte_carlo"] is not None and on_data["backtest"] is not None
    assert "identification_bootstrap" in on_data and "bootstrap" in err and "simulation" in err
    assert _undocumented(on_data, documented) == []
    assert on_data["crossover_N"] == on_data["crossovers"]
    assert on_data["variance_constant"] == on_data["reducible_error"]  # both in data units
    bootstrap = on_data["identification_bootstrap"]
    assert bootstrap["crossover_N"] == bootstrap["crossovers"]
    assert any(entry["quantiles"] for entry in bootstrap["crossovers"].values())


def _value(report: dict, dotted: str):
    for key in dotted.split("."):
        report = report[key]
    return report


def test_the_key_check_finds_an_undocumented_key(capsys):
    """The check above can fail: a key that --help does not list is reported."""
    documented = _documented_paths(_advise_help(capsys))
    report = {"best": "SS", "backtest": {"loss": {"SS": {"median": 1.0}}}, "deprecated_keys": {}}
    assert _undocumented(report, documented) == ["backtest.loss.<X>.median"]


def test_every_horizon_error_states_its_commands_cap(capsys):
    for command, cap, extra in [
        ("theory", 1000, []),
        ("control", 1000, []),
        ("advise", 80, ["--N", "500"]),
    ]:
        argv = [command, "--setting", "well-specified", "--a", "0.5", *extra]
        status, _, err = run(capsys, *argv, "--H", str(cap + 1))
        assert status == 2 and f"at most {cap} for {command}" in err and err.count("\n") == 1
        status, _, err = run(capsys, *argv, "--H", "0")
        assert status == 2 and f"at most {cap} for {command}" in err
        help_text = build_help(capsys, command)
        assert f"from 1 to {cap}" in help_text


def build_help(capsys, command: str) -> str:
    with pytest.raises(SystemExit):
        main([command, "--help"])
    return " ".join(capsys.readouterr().out.split())


def test_stationary_start_is_documented_as_implied_by_data(capsys, tmp_path):
    assert "implied by --data, which refuses it" in build_help(capsys, "advise")
    path = _arma_csv(tmp_path / "arma.csv", 200)
    status, _, err = run(capsys, "advise", "--data", str(path), "--H", "2", "--stationary-start")
    assert status == 2 and "implied by --data" in err


def test_too_small_N_is_refused_before_the_identification(capsys, tmp_path, monkeypatch):
    """N below d_y + H d_u + H + 1 (here 1 + 5 + 5 + 1 = 12) is refused from the file's
    dimensions, before any identification runs."""
    from msbook.experiments import data_advice
    from msbook.models.systems import LinearSystem, minimum_length

    def never(*args, **kwargs):
        raise AssertionError("identify ran")

    monkeypatch.setattr(data_advice, "identify", never)
    rng = np.random.default_rng(0)
    path = tmp_path / "series.csv"
    path.write_text("y,u\n" + "\n".join(f"{a:.6f},{b:.6f}" for a, b in rng.normal(size=(300, 2))))
    argv = ["advise", "--data", str(path), "--inputs", "u", "--H", "5", "--N", "11"]
    status, out, err = run(capsys, *argv)
    assert (status, out) == (2, "") and err.count("\n") == 1 and "N must be an integer >= 12" in err
    system = LinearSystem(np.zeros((1, 1)), np.ones((1, 1)), np.eye(1), np.eye(1), np.eye(1))
    assert minimum_length(system, 5) == 12  # the same bound as the theory's


def test_at_horizon_one_the_three_tie_in_the_theory_and_in_every_refit(capsys, tmp_path):
    """H = 1: the three predictors coincide; tied_with names the two others, and each refit's
    tie counts for all three, so the refit shares are 1, 1, 1 with tied_share 1 (not SS 1.0
    as if it won). --no-progress: nothing on stderr."""
    path = _arma_csv(tmp_path / "arma.csv", 1000)  # N = T: no simulation, no backtest
    argv = ["--data", str(path), "--H", "1", "--order", "1", "--bootstrap", "3", "--no-progress"]
    status, out, err = run(capsys, "advise", *argv)
    report = json.loads(out)
    assert status == 0 and err == "" and report["monte_carlo"] is None
    assert report["best"] == "SS" and report["tied_with"] == ["I", "MS"]
    assert any("coincide" in note for note in report["notes"])
    bootstrap = report["identification_bootstrap"]
    assert bootstrap["refit_share"] == {"SS": 1.0, "I": 1.0, "MS": 1.0}
    assert bootstrap["tied_share"] == 1.0


def test_refits_that_name_another_predictor_give_a_warning_that_says_why():
    """At N = 300 (H = 5) three of four refits have I and MS tied (MS within 5 % of v / N
    of I, with the mean estimated), one names SS alone: the tie counts for both. Where best is
    SS (the backtest's, say), a warning names I and MS and their share; where best is I, none."""
    from msbook.experiments.data_advice import bootstrap_advice, bootstrap_warnings
    from msbook.models.systems import misspecified_system

    systems = [misspecified_system(0.5)] * 3 + [misspecified_system(0.75)]
    bootstrap = bootstrap_advice(systems, 5, 300, seed=0)
    assert bootstrap["refit_share"] == {"SS": 0.25, "I": 0.75, "MS": 0.75}
    assert bootstrap["tied_share"] == 0.75
    (warning,) = bootstrap_warnings(bootstrap, "SS", "backtest")
    assert "best (SS) follows the backtest" in warning and "name I and MS in 75%" in warning
    assert "disagree" in warning
    assert bootstrap_warnings(bootstrap, "I", "backtest") == []
    assert bootstrap_warnings(bootstrap_advice([None], 5, 300, seed=0), "SS", "theory") == []


def test_advise_brief_is_the_verdict_and_its_caveats(capsys):
    argv = ["advise", "--setting", "misspecified", "--a", "0.5", "--H", "5", "--N", "500"]
    _, full, _ = run(capsys, *argv)
    status, brief, _ = run(capsys, *argv, "--brief")
    full, short = json.loads(full), json.loads(brief)
    assert status == 0 and list(short) == [
        "H",
        "N",
        "best",
        "decided_by",
        "tied_with",
        "expected_loss",
        "crossovers",
        "reliable_length",
        "converged",
        "warnings",
        "notes",
    ]
    assert all(short[key] == full[key] for key in short) and short["best"] == "I"
