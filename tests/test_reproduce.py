"""msbook reproduce: resumable chunks, refusal of foreign results, sharding over devices,
worker processes."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from helpers import forced_host_devices

from msbook.experiments.figure_settings import FIGURE_SETTINGS
from msbook.experiments.montecarlo import loss_curves
from msbook.models.systems import (
    misspecified_controlled_system,
    misspecified_system,
    well_specified_system,
)
from msbook.run import reproduce
from msbook.run.chunk_store import DirectoryBusyError, ResultsMismatchError, lock_directory
from msbook.run.cli import main
from msbook.run.reproduce import execute, make_run
from msbook.theory.asymptotics import reducible_errors
from msbook.theory.control import closed_loop, lqr, population_gains
from msbook.theory.limits import system_limits

SMALL = {"datasets": 6}
FIG1_DATASETS = 50
"""Enough for the Fig. 1 check to have power: standard errors under a fifth of each constant,
so a constant off by a factor 2 lies more than 5 SE from the Monte Carlo."""
CHAPTER_SHAPED = ("fig4", "fig5", "fig6")


def _results(directory: Path, figure: str) -> dict[str, np.ndarray]:
    with np.load(directory / figure / "results.npz") as stored:
        return {name: stored[name] for name in stored.files}


def _assert_same(first: dict, second: dict) -> None:
    """The same arrays to rounding. Another chunk size or device count changes the batch
    shapes, so XLA may vectorise differently and the last bits move; the least-squares and
    Levenberg-Marquardt solves amplify 1e-16 by their conditioning, which stays far below the
    1e-10 allowed here (as in tests/test_montecarlo.py), while a dataset given another key
    changes the arrays by O(1)."""
    assert first.keys() == second.keys()
    for name in first:
        np.testing.assert_allclose(first[name], second[name], rtol=1e-10, err_msg=name)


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
    assert summary["files"] == [
        f"fig2/{name}" for name in ("results.npz", "summary.json", "fig2.png", "fig2.svg")
    ]
    stored = json.loads((out / "fig2" / "summary.json").read_text())
    assert stored["config"]["seed"] == 0 and stored["config"]["n_datasets"] == 6
    assert set(stored["references"]) == {"0.5", "0.75", "0.9"}
    assert stored["versions"]["jax"] and stored["wall_seconds_this_call"] > 0


def test_interrupted_then_resumed_equals_uninterrupted(
    uninterrupted, tmp_path, monkeypatch, savez_dies_halfway
):
    run = make_run("fig2", chunk_size=2, **SMALL)
    assert execute(run, tmp_path, progress=False, max_chunks=1) is None  # "interrupted"
    chunks = sorted((tmp_path / "fig2" / "chunks").glob("*.npz"))
    assert len(chunks) == 1 and not (tmp_path / "fig2" / "results.npz").exists()
    # The process dies while writing the second chunk: half its bytes are on disk.
    monkeypatch.setattr(reproduce.np, "savez", savez_dies_halfway)
    with pytest.raises(KeyboardInterrupt):
        execute(make_run("fig2", chunk_size=2, **SMALL), tmp_path, progress=False)
    monkeypatch.undo()
    # No chunk file is left half-written under the name a resume would read.
    assert sorted((tmp_path / "fig2" / "chunks").glob("*.npz")) == chunks
    summary = execute(
        make_run("fig2", chunk_size=2, **SMALL), tmp_path, progress=False, figures=False
    )
    assert summary["chunks"] == {"total": 3, "computed_this_call": 2}
    _assert_same(_results(tmp_path, "fig2"), _results(uninterrupted[0], "fig2"))


def test_rerun_of_finished_run_computes_nothing(uninterrupted):
    out, _ = uninterrupted
    summary = execute(make_run("fig2", chunk_size=6, **SMALL), out, progress=False, figures=False)
    assert summary["chunks"]["computed_this_call"] == 0


def test_a_run_without_figures_has_the_same_summary_and_no_figure_files(uninterrupted, tmp_path):
    out, summary = uninterrupted
    shutil.copytree(out / "fig2", tmp_path / "fig2", ignore=shutil.ignore_patterns("fig2.*"))
    bare = execute(make_run("fig2", chunk_size=6, **SMALL), tmp_path, progress=False, figures=False)
    assert bare["chunks"]["computed_this_call"] == 0
    assert bare["files"] == ["fig2/results.npz", "fig2/summary.json"]
    assert not list((tmp_path / "fig2").glob("fig2.*"))
    for key in ("references", "monte_carlo", "unconverged_I_fits"):
        assert bare[key] == summary[key], key


def test_foreign_configuration_is_refused(uninterrupted, tmp_path):
    out, _ = uninterrupted
    with pytest.raises(ResultsMismatchError, match="different configuration"):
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
    with pytest.raises(ResultsMismatchError, match="different configuration"):
        execute(run, tmp_path, progress=False)


def test_two_devices_give_the_same_numbers(uninterrupted, tmp_path):
    environment = forced_host_devices(2)
    command = [
        sys.executable,
        "-m",
        "msbook.run.cli",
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


def test_worker_processes_give_the_same_numbers(uninterrupted, tmp_path):
    """Three chunks computed by two spawned worker processes: the same arrays as one
    process computing a single chunk."""
    run = make_run("fig2", chunk_size=2, **SMALL)
    summary = execute(run, tmp_path, progress=False, workers=2, figures=False)
    assert summary["workers"] == 2
    assert summary["chunks"] == {"total": 3, "computed_this_call": 3}
    _assert_same(_results(tmp_path, "fig2"), _results(uninterrupted[0], "fig2"))


def test_default_workers_are_the_available_cores_for_enough_chunks():
    few = reproduce.MIN_CHUNKS_PER_WORKER * 2 - 1
    assert reproduce.default_workers(1) == reproduce.default_workers(few) == 1
    assert reproduce.default_workers(10**6) == reproduce.available_cores()


def test_fig3_needs_no_datasets(tmp_path):
    summary = execute(make_run("fig3"), tmp_path, progress=False)
    references = summary["references"]
    assert len(references["MS"]) == 30
    assert all(ms <= ss + 1e-9 for ms, ss in zip(references["MS"], references["SS"], strict=True))


@pytest.mark.parametrize(
    "argv, message",
    [
        (["reproduce", "fig9"], "FIGURE must be one of"),
        (["reproduce", "fig1", "--scale", "huge"], "--scale"),
        (["reproduce", "fig1", "--datasets", "1"], "--datasets"),
        (["reproduce", "fig1", "--workers", "0"], "--workers"),
    ],
)
def test_bad_input_is_one_line_and_status_2(capsys, argv, message):
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and message in captured.err
    assert captured.err.count("\n") == 1


@pytest.fixture(scope="module")
def tiny_runs(tmp_path_factory):
    """fig1, fig4, fig5 and fig6 at a small scale, each with its summary and stored arrays.

    Figs. 4, 5 and 6 use the chapters' dataset counts (one chunk of 100): their fits then have
    the shapes of the control and nonlinear chapters' Monte Carlo, which `make test` executes
    after this file and which load these compiled programs from its shared cache."""
    out = tmp_path_factory.mktemp("tiny")
    chapter_shaped = {
        figure: FIGURE_SETTINGS[figure].datasets["chapter"] for figure in CHAPTER_SHAPED
    }
    datasets = {"fig1": FIG1_DATASETS, **chapter_shaped}
    return {
        figure: (
            execute(make_run(figure, datasets=n, chunk_size=n), out, progress=False, figures=False),
            _results(out, figure),
        )
        for figure, n in datasets.items()
    }


@pytest.mark.checks("Fig. 1")
def test_fig1_tiny_run_agrees_with_the_closed_forms(tiny_runs):
    """Prop. III.1-III.3 through `reproduce fig1`: the extrapolated N E[excess] of each
    estimator within 5 SE of its closed form (5 SE is p < 1e-4 for t_49), with the power to see
    a constant off by a factor 2."""
    summary, _ = tiny_runs["fig1"]
    assert set(summary["references"]) == {"0.5", "0.75", "0.9"}
    for a, references in summary["references"].items():
        assert references == pytest.approx(reducible_errors(well_specified_system(float(a)), 5))
        assert summary["unconverged_I_fits"][a] == 0
        for name in ("SS", "I", "MS"):
            entry = summary["monte_carlo"][a][name]
            error = abs(entry["N_times_excess_limit"] - references[name])
            assert error < 5 * entry["standard_error"], (a, name)
            assert entry["standard_error"] < references[name] / 5, (a, name)  # power


@pytest.mark.checks("Fig. 4")
def test_fig4_tiny_run_costs_are_above_lqr_and_fall_with_n(tiny_runs):
    """Fig. 4: no output-feedback loop beats the LQR optimum (every stored loop), and the
    mean excess cost at the largest N is below that at the smallest."""
    summary, arrays = tiny_runs["fig4"]
    lqr_cost = summary["references"]["lqr_cost"]
    # plumbing: the summary's reference is control.lqr's (the same path, not evidence)
    assert lqr_cost == pytest.approx(lqr(well_specified_system(0.9))[1], rel=1e-12)
    for name in ("SS", "I", "MS"):
        cost = arrays[f"a=0.9/{name}/cost"]
        finite = np.isfinite(cost)
        assert np.all(cost[finite] >= lqr_cost * (1 - 1e-12))
        assert np.all(finite[:, -1])  # every loop stabilising at N = 3000
        stable = finite.all(axis=1)
        excess = cost[stable] - lqr_cost
        assert excess[:, -1].mean() < excess[:, 0].mean()
        entry = summary["monte_carlo"]["0.9"][name]
        assert entry["stabilising_fraction_at_max_N"] == 1.0
    # the summary counts the I fits that did not converge, from the stored flags
    assert summary["unconverged_I_fits"]["0.9"] == int(
        (~np.asarray(arrays["a=0.9/converged"], bool)).sum()
    )


@pytest.mark.checks("Fig. 5")
def test_fig5_tiny_run_spectral_radii_approach_the_population_loops(tiny_runs):
    """Fig. 5 at a = 0.6 (simple eigenvalues, so rho is smooth in the gain), 100 datasets: how
    the mean closed-loop rho of each fitted controller approaches its population loop's.

    * I: within 5 SE, plus an O(1/N) allowance, at N = 3000.
    * MS: an O(1/N) bias. N (mean rho - rho_MS) is the same at the first N >= 400 and at
      N = 3000 within 5 SE (a slower rate, N^(-1/2), would change it by a factor 2.6).
    * SS: its population gain is zero (C B = 0), but its fitted gain is estimation noise that
      shrinks slowly: the mean rho falls with N, yet at N = 3000 it still lies more than 5 SE
      above rho(A), the population loop's.
    """
    summary, arrays = tiny_runs["fig5"]
    system = misspecified_controlled_system(0.6)
    lengths = np.asarray(summary["config"]["lengths"])
    population = {name: closed_loop(system, K) for name, K in population_gains(system, 20).items()}
    gaps, errors = {}, {}
    for name, loop in population.items():
        reference = summary["references"]["0.6"][name]
        # plumbing: the summary's reference is the same population loop (not evidence)
        assert reference["spectral_radius"] == pytest.approx(float(loop.spectral_radius))
        radius = arrays[f"a=0.6/{name}/spectral_radius"]
        gaps[name] = radius.mean(axis=0) - reference["spectral_radius"]
        errors[name] = radius.std(axis=0, ddof=1) / np.sqrt(radius.shape[0])
    assert abs(gaps["I"][-1]) < 5 * errors["I"][-1] + 1 / lengths[-1]
    first = int(np.argmax(lengths >= 400))
    scaled, scaled_errors = lengths * gaps["MS"], lengths * errors["MS"]
    assert abs(scaled[-1] - scaled[first]) < 5 * np.hypot(scaled_errors[-1], scaled_errors[first])
    assert abs(scaled[-1]) > 5 * scaled_errors[-1]  # a bias, not noise
    assert gaps["SS"][-1] < gaps["SS"][0] - 5 * np.hypot(errors["SS"][-1], errors["SS"][0])
    assert gaps["SS"][-1] > 5 * errors["SS"][-1]


@pytest.mark.checks("Fig. 6")
def test_fig6_tiny_run_losses_respect_the_limits(tiny_runs):
    """Fig. 6: every fitted predictor's exact loss is >= B(MS) (the minimum over all G), every
    rolled-out one (SS, I) >= B(I) (the minimum over the class), and the well-specified
    limits equal the Bayes loss."""
    summary, arrays = tiny_runs["fig6"]
    for setting in ("well-specified", "misspecified"):
        limits = summary["references"][setting]
        assert set(summary["paired_z"][setting]) == {"I - SS", "MS - I", "MS - SS"}
        for name in ("SS", "I", "MS"):
            losses = arrays[f"{setting}/{name}"]
            assert np.all(losses >= np.array(limits["MS"]) * (1 - 1e-12))
            if name != "MS":
                assert np.all(losses >= np.array(limits["I"]) * (1 - 1e-12))
        if setting == "well-specified":
            for name in ("SS", "I", "MS"):
                np.testing.assert_allclose(limits[name], limits["Bayes"], rtol=1e-9, atol=0)
        # the summary counts the I fits that did not converge, from the stored flags
        converged = np.asarray(arrays[f"{setting}/converged"], bool)
        assert summary["unconverged_I_fits"][setting] == int((~converged).sum())


@pytest.mark.checks("Fig. 2")
def test_fig2_losses_respect_the_biases(uninterrupted):
    """Fig. 2 through `reproduce fig2`: every stored loss is >= B(MS) (a minimum over all G),
    SS's and I's are >= B(I) (a minimum over their class), and the references are Section IV's
    biases."""
    out, summary = uninterrupted
    arrays = _results(out, "fig2")
    for a, references in summary["references"].items():
        assert references == pytest.approx(system_limits(misspecified_system(float(a)), 5).losses)
        for name in ("SS", "I", "MS"):
            losses = arrays[f"a={a}/{name}"]
            assert np.all(losses >= references["MS"] * (1 - 1e-12))
            if name != "MS":
                assert np.all(losses >= references["I"] * (1 - 1e-12))


def test_fig2_arrays_are_those_of_the_public_monte_carlo(uninterrupted):
    """For a figure that simulates other datasets than it says (from stationarity instead of
    x_0 = 0, another seed or another key per dataset), which the bias checks above cannot see:
    the stored arrays equal montecarlo.loss_curves with the run's seed, lengths and datasets,
    an independent route through the public API, to rounding (one chunk, the same shapes)."""
    out, summary = uninterrupted
    arrays, config = _results(out, "fig2"), summary["config"]
    for a in config["a"]:
        curves = loss_curves(
            misspecified_system(a),
            config["H"],
            np.asarray(config["lengths"]),
            config["n_datasets"],
            config["seed"],
        )
        for name in ("SS", "I", "MS"):
            np.testing.assert_allclose(
                arrays[f"a={a}/{name}"], curves.values[name], rtol=1e-10, err_msg=(a, name)
            )


@pytest.fixture(scope="module")
def chunked(tmp_path_factory):
    """fig2 with 6 datasets in chunks of 2, uninterrupted (the shapes of the resumed runs)."""
    out = tmp_path_factory.mktemp("chunked")
    execute(make_run("fig2", chunk_size=2, **SMALL), out, progress=False, figures=False)
    return out, _results(out, "fig2")


def _assert_identical(first: dict, second: dict) -> None:
    """The same arrays, bit for bit (the same chunk size: CONTRIBUTING's bitwise promise)."""
    assert first.keys() == second.keys()
    for name in first:
        np.testing.assert_array_equal(first[name], second[name], err_msg=name)


def test_an_unreadable_chunk_is_computed_again_with_a_note(chunked, tmp_path, capsys):
    """A chunk truncated (a disk that filled up, a copy cut short) or overwritten is computed
    again on the rerun, with one note naming it: the same bits as before."""
    shutil.copytree(chunked[0] / "fig2", tmp_path / "fig2")
    chunks = sorted((tmp_path / "fig2" / "chunks").glob("*.npz"))
    truncated, overwritten = chunks[1], chunks[2]
    truncated.write_bytes(truncated.read_bytes()[:-200])
    overwritten.write_bytes(b"\0" * 64)
    capsys.readouterr()
    summary = execute(make_run("fig2", chunk_size=2, **SMALL), tmp_path, progress=False)
    notes = capsys.readouterr().err.splitlines()
    assert summary["chunks"] == {"total": 3, "computed_this_call": 2}
    assert [note.split(" is unreadable")[0] for note in notes] == [
        f"msbook: note: {truncated}",
        f"msbook: note: {overwritten}",
    ]
    assert all(note.endswith("computing it again") for note in notes)
    _assert_identical(_results(tmp_path, "fig2"), chunked[1])


def _path_cases(tmp_path):
    """(argv after 'reproduce fig2', the path the message names) for each bad --out."""
    a_file = tmp_path / "a-file"
    a_file.write_text("")
    dangling = tmp_path / "dangling"
    dangling.symlink_to(tmp_path / "nowhere")
    corrupt = tmp_path / "corrupt"
    (corrupt / "fig2").mkdir(parents=True)
    (corrupt / "fig2" / "config.json").write_text('{"config_hash": "12')  # cut short
    summary_is_a_directory = tmp_path / "blocked"
    (summary_is_a_directory / "fig2" / ".lock").mkdir(parents=True)
    return {
        "--out a file": (a_file, str(a_file)),
        "--out under a file": (a_file / "results", str(a_file)),
        "a dangling link": (dangling / "results", str(tmp_path / "dangling")),
        "a corrupt config.json": (corrupt, str(corrupt / "fig2" / "config.json")),
        "an unwritable file": (summary_is_a_directory, str(summary_is_a_directory / "fig2")),
    }


@pytest.mark.parametrize(
    "case",
    [
        "--out a file",
        "--out under a file",
        "a dangling link",
        "a corrupt config.json",
        "an unwritable file",
    ],
)
def test_a_bad_results_path_is_one_line_naming_it(capsys, tmp_path, case):
    out, named = _path_cases(tmp_path)[case]
    argv = ["reproduce", "fig2", "--datasets", "6", "--out", str(out), "--no-progress"]
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err.count("\n") == 1
    assert captured.err.startswith("msbook: error: ") and named in captured.err
    assert "--out" in captured.err or "remove it" in captured.err


def test_a_second_run_into_the_same_directory_is_refused(capsys, tmp_path):
    """While a run holds DIR/FIGURE's lock (here this process, as the first run), another
    reproduce into it is refused in one line naming the holder, and computes nothing."""
    (tmp_path / "fig2").mkdir()
    argv = ["reproduce", "fig2", "--datasets", "6", "--out", str(tmp_path), "--no-progress"]
    with lock_directory(tmp_path / "fig2"):
        assert main(argv) == 2
    captured = capsys.readouterr()
    assert captured.err == (
        f"msbook: error: another msbook reproduce is writing {tmp_path / 'fig2'} "
        f"(pid {os.getpid()}); wait for it to finish or choose another --out\n"
    )
    assert not (tmp_path / "fig2" / "config.json").exists()


INTERRUPTED = "msbook: interrupted; rerun the same command to resume\n"


def _processes() -> dict[int, tuple[int, str]]:
    """Each live process's parent pid and command line (Linux /proc; zombies left out)."""
    found = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            state, parent = stat.read_text().rsplit(")", 1)[1].split()[:2]
            command = (stat.parent / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        if state != "Z":
            found[int(stat.parent.name)] = (int(parent), command)
    return found


def _interrupt(command, environment, ready):
    """Start ``command`` in a process group of its own, send the group SIGINT (as Ctrl-C in a
    terminal does) once ``ready(process)``, and check that it ends in one line with status
    130, leaving no process behind."""
    # A child inherits an ignored SIGINT (a shell's background job): not so this one.
    ignored = signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    if ignored:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        process = subprocess.Popen(
            command,
            env=environment,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=True,
        )
    finally:
        if ignored:
            signal.signal(signal.SIGINT, signal.SIG_IGN)
    deadline = time.monotonic() + 120
    while not ready(process) and process.poll() is None:
        assert time.monotonic() < deadline, "not ready in 120 s"
        time.sleep(0.01)
    assert process.poll() is None, process.communicate()
    children = {pid: c for pid, (parent, c) in _processes().items() if parent == process.pid}
    os.killpg(process.pid, signal.SIGINT)
    out, err = process.communicate(timeout=60)
    assert (process.returncode, out, err) == (130, "", INTERRUPTED)
    workers = {pid for pid, command in children.items() if "spawn_main" in command}
    assert not workers & set(_processes()), "the run left before stopping its workers"
    deadline = time.monotonic() + 10  # multiprocessing's resource tracker follows its parent
    while set(children) & set(_processes()):
        assert time.monotonic() < deadline, "a child process outlived the interrupted run"
        time.sleep(0.05)


def test_ctrl_c_ends_in_one_line_with_status_130_and_the_run_resumes(chunked, tmp_path):
    """Ctrl-C (SIGINT to the process group) of `msbook reproduce`: while its worker processes
    start (--workers 2), and once a chunk is stored, in this process (--workers 1); each time
    one line, status 130, no worker left and the lock free. The rerun computes the missing
    chunks only: the bits of an uninterrupted run (the same chunk size)."""
    out = tmp_path / "out"
    cache = os.environ.get("JAX_COMPILATION_CACHE_DIR") or str(tmp_path / "jax-cache")
    environment = {**os.environ, "MSBOOK_JAX_CACHE": cache}
    command = [sys.executable, "-m", "msbook.run.cli", "reproduce", "fig2", "--datasets", "6"]
    command += ["--chunk-size", "2", "--out", str(out), "--no-progress"]
    chunks = out / "fig2" / "chunks"

    def chunk_stored(process):
        if not list(chunks.glob("*.npz")):
            return False
        with pytest.raises(DirectoryBusyError, match=f"pid {process.pid}"):  # it is running
            with lock_directory(out / "fig2"):
                pass
        return True

    def workers_started(process):
        commands = [command for parent, command in _processes().values() if parent == process.pid]
        return sum("spawn_main" in command for command in commands) >= 2

    _interrupt([*command, "--workers", "2"], environment, workers_started)
    assert not list(chunks.glob("*.npz"))
    _interrupt([*command, "--workers", "1"], environment, chunk_stored)
    stored = len(list(chunks.glob("*.npz")))  # compiled, the other two take milliseconds
    assert 1 <= stored <= 3
    with lock_directory(out / "fig2"):  # released by the interrupted runs
        pass
    summary = execute(make_run("fig2", chunk_size=2, **SMALL), out, progress=False, figures=False)
    assert summary["chunks"] == {"total": 3, "computed_this_call": 3 - stored}
    _assert_identical(_results(out, "fig2"), chunked[1])


def test_an_interrupt_that_a_library_swallows_still_stops_the_run(chunked, tmp_path, monkeypatch):
    """A SIGINT whose KeyboardInterrupt a library catches (JAX has bare ``except:`` clauses on
    its tracing path, e.g. jax/_src/core.py's dimension checks) is remembered: the run stops
    after the chunk in progress, which stays stored, and raises KeyboardInterrupt."""
    real_compute_chunk = reproduce.compute_chunk

    def compute_then_swallow_an_interrupt(*args):
        seconds = real_compute_chunk(*args)
        try:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(1)  # the handler runs here
        except KeyboardInterrupt:
            pass
        return seconds

    monkeypatch.setattr(reproduce, "compute_chunk", compute_then_swallow_an_interrupt)
    # Python's own handler, as in a terminal (a background job of a shell ignores SIGINT)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            execute(make_run("fig2", chunk_size=2, **SMALL), tmp_path, progress=False, workers=1)
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # restored
    finally:
        signal.signal(signal.SIGINT, previous)
    assert len(list((tmp_path / "fig2" / "chunks").glob("*.npz"))) == 1


def test_an_interrupt_remembered_by_an_earlier_run_does_not_stop_the_next():
    """A SIGINT remembered in one run is not the next run's, even where SIGINT is ignored
    (a shell's background job): the next run starts with no interruption to raise."""
    reproduce._interrupted.set()  # as left by an interrupted run
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with reproduce._remembering_interrupts():
            reproduce._raise_if_interrupted()
    except KeyboardInterrupt:  # fail this test, not the whole session
        pytest.fail("the interruption of an earlier run stopped this one")
    finally:
        signal.signal(signal.SIGINT, previous)


def test_the_identifier_comparison_is_a_job_with_its_hash_and_resumes(
    capsys, tmp_path, monkeypatch
):
    """``reproduce identifier-comparison``: one stored part per case, stamped with the
    configuration hash; a rerun computes no case again; dataset options are refused."""
    from msbook.experiments import identifier_comparison
    from msbook.run.chunk_store import config_hash

    computed = []

    def stand_in(index, seed, replicates=identifier_comparison.REPLICATES, progress=False):
        computed.append(index)
        a, length = identifier_comparison.CASES[index]
        return {"a": a, "T": length, "seconds": 1.5}

    monkeypatch.setattr(identifier_comparison, "compare_case", stand_in)
    name = identifier_comparison.FIGURE
    assert main(["reproduce", name, "--out", str(tmp_path), "--seed", "4"]) == 0
    summary = json.loads((tmp_path / name / "summary.json").read_text())
    assert summary["config_hash"] == config_hash(identifier_comparison.config(4))
    assert summary["config"]["seed"] == 4 and summary["schema"] == identifier_comparison.SCHEMA
    assert [case["a"] for case in summary["cases"]] == [a for a, _ in identifier_comparison.CASES]
    assert summary["compute_seconds_all_cases"] == 1.5 * len(identifier_comparison.CASES)
    assert main(["reproduce", name, "--out", str(tmp_path), "--seed", "4"]) == 0
    assert computed == list(range(len(identifier_comparison.CASES)))
    assert main(["reproduce", name, "--out", str(tmp_path), "--datasets", "5"]) == 2
    assert "one scale" in capsys.readouterr().err
