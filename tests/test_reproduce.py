"""msbook reproduce: resumable chunks, refusal of foreign results, sharding over devices."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from msbook.cli import main
from msbook.reproduce import ReproduceError, execute, make_run, paper_lengths

SMALL = {"datasets": 6}


def _results(directory: Path, figure: str) -> dict[str, np.ndarray]:
    with np.load(directory / figure / "results.npz") as stored:
        return {name: stored[name] for name in stored.files}


def _assert_same(first: dict, second: dict) -> None:
    assert first.keys() == second.keys()
    for name in first:
        np.testing.assert_allclose(first[name], second[name], rtol=1e-12, err_msg=name)


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    """fig2 with 6 datasets in a single chunk, on one device."""
    out = tmp_path_factory.mktemp("whole")
    summary = execute(make_run("fig2", chunk_size=6, **SMALL), out, progress=False)
    return out, summary


def test_outputs_written(uninterrupted):
    out, summary = uninterrupted
    for name in ("results.npz", "summary.json", "fig2.png", "fig2.svg", "config.json"):
        assert (out / "fig2" / name).stat().st_size > 0
    stored = json.loads((out / "fig2" / "summary.json").read_text())
    assert stored["config"]["seed"] == 0 and stored["config"]["n_datasets"] == 6
    assert set(stored["references"]) == {"0.5", "0.75", "0.9"}
    assert stored["versions"]["jax"] and stored["wall_seconds_this_call"] > 0


def test_interrupted_then_resumed_equals_uninterrupted(uninterrupted, tmp_path):
    run = make_run("fig2", chunk_size=2, **SMALL)
    assert execute(run, tmp_path, progress=False, max_chunks=1) is None  # "interrupted"
    chunks = sorted((tmp_path / "fig2" / "chunks").glob("*.npz"))
    assert len(chunks) == 1 and not (tmp_path / "fig2" / "results.npz").exists()
    # A chunk half-written when the process died is ignored and recomputed.
    (chunks[0].parent / "datasets_000002_000004.npz.partial").write_bytes(b"truncated")
    summary = execute(make_run("fig2", chunk_size=2, **SMALL), tmp_path, progress=False)
    assert summary["chunks"] == {"total": 3, "computed_this_call": 2}
    _assert_same(_results(tmp_path, "fig2"), _results(uninterrupted[0], "fig2"))


def test_rerun_of_finished_run_computes_nothing(uninterrupted):
    out, _ = uninterrupted
    summary = execute(make_run("fig2", chunk_size=6, **SMALL), out, progress=False)
    assert summary["chunks"]["computed_this_call"] == 0


def test_foreign_configuration_is_refused(uninterrupted, tmp_path):
    out, _ = uninterrupted
    with pytest.raises(ReproduceError, match="different configuration"):
        execute(make_run("fig2", seed=1, chunk_size=6, **SMALL), out, progress=False)
    # A chunk copied in from another configuration is detected by its own hash.
    run = make_run("fig2", seed=3, chunk_size=6, **SMALL)
    target = tmp_path / "fig2" / "chunks"
    target.mkdir(parents=True)
    (tmp_path / "fig2" / "config.json").write_text(
        json.dumps({"config_hash": run.config_hash, "config": run.config})
    )
    foreign = out / "fig2" / "chunks" / "datasets_000000_000006.npz"
    (target / foreign.name).write_bytes(foreign.read_bytes())
    with pytest.raises(ReproduceError, match="different configuration"):
        execute(run, tmp_path, progress=False)


def test_two_devices_give_the_same_numbers(uninterrupted, tmp_path):
    # Two host devices; JAX_PLATFORMS pins the subprocess to the CPU, so that a GPU jaxlib
    # (whose device count is the GPUs') does not change what is counted.
    environment = {
        **os.environ,
        "XLA_FLAGS": "--xla_force_host_platform_device_count=2",
        "JAX_PLATFORMS": "cpu",
    }
    command = [
        sys.executable,
        "-m",
        "msbook.cli",
        "reproduce",
        "fig2",
        "--datasets",
        "6",
        "--chunk-size",
        "3",
        "--out",
        str(tmp_path),
        "--no-progress",
    ]
    finished = subprocess.run(command, env=environment, capture_output=True, text=True)
    assert finished.returncode == 0, finished.stderr
    assert json.loads(finished.stdout)["fig2"]["devices"]["count"] == 2
    _assert_same(_results(tmp_path, "fig2"), _results(uninterrupted[0], "fig2"))


def test_fig3_needs_no_datasets(tmp_path):
    summary = execute(make_run("fig3"), tmp_path, progress=False)
    references = summary["references"]
    assert len(references["MS"]) == 30
    assert all(ms <= ss + 1e-9 for ms, ss in zip(references["MS"], references["SS"], strict=True))


def test_paper_grid():
    grid = paper_lengths(20, every_integer=False)
    assert grid.size >= 200 and grid.max() == 3000 and np.all(np.diff(grid) > 0)
    assert paper_lengths(60, every_integer=True).size == 3000 - 60 + 1


@pytest.mark.parametrize(
    "argv, message",
    [
        (["reproduce", "fig9"], "FIGURE must be one of"),
        (["reproduce", "fig1", "--scale", "huge"], "--scale"),
        (["reproduce", "fig1", "--datasets", "1"], "--datasets"),
    ],
)
def test_bad_input_is_one_line_and_status_2(capsys, argv, message):
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and message in captured.err
    assert captured.err.count("\n") == 1
