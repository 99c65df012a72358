"""Claims about Monte Carlo or optimiser output, asserted with their margin in standard errors.

A chapter or a test that says "X is larger than Y" of noisy numbers asserts it with
:func:`assert_exceeds`: the difference must be at least ``at_least`` (3 by default) of its
own standard errors, so that the claim holds on another seed and another CPU. A claim that a
Monte Carlo agrees with a closed form is asserted with :func:`assert_agrees`: within
``within`` standard errors. Both return the z-score, and both append it to the file that the
environment variable ``MSBOOK_MARGIN_LOG`` names (one JSON object a line), so that
``make robustness`` can list the smallest margins of every chapter under every seed shift.
"""

from __future__ import annotations

import json
import math
import os

from msbook.models.seeds import seed_shift

__all__ = ["MARGIN_LOG_VARIABLE", "MINIMUM_MARGIN", "assert_agrees", "assert_exceeds"]

MARGIN_LOG_VARIABLE = "MSBOOK_MARGIN_LOG"
"""The environment variable naming the file that every asserted margin is appended to."""
MINIMUM_MARGIN = 3.0
"""The least margin, in standard errors, with which a noisy difference is claimed."""


def _log(claim: str, kind: str, z: float, threshold: float) -> None:
    path = os.environ.get(MARGIN_LOG_VARIABLE)
    if not path:
        return
    entry = {"claim": claim, "kind": kind, "z": z, "threshold": threshold, "shift": seed_shift()}
    with open(path, "a", encoding="utf-8") as log:
        log.write(json.dumps(entry) + "\n")


def _z(difference: float, standard_error: float) -> float:
    if not standard_error > 0:
        raise ValueError(f"the standard error must be positive, got {standard_error}")
    return float(difference) / float(standard_error)


def assert_exceeds(
    difference: float, standard_error: float, claim: str, at_least: float = MINIMUM_MARGIN
) -> float:
    """Assert ``difference > at_least * standard_error``: a positive difference, with margin.

    Parameters
    ----------
    difference : float
        The estimated difference that the claim says is positive (write ``Y - X`` for "X is
        smaller than Y").
    standard_error : float
        Its standard error (paired, where the two sides share datasets).
    claim : str
        The claim in words; the assertion's message and the margin log's key.
    at_least : float
        The margin required, in standard errors.

    Returns
    -------
    float
        The z-score ``difference / standard_error``.

    Raises
    ------
    AssertionError
        If the z-score is not above ``at_least`` (or is NaN).

    Examples
    --------
    >>> import msbook as ms
    >>> ms.assert_exceeds(0.5, 0.1, "SS loses to MS at N = 1000")
    5.0
    >>> ms.assert_exceeds(0.2, 0.1, "SS loses to MS at N = 100")
    Traceback (most recent call last):
    ...
    AssertionError: SS loses to MS at N = 100: z = 2.00, not above 3 standard errors
    """
    z = _z(difference, standard_error)
    _log(claim, "exceeds", z, at_least)
    if not z > at_least:
        raise AssertionError(f"{claim}: z = {z:.2f}, not above {at_least:g} standard errors")
    return z


def assert_agrees(
    estimate: float, reference: float, standard_error: float, claim: str, within: float = 3.5
) -> float:
    """Assert ``abs(estimate - reference) < within * standard_error``: agreement to its error.

    Parameters
    ----------
    estimate : float
        The Monte Carlo (or otherwise noisy) estimate.
    reference : float
        The closed form, or another estimate (then ``standard_error`` is the combined one).
    standard_error : float
        The standard error of ``estimate - reference``.
    claim : str
        The claim in words.
    within : float
        The tolerance in standard errors.

    Returns
    -------
    float
        The z-score ``(estimate - reference) / standard_error``.

    Raises
    ------
    AssertionError
        If ``abs(z)`` is not below ``within`` (or is NaN).

    Examples
    --------
    >>> import msbook as ms
    >>> round(ms.assert_agrees(2.6, 2.5, 0.05, "c_SS agrees with its theory"), 6)
    2.0
    >>> ms.assert_agrees(2.8, 2.5, 0.05, "c_SS agrees with its theory")
    Traceback (most recent call last):
    ...
    AssertionError: c_SS agrees with its theory: z = +6.00, not within 3.5 standard errors
    """
    z = _z(estimate - reference, standard_error)
    _log(claim, "agrees", z, within)
    if not abs(z) < within or math.isnan(z):
        raise AssertionError(f"{claim}: z = {z:+.2f}, not within {within:g} standard errors")
    return z
