"""Compare two identification libraries on series from a known system: order, accuracy, speed.

N4SID (``nfoursid``, through :func:`msbook.fit.identification.identify`) against maximum likelihood
(``statsmodels``' ARIMA(n, 0, n), whose state-space form is already eq. (1) with D_v = 0), both
with the order chosen by BIC among 1..3, on replicate series of the paper's misspecified system
(scalar output, no input). Prints JSON: per method, the orders chosen, the median relative
error of B(X) (X = SS, I, MS) at H = 5 of the chosen model, and the median seconds per series.

    python tools/compare_identifiers.py [--out FILE.json]

runs two cases, a = 0.75 at T = 2,000 and a = 0.5 at T = 5,000, 10 series each; the book's
real-series chapter reads the stored result (book/paper_scale/paper/identifier-comparison.json).
"""

from __future__ import annotations

import argparse
import json
import time
import warnings

import jax
import numpy as np

from msbook.fit.identification import identify
from msbook.models.simulation import simulate
from msbook.models.systems import LinearSystem, misspecified_system
from msbook.theory.limits import system_limits

HORIZON = 5
ORDERS = (1, 2, 3)


def maximum_likelihood(outputs: np.ndarray) -> tuple[int, LinearSystem]:
    """Maximum likelihood: statsmodels' ARIMA(n, 0, n), n by BIC, as eq. (1)."""
    from statsmodels.tsa.arima.model import ARIMA

    fits = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for n in ORDERS:
            fits[n] = ARIMA(outputs - outputs.mean(), order=(n, 0, n), trend="n").fit()
    order = min(fits, key=lambda n: fits[n].bic)
    model = fits[order].model
    model.update(fits[order].params)
    ssm = model.ssm
    A = np.asarray(ssm["transition"])
    return order, LinearSystem(
        A=A,
        B=np.zeros((len(A), 0)),
        Bw=np.asarray(ssm["selection"]) * np.sqrt(np.asarray(ssm["state_cov"])[0, 0]),
        C=np.asarray(ssm["design"]),
        Dv=np.zeros((1, 1)),
    )


def subspace(outputs: np.ndarray) -> tuple[int, LinearSystem]:
    """N4SID with BIC (the package's identification)."""
    found = identify(outputs, max_order=max(ORDERS))
    return found.order, found.model.to_system()


CASES = ((0.75, 2000), (0.5, 5000))
REPLICATES = 10


def compare(a: float, length: int, replicates: int) -> dict:
    """Both methods on ``replicates`` series of length T of the misspecified system at a."""
    system = misspecified_system(a)
    truth = system_limits(system, HORIZON).losses
    data = simulate(system, jax.random.key(0), replicates, length, True)
    report = {"a": a, "T": length, "replicates": replicates, "true_order": 2}
    for name, method in (("N4SID (nfoursid)", subspace), ("ML (statsmodels)", maximum_likelihood)):
        orders, errors, seconds = [], [], []
        for i in range(replicates):
            start = time.perf_counter()
            order, found = method(np.asarray(data.outputs[i, :, 0]))
            seconds.append(time.perf_counter() - start)
            orders.append(order)
            values = system_limits(found, HORIZON).losses
            errors.append([abs(values[x] / truth[x] - 1) for x in truth])
        report[name] = {
            "orders": orders,
            "median_relative_error_B": dict(zip(truth, np.median(errors, 0).tolist(), strict=True)),
            "median_seconds": float(np.median(seconds)),
        }
    return report


def main() -> None:  # noqa: D103
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", help="write the JSON here as well as to stdout")
    args = parser.parse_args()
    text = json.dumps([compare(a, length, REPLICATES) for a, length in CASES], indent=1)
    print(text)
    if args.out:
        with open(args.out, "w") as handle:
            handle.write(text + "\n")


if __name__ == "__main__":
    main()
