import jax
import jax.numpy as jnp
import numpy as np
import pytest

from msbook.fit import estimators
from msbook.models import compile_options, grams, koopman, simulation
from msbook.models.compile_options import (
    AT_SCALE_BYTES,
    LEVEL_VARIABLE,
    STREAMING_PROGRAMS,
    streaming_compiler_options,
    streaming_jit,
)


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


def test_calls_at_scale_compile_with_the_options_at_their_first_call(monkeypatch):
    calls = []
    real_jit = jax.jit

    def recording_jit(function, **options):
        calls.append(options)
        return real_jit(function, **options)

    monkeypatch.setattr(compile_options.jax, "jit", recording_jit)
    monkeypatch.setattr(compile_options, "STREAMING_PROGRAMS", {})

    def scaled_sum(x, factor):
        return factor * jnp.sum(x)

    def data_bytes(x, factor):
        return 8 * x.size

    monkeypatch.setenv(LEVEL_VARIABLE, "fast")
    program = streaming_jit(data_bytes, static_argnames="factor")(scaled_sum)
    assert calls == [{"static_argnames": "factor"}] and program.__name__ == "scaled_sum"
    assert compile_options.STREAMING_PROGRAMS == {f"{__name__}.{scaled_sum.__qualname__}": program}
    small = np.arange(4.0)
    at_scale = np.ones(int(AT_SCALE_BYTES // 8))
    assert float(program(small, 3)) == 18.0  # below scale: the options are not read
    with pytest.raises(ValueError, match=LEVEL_VARIABLE):
        program(at_scale, 3)
    monkeypatch.setenv(LEVEL_VARIABLE, "2")
    assert float(program(at_scale, factor=2)) == 2 * at_scale.size
    assert calls == [
        {"static_argnames": "factor"},
        {"static_argnames": "factor", "compiler_options": {"xla_backend_optimization_level": 2}},
    ]
    assert program.program_for(at_scale[1:], 1) is program.program_for(small, 1)
    assert program.program_for(at_scale, 1) is program.at_scale()
    assert program.at_scale() is not program.program_for(small, 1)
    program.clear_cache()


def test_without_a_setting_both_scales_share_one_program(monkeypatch):
    monkeypatch.delenv(LEVEL_VARIABLE, raising=False)
    monkeypatch.setattr(compile_options, "STREAMING_PROGRAMS", {})
    program = streaming_jit(lambda x: 8 * x.size)(jnp.sum)
    assert program.program_for(np.ones(int(AT_SCALE_BYTES))) is program.program_for(np.ones(1))


def test_the_programs_that_stream_over_the_data_are_streaming_programs():
    """The simulations (linear and Koopman), the Gram sums and the I fits, and nothing
    else."""
    expected = {
        "msbook.fit.estimators._intermediate_model": estimators._intermediate_model,
        "msbook.fit.estimators._intermediate_model_padded": estimators._intermediate_model_padded,
        "msbook.models.simulation._simulate_batch": simulation._simulate_batch,
        "msbook.models.grams._prefix_gram": grams._prefix_gram,
        "msbook.models.grams.lagged_grams": grams.lagged_grams,
        "msbook.models.koopman._simulate_batch": koopman._simulate_batch,
    }
    assert STREAMING_PROGRAMS == expected


@pytest.mark.parametrize(
    "program, arguments, expected",
    [
        (  # x_t (2), u_t (1), y_t (2) of 10 datasets, t = 0..300
            simulation._simulate_batch,
            (np.eye(2), np.ones((2, 1)), None, np.eye(2), None, None, np.ones(10), 300),
            8 * 10 * 301 * 5,
        ),
        (  # states (2) and outputs (4) of 100 datasets over burn-in and N
            koopman._simulate_batch,
            (None, np.ones((4, 4)), np.ones(100), 300, 50),
            8 * 100 * 350 * 6,
        ),
        (  # x = (y, u) of dimension 3, lags 0..5, 200 datasets of T = 1000
            grams.lagged_grams,
            (np.ones((200, 1000, 2)), np.ones((200, 1000, 1)), 5, None),
            8 * 200 * 6 * 1000 * 9,
        ),
        (grams._prefix_gram, (np.ones((10, 50, 3)), (10,), 16), 8 * 10 * 50 * 9),
    ],
)
def test_the_data_of_a_simulation_and_of_the_gram_sums(program, arguments, expected):
    assert program.data_bytes(*arguments) == expected
