"""The seed shift of the robustness run: identity by default, a fixed stride per shift."""

import jax
import numpy as np
import pytest

from msbook.models import seeds


def test_without_the_variable_every_seed_is_itself(monkeypatch):
    monkeypatch.delenv(seeds.SEED_SHIFT_VARIABLE, raising=False)
    assert seeds.seed_shift() == 0
    assert seeds.shifted_seed(7) == 7
    assert jax.random.key_data(seeds.random_key(7)).tolist() == (
        jax.random.key_data(jax.random.key(7)).tolist()
    )
    assert seeds.random_generator(3).integers(10**9) == np.random.default_rng(3).integers(10**9)


def test_a_shift_moves_every_seed_by_its_stride(monkeypatch):
    monkeypatch.setenv(seeds.SEED_SHIFT_VARIABLE, "2")
    assert seeds.shifted_seed(7) == 7 + 2 * seeds.SEED_SHIFT_STRIDE
    shifted = jax.random.key(7 + 2 * seeds.SEED_SHIFT_STRIDE)
    assert jax.random.key_data(seeds.random_key(7)).tolist() == (
        jax.random.key_data(shifted).tolist()
    )
    draw = seeds.random_generator(3).integers(10**9)
    assert draw == np.random.default_rng(3 + 2 * seeds.SEED_SHIFT_STRIDE).integers(10**9)


@pytest.mark.parametrize("text", ["one", "-1", "1.5"])
def test_a_shift_that_is_not_a_non_negative_integer_is_refused(monkeypatch, text):
    monkeypatch.setenv(seeds.SEED_SHIFT_VARIABLE, text)
    with pytest.raises(ValueError, match=seeds.SEED_SHIFT_VARIABLE):
        seeds.shifted_seed(0)
