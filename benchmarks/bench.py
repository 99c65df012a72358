"""Benchmark: the Fig. 1 Monte Carlo engine against a naive refit-from-scratch implementation.

    python benchmarks/bench.py [--datasets 250] [--lengths 30] [--naive-fits 12]

The engine simulates a batch of datasets, forms every Gram matrix of an N-grid from one
prefix sum and fits SS, MS (closed form) and I (vmapped Levenberg-Marquardt) on all of them
at once. The naive implementation refits each estimator from scratch for each dataset and
each N: numpy ``lstsq`` on the explicit regressor matrices for SS and MS, and for I both the
paper's Adam (step 1e-2, 2,000 steps, initialised at SS, jitted, compile time excluded) and a
per-fit ``scipy.optimize.least_squares`` (Levenberg-Marquardt on the raw residuals, from SS).
Both run in the same process on the same kind of problem; throughput is fits per second.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable
from typing import Any, TypeVar

import jax
import jax.numpy as jnp
import numpy as np
import optax
import scipy.optimize

from msbook.experiments.forecasting import window_forecasts
from msbook.experiments.montecarlo import length_grid
from msbook.fit import intermediate_objective
from msbook.fit.estimators import (
    intermediate_model,
    multi_step_predictor,
    single_step_model,
    single_step_predictor,
)
from msbook.fit.intermediate_objective import (
    autodiff_derivatives,
    compress,
    structured_derivatives,
    weighted_rollout_distance,
)
from msbook.models.grams import per_sample, prefix_gram, regression_grams, regression_vectors
from msbook.models.moments import population_grams
from msbook.models.rollout import rollout_predictor, rollout_predictor_numpy
from msbook.models.simulation import simulate
from msbook.models.systems import (
    misspecified_controlled_system,
    misspecified_system,
    well_specified_system,
)
from msbook.theory.control import feedback_gain, rolled_out_feedback_gain
from msbook.theory.limits import least_squares_limit, rolled_out_minimum, starting_points

ADAM_STEPS = 2000

T = TypeVar("T")


def _timed(function: Callable[[], T]) -> tuple[T, float]:
    start = time.perf_counter()
    result = jax.block_until_ready(function())
    return result, time.perf_counter() - start


def engine_phases(trajectories, lengths: np.ndarray, horizon: int) -> dict[str, float]:
    """Wall time of each phase of the engine on one batch (after compilation)."""
    outputs, inputs = trajectories.outputs, trajectories.inputs
    grams = lambda: (  # noqa: E731
        regression_grams(outputs, inputs, 1, lengths),
        regression_grams(outputs, inputs, horizon, lengths),
    )
    (single, multi), _ = _timed(grams)  # compile
    (single, multi), gram_time = _timed(grams)
    _timed(lambda: single_step_predictor(single, horizon))
    _, ss_time = _timed(lambda: single_step_predictor(single, horizon))
    _timed(lambda: multi_step_predictor(multi))
    _, ms_time = _timed(lambda: multi_step_predictor(multi))
    G_y, G_u = single_step_model(single)
    fit_i = lambda: intermediate_model(multi, G_y, G_u, horizon).G_y  # noqa: E731
    _timed(fit_i)
    _, i_time = _timed(fit_i)
    return {"grams": gram_time, "SS": ss_time, "MS": ms_time, "I": i_time}


def _regression_matrices(outputs: np.ndarray, inputs: np.ndarray, horizon: int, length: int):
    n = length - horizon
    regressors = np.hstack([outputs[:n]] + [inputs[i : i + n] for i in range(horizon)])
    targets = np.hstack([outputs[k : k + n] for k in range(1, horizon + 1)])
    return regressors, targets


def _naive_adam(horizon: int):
    optimizer = optax.adam(1e-2)

    @jax.jit
    def fit(regressors, targets, G_y0, G_u0):
        def loss(params):
            G = rollout_predictor(params[0], params[1], horizon)
            return jnp.mean(jnp.sum((targets - regressors @ G.T) ** 2, axis=1))

        def step(carry, _):
            params, state = carry
            updates, state = optimizer.update(jax.grad(loss)(params), state, params)
            return (optax.apply_updates(params, updates), state), None

        params = (G_y0, G_u0)
        (params, _), _ = jax.lax.scan(step, (params, optimizer.init(params)), None, ADAM_STEPS)
        return params

    return fit


def _naive_scipy(regressors, targets, single_step, d_y: int, horizon: int) -> np.ndarray:
    """I by a per-fit ``scipy.optimize.least_squares`` (LM) on the raw residuals, from SS."""
    d_u = single_step.shape[1] - d_y

    def residual(theta):
        G_y, G_u = theta[: d_y * d_y].reshape(d_y, d_y), theta[d_y * d_y :].reshape(d_y, d_u)
        return (targets - regressors @ rollout_predictor_numpy(G_y, G_u, horizon).T).ravel()

    return scipy.optimize.least_squares(residual, single_step.ravel(), method="lm").x


def naive_fit_times(trajectories, lengths: np.ndarray, horizon: int, n_fits: int) -> dict:
    """Mean seconds per fit of the naive implementation over ``n_fits`` (dataset, N) pairs."""
    outputs, inputs = np.asarray(trajectories.outputs), np.asarray(trajectories.inputs)
    rng = np.random.default_rng(0)
    pairs = [(rng.integers(outputs.shape[0]), rng.choice(lengths)) for _ in range(n_fits)]
    adam = _naive_adam(horizon)
    times = {"SS": 0.0, "MS": 0.0, "I": 0.0, "I (scipy)": 0.0}
    for dataset, length in pairs:
        start = time.perf_counter()
        regressors, targets = _regression_matrices(outputs[dataset], inputs[dataset], 1, length)
        single, *_ = np.linalg.lstsq(regressors, targets, rcond=None)
        times["SS"] += time.perf_counter() - start
        start = time.perf_counter()
        regressors, targets = _regression_matrices(
            outputs[dataset], inputs[dataset], horizon, length
        )
        np.linalg.lstsq(regressors, targets, rcond=None)
        times["MS"] += time.perf_counter() - start
        d_y = outputs.shape[-1]
        args = (jnp.asarray(regressors), jnp.asarray(targets))
        init = (jnp.asarray(single.T[:, :d_y]), jnp.asarray(single.T[:, d_y:]))
        jax.block_until_ready(adam(*args, *init))  # compile for this N (not timed)
        _, elapsed = _timed(lambda: adam(*args, *init))  # noqa: B023
        times["I"] += elapsed
        start = time.perf_counter()
        _naive_scipy(regressors, targets, single.T, d_y, horizon)
        times["I (scipy)"] += time.perf_counter() - start
    return {name: total / n_fits for name, total in times.items()}


def mpc_gain_timings(n_predictors: int, horizon: int = 20, d_y: int = 2, d_u: int = 1) -> dict:
    """Seconds per applied MPC gain of a rolled-out predictor: from G (baseline) and by Riccati.

    The baseline solves the (H d_u)-dimensional normal equations of :func:`feedback_gain` on
    G(G_y, G_u); :func:`rolled_out_feedback_gain` runs the H-step Riccati recursion on
    (G_y, G_u). Same stable random models, both compiled before timing, same run.
    """
    rng = np.random.default_rng(0)
    stable = rng.standard_normal((n_predictors, d_y, d_y))
    stable *= 0.9 / np.max(np.abs(np.linalg.eigvals(stable)), axis=-1)[:, None, None]
    G_y, G_u = jnp.asarray(stable), jnp.asarray(rng.standard_normal((n_predictors, d_y, d_u)))
    G = jax.vmap(lambda gy, gu: rollout_predictor(gy, gu, horizon))(G_y, G_u)
    from_G = jax.jit(lambda g: feedback_gain(g, d_y, d_u))
    riccati = jax.jit(lambda gy, gu: rolled_out_feedback_gain(gy, gu, horizon))
    from_G(G).block_until_ready(), riccati(G_y, G_u).block_until_ready()
    baseline, baseline_time = _timed(lambda: from_G(G).block_until_ready())
    ours, riccati_time = _timed(lambda: riccati(G_y, G_u).block_until_ready())
    scale = float(jnp.max(jnp.abs(baseline)))
    return {
        "shape": f"H={horizon}, d_y={d_y}, d_u={d_u}, {n_predictors} predictors",
        "seconds_per_gain": {
            "from G": baseline_time / n_predictors,
            "Riccati": riccati_time / n_predictors,
        },
        "speedup": baseline_time / riccati_time,
        "max_relative_difference": float(jnp.max(jnp.abs(baseline - ours))) / scale,
    }


FIT_SYSTEMS = {5: 0.5, 20: 0.9}
"""The I fits the benchmark times: H -> a of the well-specified system (Fig. 1's H = 5, a = 0.5
and Fig. 4's H = 20, a = 0.9)."""


def machine_flop_rate(size: int = 2000, repeats: int = 5) -> float:
    """Sustained float64 flop/s of this machine: the best of ``repeats`` jitted matrix products."""
    a, b = jax.random.normal(jax.random.key(3), (2, size, size))
    product = jax.jit(lambda x, y: x @ y)
    product(a, b).block_until_ready()
    best = min(_timed(lambda: product(a, b))[1] for _ in range(repeats))
    return 2 * size**3 / best


def evaluation_flops(horizon: int, n_fits: int, d_y: int = 2, d_u: int = 1) -> dict[str, float]:
    """Flops per fit of one Levenberg-Marquardt evaluation, by XLA's cost analysis.

    One evaluation: f at a candidate, then grad f and the Hessian at the kept point. XLA's
    cost analysis counts the body of a loop once, so the structured derivatives' recursions
    are counted unrolled (the fit itself unrolls them only up to
    ``intermediate_objective.UNROLL_UP_TO``; the arithmetic is the same).
    """
    rng = np.random.default_rng(0)
    d_z = d_y + horizon * d_u
    target = jnp.asarray(rng.standard_normal((n_fits, horizon * d_y, d_z)))
    root = rng.standard_normal((n_fits, d_z, d_z))
    second_moment = jnp.asarray(root @ np.swapaxes(root, 1, 2))
    theta = jnp.asarray(rng.standard_normal((n_fits, d_y * (d_y + d_u))))
    weights = jnp.ones(horizon)
    n_y = d_y * d_y

    def value(t, T, S):
        G_y, G_u = t[:n_y].reshape(d_y, d_y), t[n_y:].reshape(d_y, d_u)
        return weighted_rollout_distance(G_y, G_u, T, S, horizon, None, scan=False)

    def structured(t, T, S, blocks):
        return value(t, T, S), structured_derivatives(t, blocks, d_y)

    def autodiff(t, T, S, blocks):
        return value(t, T, S), autodiff_derivatives(lambda x: value(x, T, S), t)

    # the compressed blocks are computed once per fit, not per evaluation: an input here
    blocks = jax.jit(jax.vmap(lambda T, S: compress(T, S, d_u, weights)))(target, second_moment)
    flops = {}
    unroll_up_to = intermediate_objective.UNROLL_UP_TO
    for name, evaluation in (("structured", structured), ("autodiff", autodiff)):
        intermediate_objective.UNROLL_UP_TO = horizon
        try:
            lowered = jax.jit(jax.vmap(evaluation)).lower(theta, target, second_moment, blocks)
        finally:
            intermediate_objective.UNROLL_UP_TO = unroll_up_to
        compiled = lowered.compile()
        analysis: Any = compiled.cost_analysis()
        analysis = analysis[0] if isinstance(analysis, list) else analysis
        flops[name] = float(analysis["flops"]) / n_fits
    return flops


def intermediate_fit_rates(
    horizon: int, n_datasets: int, n_lengths: int, n_naive_fits: int
) -> dict[str, object]:
    """I fits per second at horizon H, new fit against its baselines.

    The structured fit, the autodiff fit (its baseline), the naive Adam and scipy baselines, and
    the share of the machine's flop rate the structured fit reaches (useful flops: (accepted
    steps + 1) evaluations per fit).
    """
    system = well_specified_system(FIT_SYSTEMS[horizon])
    lengths = length_grid(max(50, 3 * horizon), 3000, n_lengths)
    data = simulate(system, jax.random.key(2), n_datasets, int(lengths.max()))
    single = regression_grams(data.outputs, data.inputs, 1, lengths, output_gram=False)
    multi = regression_grams(data.outputs, data.inputs, horizon, lengths, output_gram=False)
    G_y, G_u = single_step_model(single)
    n_fits = n_datasets * lengths.size
    rates, fits = {}, {}
    for method in ("levenberg-marquardt", "levenberg-marquardt-autodiff"):
        fit = lambda: intermediate_model(multi, G_y, G_u, horizon, method=method)  # noqa: B023, E731
        _timed(fit)  # compile
        fits[method], seconds = _timed(fit)
        rates[method] = n_fits / seconds
    naive = naive_fit_times(data, lengths, horizon, n_naive_fits)
    rates["naive Adam (2,000 steps)"] = 1 / naive["I"]
    rates["naive scipy LM"] = 1 / naive["I (scipy)"]
    ours, baseline = fits["levenberg-marquardt"], fits["levenberg-marquardt-autodiff"]
    flops = evaluation_flops(horizon, 64)
    evaluations = float(jnp.mean(ours.steps)) + 1
    machine = machine_flop_rate()
    return {
        "shape": f"H={horizon}, well-specified a={FIT_SYSTEMS[horizon]}, {n_fits} fits",
        "fits_per_second": rates,
        "flops_per_evaluation": flops,
        "machine_flops_per_second": machine,
        "fraction_of_flop_limit": rates["levenberg-marquardt"]
        * evaluations
        * flops["structured"]
        / machine,
        "max_difference_from_autodiff": float(
            max(
                jnp.max(jnp.abs(ours.G_y - baseline.G_y)), jnp.max(jnp.abs(ours.G_u - baseline.G_u))
            )
        ),
        "unconverged": int(jnp.sum(~ours.converged)),
    }


def gram_timings(n_datasets: int, horizon: int = 20, n_lengths: int = 200) -> dict[str, object]:
    """Seconds to accumulate the H-step Grams of a paper-scale N grid, two ways.

    By running sums of lagged products (the engine) and by prefix sums of the whole Gram
    matrix (the baseline).
    """
    system = well_specified_system(0.9)
    lengths = length_grid(3 * horizon, 3000, n_lengths)
    data = simulate(system, jax.random.key(4), n_datasets, int(lengths.max()))
    counts = lengths - horizon
    engine = lambda: regression_grams(data.outputs, data.inputs, horizon, lengths, False)  # noqa: E731
    baseline = lambda: prefix_gram(  # noqa: E731
        regression_vectors(data.outputs, data.inputs, horizon), counts
    )
    _timed(engine), _timed(baseline)
    grams, engine_seconds = _timed(engine)
    whole, baseline_seconds = _timed(baseline)
    d_z = grams.zz.shape[-1]
    scale = float(jnp.max(jnp.abs(whole)))
    difference = max(
        float(jnp.max(jnp.abs(grams.zz - whole[..., :d_z, :d_z]))),
        float(jnp.max(jnp.abs(grams.Yz - whole[..., d_z:, :d_z]))),
    )
    return {
        "shape": f"H={horizon}, {n_datasets} datasets, {lengths.size} values of N",
        "seconds": {"lagged sums": engine_seconds, "whole Gram prefix sums": baseline_seconds},
        "speedup": baseline_seconds / engine_seconds,
        "max_relative_difference": difference / scale,
    }


LIMIT_HORIZONS = (5, 20)
"""Horizons of the population-limit section, on the Section V-B system at a = 0.6."""


def _per_start_scipy_minimum(grams, horizon: int, starts_y, starts_u) -> float:
    """B(I) by one ``scipy.optimize.least_squares`` per start, the best of them.

    Levenberg-Marquardt with finite differences and no Newton polish: the baseline of the
    batched multi-start descent.
    """
    d_y, d_u = starts_u.shape[1:]
    blocks = per_sample(grams)
    target = least_squares_limit(grams)
    factor = np.linalg.cholesky(blocks.zz)
    floor = float(np.trace(blocks.YY) - np.sum(target * blocks.Yz))

    def residual(theta):
        model = theta.reshape(d_y, d_y + d_u)
        return (
            (rollout_predictor_numpy(model[:, :d_y], model[:, d_y:], horizon) - target) @ factor
        ).ravel()

    best = np.inf
    for G_y0, G_u0 in zip(starts_y, starts_u, strict=True):
        theta0 = np.concatenate([G_y0, G_u0], axis=1).ravel()
        with np.errstate(over="ignore", invalid="ignore"):
            result = scipy.optimize.least_squares(residual, theta0, method="lm", xtol=1e-14)
        value = floor + 2 * result.cost
        best = min(best, value) if np.isfinite(value) else best
    return best


def population_limit_timings(horizons=LIMIT_HORIZONS, a: float = 0.6) -> dict[str, object]:
    """Seconds per population limit of I, two ways, on the same starts and Grams.

    :func:`msbook.theory.limits.rolled_out_minimum` (every start at once, exact Jacobian, then
    Newton) against one scipy Levenberg-Marquardt per start with finite differences.
    """
    system = misspecified_controlled_system(a)
    report: dict[str, object] = {}
    for horizon in horizons:
        grams = population_grams(system, horizon)
        single = least_squares_limit(population_grams(system, 1))
        d_y = single.shape[0]
        starts = starting_points(
            (single[:, :d_y], single[:, d_y:]), least_squares_limit(grams), 0, 0
        )
        ours, ours_seconds = _timed(lambda: rolled_out_minimum(grams, horizon, *starts))  # noqa: B023
        baseline, baseline_seconds = _timed(
            lambda: _per_start_scipy_minimum(grams, horizon, *starts)  # noqa: B023
        )
        report[f"H={horizon}"] = {
            "starts": int(starts[0].shape[0]),
            "seconds": {"batched": ours_seconds, "scipy per start": baseline_seconds},
            "speedup": baseline_seconds / ours_seconds,
            "B(I) excess of the baseline": (baseline - ours.bias) / abs(ours.bias),
        }
    return report


LAGGED_WINDOWS = 706
"""The rolling origin of the lag-order section: 706 windows, H = 5 rows apart by a stride of 5,
on a series of 4,032 rows (the forecasting comparison's design)."""


def lagged_rolling_origin_timings(
    windows: int | None = None,
    rows: int = 4032,
    horizon: int = 5,
    stride: int = 5,
    lags_list=(1, 5),
) -> dict[str, object]:
    """Warm seconds of SS, MS and I on a rolling origin at each lag order p, side by side.

    The series is one stationary rollout of the misspecified system (a = 0.75: an AR(1)
    observed through noise, so no finite p is exact); the windows end at t = N, N + stride,
    ... (the last at T - H) with N set so that there are ``windows`` of them (default
    :data:`LAGGED_WINDOWS`). Each predictor's
    :func:`msbook.experiments.forecasting.window_forecasts` (centring, fits, forecasts) is
    timed on its second call; "I / (SS + MS)" is the ratio the lag orders are judged by.
    """
    windows = LAGGED_WINDOWS if windows is None else windows
    outputs = np.asarray(
        simulate(misspecified_system(0.75), jax.random.key(4), 1, rows, True).outputs[0]
    )
    length = rows - horizon - stride * (windows - 1)
    ends = np.arange(length, rows - horizon + 1, stride)
    report: dict[str, object] = {"rows": rows, "H": horizon, "N": int(length), "windows": len(ends)}
    for lags in lags_list:
        seconds = {}
        for name in ("SS", "MS", "I"):

            def forecast(name=name, lags=lags):
                return window_forecasts(outputs, None, ends, length, horizon, name, lags=lags)

            forecast()
            seconds[name] = _timed(forecast)[1]
        seconds["I / (SS + MS)"] = seconds["I"] / (seconds["SS"] + seconds["MS"])
        report[f"p={lags}"] = seconds
    return report


def run(
    n_datasets: int,
    n_lengths: int,
    n_naive_fits: int,
    a: float = 0.5,
    horizon: int = 5,
    fit_datasets: int = 50,
    fit_lengths: int = 200,
):
    """Run the benchmark and return its report.

    The I-fit and Gram sections use ``fit_datasets`` datasets on a paper-scale grid of
    ``fit_lengths`` values of N (10,000 fits per route and H by default: the batch sizes of a
    paper-scale chunk, where cache effects are those of the real runs).
    """
    system = well_specified_system(a)
    lengths = length_grid(50, 3000, n_lengths)
    trajectories = simulate(system, jax.random.key(0), n_datasets, int(lengths.max()))
    _timed(lambda: simulate(system, jax.random.key(0), n_datasets, int(lengths.max())).states)
    _, simulation_time = _timed(
        lambda: simulate(system, jax.random.key(1), n_datasets, int(lengths.max())).states
    )
    phases = engine_phases(trajectories, lengths, horizon)
    n_fits = n_datasets * lengths.size
    naive = naive_fit_times(trajectories, lengths, horizon, n_naive_fits)
    shared = simulation_time + phases["grams"]
    report: dict[str, Any] = {
        "system": f"well-specified a={a}, H={horizon}",
        "datasets": n_datasets,
        "lengths": lengths.size,
        "N_max": int(lengths.max()),
        "fits_per_estimator": n_fits,
        "engine_seconds": {"simulation": simulation_time, **phases},
        "naive_seconds_per_fit": naive,
        "throughput_fits_per_second": {},
        "speedup": {},
    }
    engine_total = simulation_time + sum(phases.values())
    report["fraction_outside_simulation_and_grams"] = 1 - shared / engine_total
    report["mpc_gain"] = mpc_gain_timings(n_fits, horizon=20)
    report["intermediate_fit"] = {
        f"H={h}": intermediate_fit_rates(h, fit_datasets, fit_lengths, n_naive_fits)
        for h in FIT_SYSTEMS
    }
    report["grams"] = gram_timings(fit_datasets, n_lengths=fit_lengths)
    report["population_limit"] = population_limit_timings()
    report["lagged_rolling_origin"] = lagged_rolling_origin_timings()
    naive_names = {"SS": "SS", "I": "I", "MS": "MS", "I (scipy)": "I"}
    for naive_name, engine_name in naive_names.items():
        # charge the engine its own fit plus a third of simulation and Gram accumulation
        engine_time = phases[engine_name] + shared / 3
        engine_rate = n_fits / engine_time
        naive_rate = 1.0 / naive[naive_name]
        report["throughput_fits_per_second"][naive_name] = {
            "engine": engine_rate,
            "naive": naive_rate,
        }
        report["speedup"][naive_name] = engine_rate / naive_rate
    return report


def main() -> None:
    """Command-line entry point: print a table and the JSON report."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--datasets", type=int, default=250)
    parser.add_argument("--lengths", type=int, default=30)
    parser.add_argument("--naive-fits", type=int, default=12)
    parser.add_argument("--fit-datasets", type=int, default=50)
    parser.add_argument("--fit-lengths", type=int, default=200)
    args = parser.parse_args()
    report = run(
        args.datasets,
        args.lengths,
        args.naive_fits,
        fit_datasets=args.fit_datasets,
        fit_lengths=args.fit_lengths,
    )
    print(f"{report['system']}: {report['datasets']} datasets x {report['lengths']} values of N")
    print(f"engine phases (s): {json.dumps(report['engine_seconds'])}")
    print(f"{'estimator':>9} {'engine fits/s':>14} {'naive fits/s':>13} {'speedup':>9}")
    for name, rates in report["throughput_fits_per_second"].items():
        print(
            f"{name:>9} {rates['engine']:14.1f} {rates['naive']:13.2f}"
            f" {report['speedup'][name]:9.0f}x"
        )
    outside = report["fraction_outside_simulation_and_grams"]
    print(f"share of engine wall time outside simulation and Gram accumulation: {outside:.0%}")
    mpc = report["mpc_gain"]
    print(
        f"MPC gain of a rolled-out predictor ({mpc['shape']}): "
        f"{1e6 * mpc['seconds_per_gain']['from G']:.2f} µs from G, "
        f"{1e6 * mpc['seconds_per_gain']['Riccati']:.2f} µs by Riccati ({mpc['speedup']:.1f}x)"
    )
    for shape, fit in report["intermediate_fit"].items():
        rates = ", ".join(f"{name} {rate:,.0f}" for name, rate in fit["fits_per_second"].items())
        print(f"I fits/s at {shape} ({fit['shape']}): {rates}")
        print(
            f"  flops per evaluation: {fit['flops_per_evaluation']['structured']:,.0f} structured,"
            f" {fit['flops_per_evaluation']['autodiff']:,.0f} autodiff; structured fit at"
            f" {fit['fraction_of_flop_limit']:.1%} of {fit['machine_flops_per_second'] / 1e9:.1f}"
            " GFlop/s"
        )
    grams = report["grams"]
    print(
        f"Gram accumulation ({grams['shape']}): {grams['seconds']['lagged sums']:.2f} s by lagged"
        f" sums, {grams['seconds']['whole Gram prefix sums']:.2f} s by whole-Gram prefix sums"
        f" ({grams['speedup']:.1f}x)"
    )
    for shape, limit in report["population_limit"].items():
        print(
            f"population limit of I at {shape} ({limit['starts']} starts):"
            f" {1e3 * limit['seconds']['batched']:.1f} ms batched,"
            f" {1e3 * limit['seconds']['scipy per start']:.1f} ms by scipy per start"
            f" ({limit['speedup']:.1f}x)"
        )
    print(json.dumps(report))


if __name__ == "__main__":
    main()
