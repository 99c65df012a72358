"""The crossover roots of the committed runs, read by system and pair."""

import json
from pathlib import Path

import pytest

from msbook.experiments.root_lateness import CrossoverRoot, crossover_roots

SUMMARIES = Path(__file__).resolve().parents[1] / "book" / "paper_scale" / "paper"
PAIRS = [("SS", "I"), ("SS", "MS"), ("I", "MS")]


def _summary(name: str) -> dict:
    return json.loads((SUMMARIES / f"{name}.json").read_text())


def test_a_root_says_how_late_it_comes_in_standard_errors_and_per_cent():
    root = CrossoverRoot("a = 0.5", ("I", "MS"), 100.0, 110.0, 4.0)
    assert root.z == pytest.approx(2.5) and root.ratio == pytest.approx(1.1)
    assert root.late_percent == pytest.approx(10.0)
    assert root.relative_error == pytest.approx(4 / 110) and root.name == "I->MS"
    assert root.delay == pytest.approx(10.0) and root.slug == "a0p5_I_MS"
    assert CrossoverRoot("noisy sensor", ("I", "MS"), 1, 2, 1).slug == "noisy_sensor_I_MS"
    assert CrossoverRoot("x", ("SS", "I"), 100.0, 90.0, 5.0).z == pytest.approx(-2.0)


def test_both_summaries_are_read_by_system_and_pair():
    finite_n, crossovers = _summary("finite_n"), _summary("crossovers")
    chapter, paper = crossover_roots(finite_n), crossover_roots(crossovers)
    systems = ["a = 0.5", "a = 0.75", "a = 0.9"]
    assert list(paper) == [(label, pair) for label in systems for pair in PAIRS]
    assert list(chapter) == [*paper, ("noisy sensor", ("I", "MS"))]  # SS loses to I at every N
    entry = crossovers["crossovers"]["0.75"]["I->MS"]
    root = paper["a = 0.75", ("I", "MS")]
    assert (root.theory, root.monte_carlo, root.standard_error) == (
        entry["theory"],
        entry["monte_carlo"],
        entry["standard_error"],
    )
    assert root.system == "a = 0.75" and root.pair == ("I", "MS")
    # the two runs share the closed forms: the same N* for the paper's three systems
    for key, paper_root in paper.items():
        assert chapter[key].theory == pytest.approx(paper_root.theory, rel=1e-9)
    assert str(root).startswith("a = 0.75: N*(I->MS) = 179 (theory), 242 ± 1.3 (Monte Carlo)")
