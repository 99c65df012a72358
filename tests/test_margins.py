"""Claims with margin: the assertion, its z-score and the margin log."""

import json

import pytest

from msbook.experiments import margins
from msbook.models import seeds


def test_a_difference_above_its_margin_passes_and_returns_its_z():
    assert margins.assert_exceeds(3.1, 1.0, "clear") == pytest.approx(3.1)


@pytest.mark.parametrize("difference", [2.9, -5.0, float("nan")])
def test_a_difference_within_its_margin_fails(difference):
    with pytest.raises(AssertionError, match="not above 3"):
        margins.assert_exceeds(difference, 1.0, "not clear")


def test_agreement_within_the_tolerance_passes_and_outside_it_fails():
    assert margins.assert_agrees(10.0, 11.0, 0.5, "close", within=3.5) == pytest.approx(-2.0)
    with pytest.raises(AssertionError, match="not within 3.5"):
        margins.assert_agrees(10.0, 12.0, 0.5, "far", within=3.5)
    with pytest.raises(AssertionError):
        margins.assert_agrees(float("nan"), 12.0, 0.5, "nan", within=3.5)


def test_a_standard_error_that_is_not_positive_is_refused():
    with pytest.raises(ValueError, match="positive"):
        margins.assert_exceeds(1.0, 0.0, "no error")


def test_every_margin_is_logged_with_its_shift(tmp_path, monkeypatch):
    log = tmp_path / "margins.jsonl"
    monkeypatch.setenv(margins.MARGIN_LOG_VARIABLE, str(log))
    monkeypatch.setenv(seeds.SEED_SHIFT_VARIABLE, "1")
    margins.assert_exceeds(4.0, 1.0, "first")
    with pytest.raises(AssertionError):
        margins.assert_agrees(0.0, 5.0, 1.0, "second", within=4)
    entries = [json.loads(line) for line in log.read_text().splitlines()]
    assert [(e["claim"], e["kind"], e["z"], e["threshold"], e["shift"]) for e in entries] == [
        ("first", "exceeds", 4.0, 3.0, 1),
        ("second", "agrees", -5.0, 4.0, 1),
    ]
