"""Modal parameters and the normal over them: the profile's ``model.parameters``."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from scipy.stats import chi2

from rfl_plant_sim.plant.batch import BatchPlant
from rfl_plant_sim.plant.model import discretize
from rfl_plant_sim.plant.parametric import (
    ModalNormal,
    ModalParameters,
    modal_model,
    parameter_names,
)
from rfl_plant_sim.plant.profile import ProfileError, load_profile, save_profile

STRUCTURE = ("real", "pair", "real")
MEAN = (-0.0744, -7.86, 22.5, -34.1, 1.52, 1.34, 0.60, -3.04, 0.001, -2.73, 0.89, 2.51)
DT = 0.002


def covariance(seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    L = rng.standard_normal((12, 12)) * (np.abs(MEAN) + 0.1) * 1e-3
    return L @ L.T


def normal(confidence: float = 0.99) -> ModalNormal:
    cov = covariance()
    return ModalNormal(ModalParameters(STRUCTURE, MEAN, DT, "euler"),
                       tuple(map(tuple, cov)), confidence)


@pytest.mark.parametrize("method", ["euler", "zoh"])
def test_modal_model_has_the_poles_and_the_normalised_discrete_input(method) -> None:
    m = modal_model(STRUCTURE, np.array(MEAN), DT, method)
    expected = [-0.0744, -7.86 + 22.5j, -7.86 - 22.5j, -34.1]
    np.testing.assert_allclose(np.sort_complex(m.poles()), np.sort_complex(expected), atol=1e-9)
    _, Bd = discretize(m.A, m.B, DT, method)
    np.testing.assert_allclose(Bd[:, 0], [DT, DT, 0.0, DT], atol=1e-15)
    np.testing.assert_array_equal(m.C, np.array(MEAN[4:]).reshape(2, 4))


def test_draws_stay_in_the_ellipsoid_and_match_the_truncated_covariance() -> None:
    dist = normal()
    rng = np.random.default_rng(3)
    X = np.array([dist.draw(rng).values for _ in range(6000)])
    S = dist.matrix
    d = S.shape[0]
    q = chi2.ppf(0.99, d)
    dev = X - np.array(MEAN)
    m2 = np.einsum("ij,jk,ik->i", dev, np.linalg.inv(S), dev)
    assert np.all(m2 <= q * (1 + 1e-9))
    # a normal kept inside its chi2_d(c) ellipsoid has covariance S F_{d+2}(q) / F_d(q)
    shrink = chi2.cdf(q, d + 2) / chi2.cdf(q, d)
    ratio = np.std(X, axis=0, ddof=1) / np.sqrt(np.diag(S) * shrink)
    np.testing.assert_allclose(ratio, 1.0, atol=0.05)
    corr_emp = np.corrcoef(X.T)
    sd = np.sqrt(np.diag(S))
    np.testing.assert_allclose(corr_emp, S / np.outer(sd, sd), atol=0.05)


def test_corners_are_the_ends_of_the_principal_axes() -> None:
    dist = normal()
    corners = dist.corners()
    assert len(corners) == 24
    inv = np.linalg.inv(dist.matrix)
    for c in corners:
        dev = np.array(c.values) - np.array(MEAN)
        assert dev @ inv @ dev == pytest.approx(dist.radius**2, rel=1e-4)
    assert dist.radius == pytest.approx(np.sqrt(chi2.ppf(0.99, 12)))


def profile_file(tmp_path, parameters, **model) -> str:
    path = tmp_path / "p.yaml"
    path.write_text(yaml.safe_dump({"name": "p", "model": {"parameters": parameters, **model}}))
    return str(path)


def test_a_profile_with_a_normal_round_trips_draws_and_builds_plants(tmp_path) -> None:
    from rfl_plant_sim.plant.profile import ModelSection, PlantProfile

    prof = PlantProfile("rig", model=ModelSection(parameters=normal(), input_gain_scale=1.1))
    path = save_profile(prof, tmp_path / "rig.yaml", comment="test")
    back = load_profile(path)
    assert back.model.parameters == prof.model.parameters
    assert back.is_random and back.random_fields == ("model.parameters",)
    model = back.load_model()
    np.testing.assert_allclose(model.poles().real.min(), -34.1)
    a, b = back.draw(5), back.draw(5)
    assert a == b and not a.is_random and a != back.draw(6)
    spec = a.plant_spec(model, noise_seed=1)
    drawn = modal_model(STRUCTURE, np.array(a.model.parameters.values), DT, "euler")
    np.testing.assert_allclose(spec.model.A, drawn.A)
    np.testing.assert_allclose(spec.model.B, 1.1 * drawn.B)
    corners = back.corners()
    assert len(corners) == 24 and all(not c.is_random for c in corners)
    BatchPlant([c.plant_spec(model) for c in corners])  # one batch: same order and dt
    with pytest.raises(ProfileError, match="give one"):
        back.load_model("/some/model.yaml")
    assert "normal over 12 modal parameters" in back.describe()


def test_concrete_parameters_are_the_model(tmp_path) -> None:
    params = {"structure": list(STRUCTURE), "dt": DT, "discretization": "zoh",
              "mean": list(MEAN)}
    prof = load_profile(profile_file(tmp_path, params))
    assert not prof.is_random
    m = prof.load_model()
    assert m.discretization == "zoh" and m.dt == DT
    assert prof.perturb(m) is not None and prof.corners() == [prof]


GOOD = {"structure": list(STRUCTURE), "dt": DT, "discretization": "euler",
        "names": parameter_names(STRUCTURE), "mean": list(MEAN),
        "covariance": covariance().tolist(), "confidence": 0.99}


@pytest.mark.parametrize("change, message", [
    ({"structure": ["real", "triple"]}, "model.parameters.structure' must be a non-empty list"),
    ({"dt": -1.0}, "model.parameters.dt' must be a positive number"),
    ({"discretization": "rk4"}, "model.parameters.discretization' must be one of"),
    ({"mean": MEAN[:5]}, "model.parameters.mean' must be a list of 12 numbers"),
    ({"mean": [*MEAN[:2], -1.0, *MEAN[3:]]}, "omega1 must be > 0"),
    ({"names": ["a"]}, "model.parameters.names' must be"),
    ({"covariance": [[1.0] * 12] * 3}, "must be a 12 x 12 matrix"),
    ({"covariance": (covariance() + np.triu(np.ones((12, 12)), 1)).tolist()},
     "must be symmetric"),
    ({"covariance": (-np.eye(12)).tolist()}, "must be positive semi-definite"),
    ({"confidence": 1.0}, "model.parameters.confidence' must be in \\(0, 1\\)"),
    ({"colour": "red"}, "unknown field 'model.parameters.colour'"),
])
def test_bad_parameters_are_refused_in_one_line(tmp_path, change, message) -> None:
    path = profile_file(tmp_path, {**GOOD, **change})
    with pytest.raises(ProfileError, match=message) as info:
        load_profile(path)
    text = str(info.value)
    assert text.startswith(path) and "\n" not in text


def test_file_and_parameters_together_are_refused(tmp_path) -> None:
    from rfl_plant_sim.plant.model import paper_model_path

    path = profile_file(tmp_path, GOOD, file=str(paper_model_path()))
    with pytest.raises(ProfileError, match="'model.file' and 'model.parameters' both"):
        load_profile(path)
