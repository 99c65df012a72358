import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from msbook.models.seeds import shifted_seed
from msbook.run.cli import main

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
    assert report["reducible"]["SS"] == pytest.approx(116.55, abs=0.005)
    assert report["reducible"]["MS"] == pytest.approx(244.35, abs=0.005)
    assert report["reducible"]["SS"] < report["reducible"]["I"] < report["reducible"]["MS"]
    assert report["ordering_SS_le_I_le_MS"] is True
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
    assert json.loads(out)["reducible"]["SS"] == pytest.approx(116.5463168574, rel=1e-9)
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
        expected = report["bias"][name] + report["variance_constant"][name] / 500
        assert report["expected_loss"][name] == pytest.approx(expected, rel=1e-12)
    assert report["variance_constant"]["SS"] == pytest.approx(57.51, abs=0.005)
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
    assert report["variance_constant"]["MS"] == pytest.approx(244.35, abs=0.005)  # Prop III.1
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
