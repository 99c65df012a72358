import json

import numpy as np
import pytest

from msbook.models.systems import (
    LinearSystem,
    example_system,
    load_system,
    misspecified_system,
    system_from_dict,
    well_specified_system,
)


def make(**overrides):
    matrices = dict(
        A=np.array([[0.5, 1.0], [0.0, 0.75]]),
        B=np.array([[0.0], [1.0]]),
        Bw=np.eye(2),
        C=np.eye(2),
        Dv=np.zeros((2, 2)),
    )
    matrices.update(overrides)
    return LinearSystem(**matrices)


@pytest.mark.parametrize(
    ("overrides", "name"),
    [
        ({"A": np.array([[1.1, 0.0], [0.0, 0.5]])}, "A"),
        ({"A": np.array([[0.5, 1.0, 0.0], [0.0, 0.75, 0.0]])}, "A"),
        ({"A": [[0.5, np.nan], [0.0, 0.5]]}, "A"),
        ({"A": "not a matrix"}, "A"),
        ({"B": np.ones((3, 1))}, "B"),
        ({"Bw": np.ones((3, 2))}, "Bw"),
        ({"C": np.ones((1, 3))}, "C"),
        ({"Dv": np.zeros((3, 3))}, "Dv"),
        ({"C": np.array([[0.0, 1.0]]), "Dv": np.ones((1, 1))}, "C"),
        ({"B": np.zeros((2, 1)), "Bw": np.array([[1.0], [0.0]])}, "B, Bw"),
    ],
)
def test_invalid_systems_name_the_argument(overrides, name):
    with pytest.raises(ValueError, match=rf"^{name}\b"):
        make(**overrides)


def test_unstable_message_reports_rho():
    with pytest.raises(ValueError, match=r"rho\(A\) = 1"):
        make(A=np.array([[1.0, 0.0], [0.0, 0.2]]))


def test_paper_systems():
    well = well_specified_system(0.9)
    assert (
        well.is_well_specified
        and well.input_dim == 1
        and well.spectral_radius == pytest.approx(0.9, abs=1e-12)
    )
    miss = misspecified_system(0.5)
    assert not miss.is_well_specified and miss.input_dim == 0 and miss.output_dim == 1
    example = example_system()
    assert np.allclose(example.A, [[0.9, 1.0], [0.0, 0.9]]) and not example.is_well_specified


def test_matrices_are_read_only():
    system = well_specified_system(0.5)
    with pytest.raises(ValueError):
        system.A[0, 0] = 2.0


def test_json_round_trip_and_defaults(tmp_path):
    path = tmp_path / "system.json"
    path.write_text(json.dumps(well_specified_system(0.5).to_dict()))
    assert np.array_equal(load_system(path).A, well_specified_system(0.5).A)
    autonomous = system_from_dict({"A": [[0.5, 1.0], [0.0, 0.5]], "B": []})
    assert autonomous.input_dim == 0 and autonomous.is_well_specified


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("{not json", "not valid JSON"),
        ('{"B": [[1]]}', "A: missing"),
        ('{"A": [[0.5]], "K": 1}', "unknown keys"),
    ],
)
def test_bad_files(tmp_path, text, message):
    path = tmp_path / "system.json"
    path.write_text(text)
    with pytest.raises(ValueError, match=message):
        load_system(path)
    with pytest.raises(ValueError, match="cannot be read"):
        load_system(tmp_path / "missing.json")


@pytest.mark.parametrize("horizon", [1, 20, np.int64(5)])
def test_check_horizon_accepts_integers(horizon):
    from msbook.models.systems import check_horizon

    assert check_horizon(horizon) == int(horizon) and type(check_horizon(horizon)) is int


@pytest.mark.parametrize("horizon", [0, -1, True, 2.0, 2.5, "3", None, np.bool_(True)])
def test_check_horizon_rejects_everything_else(horizon):
    from msbook.models.systems import check_horizon

    with pytest.raises(ValueError, match="H must be an integer >= 1"):
        check_horizon(horizon)
