"""msbook.run.compilation_cache: JAX's persistent cache for reproduce runs."""

import os
import subprocess
import sys

from msbook.run.compilation_cache import DEFAULT_DIRECTORY, cache_directory

PROGRAM = """
import jax, jax.numpy as jnp
from msbook.run.compilation_cache import enable_compilation_cache
used = enable_compilation_cache()
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
print(used)
print(float(jax.jit(lambda x: jnp.sin(x) @ jnp.cos(x).T)(jnp.ones((3, 3)))[0, 0]))
"""


def _run(environment):
    env = {**os.environ, **environment}
    result = subprocess.run(
        [sys.executable, "-c", PROGRAM], env=env, capture_output=True, text=True, check=True
    )
    return result.stdout.splitlines()


def test_the_cache_directory_follows_the_environment(monkeypatch):
    monkeypatch.setenv("MSBOOK_JAX_CACHE", "off")
    assert cache_directory() is None
    monkeypatch.setenv("MSBOOK_JAX_CACHE", "/tmp/somewhere")
    assert str(cache_directory()) == "/tmp/somewhere"
    monkeypatch.delenv("MSBOOK_JAX_CACHE")
    assert cache_directory() == DEFAULT_DIRECTORY


def test_a_compiled_program_is_stored_and_reused_with_the_same_result(tmp_path):
    first = _run({"MSBOOK_JAX_CACHE": str(tmp_path)})
    entries = sorted(p.name for p in tmp_path.iterdir())
    assert first[0] == str(tmp_path) and entries, "nothing was written to the cache"
    second = _run({"MSBOOK_JAX_CACHE": str(tmp_path)})
    assert second[1] == first[1]  # same program, same machine: the same number
    assert sorted(p.name for p in tmp_path.iterdir()) == entries  # loaded, not recompiled
    assert _run({"MSBOOK_JAX_CACHE": "off"})[0] == "None"
