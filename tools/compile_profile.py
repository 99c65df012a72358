"""Count XLA compilations and their seconds, per test or per chapter cell.

JAX reports every backend compilation (a persistent-cache hit included) through
``jax.monitoring`` as the event ``/jax/core/compile/backend_compile_duration``, and every hit of
the persistent cache as ``/jax/compilation_cache/cache_hits``; tracing to a jaxpr and lowering
to MLIR (which the persistent cache does not store) are the events ``jaxpr_trace_duration`` and
``jaxpr_to_mlir_module_duration``. `CompileRecorder` listens to all four.

As a pytest plugin (``PYTHONPATH=tools pytest -p compile_profile ...``) it writes, per worker,
``$MSBOOK_COMPILE_PROFILE`` (default ``_build/compile-profile``)/``tests-<worker>.json``: for every
test, its compilations, their seconds and the cache hits. ``tools/profile_chapters.py`` uses
the same recorder inside each chapter's kernel.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import jax

COMPILE_EVENT = "/jax/core/compile/backend_compile_duration"
TRACE_EVENT = "/jax/core/compile/jaxpr_trace_duration"
LOWER_EVENT = "/jax/core/compile/jaxpr_to_mlir_module_duration"
CACHE_HIT_EVENT = "/jax/compilation_cache/cache_hits"


class CompileRecorder:
    """Accumulates (end time, seconds) of every compilation and the persistent-cache hits."""

    def __init__(self) -> None:
        self.compilations: list[tuple[float, float]] = []
        self.names: list[str] = []
        self.cache_hits: list[float] = []
        self.traces: list[tuple[float, float]] = []
        self.lowerings: list[tuple[float, float]] = []
        jax.monitoring.register_event_duration_secs_listener(self._on_duration)
        jax.monitoring.register_event_listener(self._on_event)

    def _on_duration(self, event: str, duration: float, fun_name: str = "", **_: object) -> None:
        if event == COMPILE_EVENT:
            self.compilations.append((time.time(), duration))
            self.names.append(fun_name)
        elif event == TRACE_EVENT:
            self.traces.append((time.time(), duration))
        elif event == LOWER_EVENT:
            self.lowerings.append((time.time(), duration))

    def _on_event(self, event: str, **_: object) -> None:
        if event == CACHE_HIT_EVENT:
            self.cache_hits.append(time.time())

    def between(self, start: float, end: float) -> dict[str, float]:
        """Compilations, their seconds and cache hits that ended in [start, end]."""
        inside = [
            (seconds, name)
            for (at, seconds), name in zip(self.compilations, self.names, strict=True)
            if start <= at <= end
        ]
        hits = sum(start <= at <= end for at in self.cache_hits)
        programs: dict[str, list[float]] = {}
        for seconds, name in inside:
            programs.setdefault(name, [0, 0.0])
            programs[name][0] += 1
            programs[name][1] += seconds
        return {
            "compilations": len(inside),
            "compile_seconds": sum(seconds for seconds, _ in inside),
            "traces": sum(start <= at <= end for at, _ in self.traces),
            "trace_seconds": _covered_seconds(self.traces, start, end),
            "lower_seconds": _covered_seconds(self.lowerings, start, end),
            "cache_hits": hits,
            "programs": programs,
        }


def _covered_seconds(spans: list[tuple[float, float]], start: float, end: float) -> float:
    """Seconds covered by the (end time, seconds) spans that ended in [start, end].

    A trace nested in another (a jitted function called inside a traced one) counts once.
    """
    intervals = sorted((at - seconds, at) for at, seconds in spans if start <= at <= end)
    covered, reach = 0.0, -float("inf")
    for begin, finish in intervals:
        if finish > reach:
            covered += finish - max(begin, reach)
            reach = finish
    return covered


_recorder: CompileRecorder | None = None
_per_test: dict[str, dict[str, float]] = {}


def pytest_configure(config) -> None:  # noqa: D103
    global _recorder
    _recorder = CompileRecorder()


def pytest_runtest_protocol(item, nextitem):  # noqa: D103
    item._compile_profile_start = time.time()


def pytest_runtest_teardown(item, nextitem):  # noqa: D103
    start = getattr(item, "_compile_profile_start", None)
    if _recorder is not None and start is not None:
        entry = _recorder.between(start, time.time())
        entry["seconds"] = time.time() - start
        _per_test[item.nodeid] = entry


def pytest_unconfigure(config) -> None:  # noqa: D103
    directory = Path(os.environ.get("MSBOOK_COMPILE_PROFILE", "_build/compile-profile"))
    directory.mkdir(parents=True, exist_ok=True)
    worker = os.environ.get("PYTEST_XDIST_WORKER", "main")
    (directory / f"tests-{worker}.json").write_text(json.dumps(_per_test, indent=1))
