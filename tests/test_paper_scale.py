"""msbook.book.paper_scale: the paper-scale page from reproduce's summaries."""

import json
import shutil
from pathlib import Path

import pytest

from msbook.book.paper_scale import load_summary, paper_scale_page
from msbook.run.chunk_store import ResultsMismatchError
from msbook.run.reproduce import FIGURES

COMMITTED = Path(__file__).resolve().parents[1] / "book" / "paper_scale"


def test_page_has_a_row_per_figure_and_says_what_was_not_run(tmp_path):
    (tmp_path / "reduced").mkdir()
    summary = {"config": {"n_datasets": 100, "lengths": [60, 300, 3000]}}
    summary["compute_seconds_all_chunks"] = 12.4
    (tmp_path / "reduced" / "fig1.json").write_text(json.dumps(summary))
    (tmp_path / "reduced" / "fig1.png").write_bytes(b"")
    page = paper_scale_page(tmp_path)
    names = ("| Fig. ", "| Crossover", "| Finite-N", "| Prop. V.1")
    rows = [line for line in page.splitlines() if line.startswith(names)]
    assert len(rows) == len(FIGURES)
    fig1 = next(row for row in rows if row.startswith("| Fig. 1 "))
    assert "| not run | — | — | 100 datasets × 3 N | 12 s of compute | — |" in fig1
    assert "**" in fig1
    assert f"![Fig. 1, reduced scale]({tmp_path.as_posix()}/reduced/fig1.png)" in page
    assert page.count("not run") >= 2 * len(FIGURES) - 1


def test_a_closed_form_figure_has_no_datasets(tmp_path):
    (tmp_path / "paper").mkdir()
    (tmp_path / "paper" / "fig3.json").write_text(json.dumps({"config": {"H": [1, 2]}}))
    fig3 = next(r for r in paper_scale_page(tmp_path).splitlines() if r.startswith("| Fig. 3 "))
    assert "| closed form | < 1 s | — |" in fig3


def test_a_run_finished_in_one_call_shows_its_wall_time_and_unconverged_fits(tmp_path):
    (tmp_path / "paper").mkdir()
    summary = {
        "config": {"n_datasets": 2500, "lengths": [20, 3000]},
        "workers": 2,
        "wall_seconds_this_call": 49.6,
        "compute_seconds_all_chunks": 87.6,
        "chunks": {"total": 10, "computed_this_call": 10},
        "unconverged_I_fits": {"0.5": 0, "0.9": 3},
    }
    (tmp_path / "paper" / "fig1.json").write_text(json.dumps(summary))
    fig1 = next(r for r in paper_scale_page(tmp_path).splitlines() if r.startswith("| Fig. 1 "))
    assert "| 2,500 datasets × 2 N | 50 s wall (2 processes) | 3 |" in fig1
    summary["chunks"]["computed_this_call"] = 4  # resumed: this call's wall is not the run's
    (tmp_path / "paper" / "fig1.json").write_text(json.dumps(summary))
    fig1 = next(r for r in paper_scale_page(tmp_path).splitlines() if r.startswith("| Fig. 1 "))
    assert "| 88 s of compute | 3 |" in fig1


def test_the_crossover_run_has_its_row_and_its_grid_per_system(tmp_path):
    (tmp_path / "paper").mkdir()
    lengths = {"0.5": [60, 300, 3000], "0.9": [40, 200, 2000]}
    summary = {"config": {"n_datasets": 64000, "lengths": lengths}}
    summary["compute_seconds_all_chunks"] = 200.0
    (tmp_path / "paper" / "crossovers.json").write_text(json.dumps(summary))
    page = paper_scale_page(tmp_path)
    row = next(r for r in page.splitlines() if r.startswith("| Crossover lengths N* "))
    assert "| 64,000 datasets × 3 N per system | 200 s of compute |" in row


def test_a_committed_summary_loads_when_it_is_of_this_codes_configuration():
    summary = load_summary("finite_n", seed=15, directory=COMMITTED)
    assert summary["figure"] == "finite_n" and summary["config"]["seed"] == 15
    assert load_summary("real-series", directory=COMMITTED)["figure"] == "real-series"
    assert "results" in load_summary("clear-calibration", directory=COMMITTED)  # no hash


def test_a_summary_of_another_configuration_is_refused(tmp_path):
    with pytest.raises(ResultsMismatchError, match="seed 16"):
        load_summary("finite_n", seed=16, directory=COMMITTED)
    (tmp_path / "paper").mkdir()
    summary = json.loads((COMMITTED / "paper" / "crossovers.json").read_text())
    summary["config"]["n_datasets"] += 1  # another run's configuration, under its old hash
    (tmp_path / "paper" / "crossovers.json").write_text(json.dumps(summary))
    with pytest.raises(ResultsMismatchError, match="another configuration"):
        load_summary("crossovers", directory=tmp_path)
    shutil.copy(COMMITTED / "paper" / "crossovers.json", tmp_path / "paper")
    assert load_summary("crossovers", directory=tmp_path)["figure"] == "crossovers"
    with pytest.raises(ValueError, match="unknown summary"):
        load_summary("fig7", directory=tmp_path)


@pytest.mark.parametrize("name", ["identifier-comparison", "forecast-coverage"])
def test_a_jobs_summary_is_checked_against_its_configuration(tmp_path, name):
    """The single-scale jobs' summaries load with their hash check, and one whose recorded
    configuration is another's is refused."""
    assert load_summary(name, directory=COMMITTED)["figure"] == name
    (tmp_path / "paper").mkdir()
    summary = json.loads((COMMITTED / "paper" / f"{name}.json").read_text())
    first = next(iter(summary["config"]))
    summary["config"][first] = "another"  # another run's configuration, under its old hash
    (tmp_path / "paper" / f"{name}.json").write_text(json.dumps(summary))
    with pytest.raises(ResultsMismatchError, match="another configuration"):
        load_summary(name, directory=tmp_path)
