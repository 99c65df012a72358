"""benchmarks/bench.py: the engine-against-naive benchmark runs and reports consistent numbers."""

import importlib.util
import sys
from functools import partial
from pathlib import Path

import numpy as np
import pytest

BENCH = Path(__file__).resolve().parent.parent / "benchmarks" / "bench.py"


def _load_bench():
    """The benchmark script as a module (it lies beside the package, not in it)."""
    spec = importlib.util.spec_from_file_location("bench", BENCH)
    module = importlib.util.module_from_spec(spec)
    sys.modules["bench"] = module
    spec.loader.exec_module(module)
    return module


bench = _load_bench()
run = bench.run


@pytest.fixture(scope="module")
def tiny_report():
    """One tiny benchmark, fitting I at H = 5 only (H = 20 compiles for long), its machine flop
    rate measured on 400 x 400 products instead of 2,000 x 2,000 ones."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(bench, "FIT_SYSTEMS", {5: 0.5})
        patch.setattr(bench, "LAGGED_WINDOWS", 20)
        patch.setattr(bench, "machine_flop_rate", partial(bench.machine_flop_rate, size=400))
        return run(n_datasets=4, n_lengths=3, n_naive_fits=1, fit_datasets=2, fit_lengths=3)


def test_a_tiny_benchmark_reports_every_phase_and_rate(tiny_report):
    report = tiny_report
    assert set(report["intermediate_fit"]) == {"H=5"} and "grams" in report
    assert set(report["population_limit"]) == {"H=5", "H=20"}
    assert report["fits_per_estimator"] == 4 * report["lengths"]
    assert set(report["speedup"]) == {"SS", "I", "MS", "I (scipy)"}
    for name, rates in report["throughput_fits_per_second"].items():
        assert rates["engine"] > 0 and rates["naive"] > 0
        assert np.isclose(report["speedup"][name], rates["engine"] / rates["naive"])
    assert all(seconds >= 0 for seconds in report["engine_seconds"].values())
    assert 0 <= report["fraction_outside_simulation_and_grams"] <= 1
    mpc = report["mpc_gain"]  # the Riccati gain is the MPC gain of the rollout, to rounding
    assert mpc["max_relative_difference"] < 1e-10 and mpc["speedup"] > 0


def test_the_intermediate_fit_section_compares_the_new_fit_with_its_baselines(tiny_report):
    """Every route is timed, the structured and autodiff fits agree, and the flop share is a
    fraction (the tiny benchmark's ``intermediate_fit_rates(5, 2, 3, 1)``)."""
    fit = tiny_report["intermediate_fit"]["H=5"]
    assert set(fit["fits_per_second"]) == {
        "levenberg-marquardt",
        "levenberg-marquardt-autodiff",
        "naive Adam (2,000 steps)",
        "naive scipy LM",
    }
    assert all(rate > 0 for rate in fit["fits_per_second"].values())
    assert fit["max_difference_from_autodiff"] < 1e-9 and fit["unconverged"] == 0
    assert 0 < fit["fraction_of_flop_limit"] < 1
    assert fit["flops_per_evaluation"]["structured"] < fit["flops_per_evaluation"]["autodiff"]
    grams = bench.gram_timings(2, horizon=3, n_lengths=4)
    assert grams["max_relative_difference"] < 1e-12


def test_the_population_limit_section_times_both_routes_to_the_same_minimum():
    report = bench.population_limit_timings(horizons=(8,))
    limit = report["H=8"]
    assert limit["starts"] == 16  # d_y = 1: SS, MS, zero and the grid of 13
    assert all(seconds > 0 for seconds in limit["seconds"].values())
    seconds = limit["seconds"]
    assert np.isclose(limit["speedup"], seconds["scipy per start"] / seconds["batched"])
    # the same minimum; the baseline, without a Newton polish, is not below it beyond rounding
    assert -1e-13 <= limit["B(I) excess of the baseline"] < 1e-9


def test_the_lag_order_section_times_each_predictor_on_the_same_windows(tiny_report):
    """The rolling origin of the lag orders: its windows end H rows before the series does,
    each predictor is timed at p = 1 and 5, and the ratio is I's time over SS's and MS's."""
    section = tiny_report["lagged_rolling_origin"]
    assert section["windows"] == 20
    assert section["N"] + 5 * 19 + section["H"] == section["rows"]
    for lags in ("p=1", "p=5"):
        seconds = section[lags]
        assert all(seconds[name] > 0 for name in ("SS", "MS", "I"))
        assert np.isclose(seconds["I / (SS + MS)"], seconds["I"] / (seconds["SS"] + seconds["MS"]))
