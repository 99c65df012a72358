"""msbook.bench: the engine-against-naive benchmark runs and reports consistent numbers."""

import numpy as np

from msbook.bench import run


def test_a_tiny_benchmark_reports_every_phase_and_rate():
    report = run(n_datasets=4, n_lengths=3, n_naive_fits=1)
    assert report["fits_per_estimator"] == 4 * report["lengths"]
    assert set(report["speedup"]) == {"SS", "I", "MS", "I (scipy)"}
    for name, rates in report["throughput_fits_per_second"].items():
        assert rates["engine"] > 0 and rates["naive"] > 0
        assert np.isclose(report["speedup"][name], rates["engine"] / rates["naive"])
    assert all(seconds >= 0 for seconds in report["engine_seconds"].values())
    assert 0 <= report["fraction_outside_simulation_and_grams"] <= 1
    mpc = report["mpc_gain"]  # the Riccati gain is the MPC gain of the rollout, to rounding
    assert mpc["max_relative_difference"] < 1e-10 and mpc["speedup"] > 0
