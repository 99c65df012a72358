import jax
import jax.numpy as jnp
import numpy as np
import pytest

from msbook.fit import estimators
from msbook.models import compile_options, grams, simulation
from msbook.models.compile_options import (
    LEVEL_VARIABLE,
    STREAMING_PROGRAMS,
    streaming_compiler_options,
    streaming_jit,
)
from msbook.theory import koopman


@pytest.mark.parametrize("setting", ["", "  "])
def test_no_setting_leaves_xla_its_own_options(monkeypatch, setting):
    monkeypatch.delenv(LEVEL_VARIABLE, raising=False)
    assert streaming_compiler_options() is None
    monkeypatch.setenv(LEVEL_VARIABLE, setting)
    assert streaming_compiler_options() is None


@pytest.mark.parametrize("level", [0, 1, 2, 3])
def test_a_level_becomes_the_backend_optimisation_level(monkeypatch, level):
    monkeypatch.setenv(LEVEL_VARIABLE, str(level))
    assert streaming_compiler_options() == {"xla_backend_optimization_level": level}
    assert streaming_compiler_options(f" {level}\n") == {"xla_backend_optimization_level": level}


@pytest.mark.parametrize("setting", ["4", "-1", "1.5", "fast", "O1"])
def test_other_settings_are_refused(setting):
    with pytest.raises(ValueError, match=rf"{LEVEL_VARIABLE} must be an integer from 0 to 3"):
        streaming_compiler_options(setting)


def test_a_streaming_program_is_jitted_with_the_options_at_its_first_call(monkeypatch):
    calls = []
    real_jit = jax.jit

    def recording_jit(function, **options):
        calls.append(options)
        return real_jit(function, **options)

    monkeypatch.setattr(compile_options.jax, "jit", recording_jit)
    monkeypatch.setattr(compile_options, "STREAMING_PROGRAMS", {})

    def scaled_sum(x, factor):
        return factor * jnp.sum(x)

    monkeypatch.setenv(LEVEL_VARIABLE, "fast")
    program = streaming_jit(static_argnames="factor")(scaled_sum)
    assert calls == [] and program.__name__ == "scaled_sum"
    assert compile_options.STREAMING_PROGRAMS == {f"{__name__}.{scaled_sum.__qualname__}": program}
    with pytest.raises(ValueError, match=LEVEL_VARIABLE):
        program(np.arange(4.0), 3)
    monkeypatch.setenv(LEVEL_VARIABLE, "2")
    assert float(program(np.arange(4.0), 3)) == 18.0
    assert float(program(np.arange(5.0), factor=2)) == 20.0
    assert calls == [
        {"static_argnames": "factor", "compiler_options": {"xla_backend_optimization_level": 2}}
    ]
    program.clear_cache()
    assert program.jitted() is program.jitted()


def test_the_programs_that_stream_over_the_data_are_streaming_programs():
    """The simulations (linear and Koopman), the Gram sums and the I fits at scale, and
    nothing else."""
    expected = {
        "msbook.fit.estimators._padded_fit": estimators._intermediate_model_padded_at_scale,
        "msbook.fit.estimators._unpadded_fit": estimators._intermediate_model_at_scale,
        "msbook.models.simulation._simulate_batch": simulation._simulate_batch,
        "msbook.models.grams._prefix_gram": grams._prefix_gram,
        "msbook.models.grams.lagged_grams": grams.lagged_grams,
        "msbook.theory.koopman._simulate_batch": koopman._simulate_batch,
    }
    assert STREAMING_PROGRAMS == expected
