"""sktime's estimator checks of msbook.forecast.MultiStepForecaster (``make estimator-checks``).

They run every check of sktime's forecaster contract on the parameter sets of
``MultiStepForecaster.get_test_params`` (over a thousand checks, more than a minute), so they
run as their own target, after ``make test`` in CI, not inside ``make test``.
"""

import pytest

pytest.importorskip("sktime")

from sktime.utils.estimator_checks import check_estimator  # noqa: E402

from msbook.forecast import MultiStepForecaster  # noqa: E402


def test_the_forecaster_passes_sktimes_estimator_checks():
    """Every check passes (``raise_exceptions`` turns a failed one into this test's failure)."""
    results = check_estimator(MultiStepForecaster, raise_exceptions=True, verbose=False)
    assert results and all(value == "PASSED" for value in results.values())
