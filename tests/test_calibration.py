"""Temperature scaling per predicate and the expected calibration error (gp_jax.calibration)."""

from __future__ import annotations

import numpy as np
import pytest

from gp_jax import calibration as cal


def _synthetic(rng: np.random.Generator, temps: np.ndarray, m: int):
    """Entries whose true log-odds are u: truth ~ Bernoulli(sigmoid(u)), logits u * T."""
    groups = rng.integers(0, len(temps), m)
    u = rng.normal(0.0, 2.0, m)
    truth = rng.random(m) < 1.0 / (1.0 + np.exp(-u))
    return u * temps[groups], truth, groups


def test_fitting_recovers_known_temperatures():
    rng = np.random.default_rng(0)
    known = np.array([0.5, 1.0, 2.5, 4.0])
    z, t, g = _synthetic(rng, known, 200_000)
    fitted = cal.fit_temperatures(z, t, g, len(known))
    np.testing.assert_allclose(fitted, known, rtol=0.05)

    # the fit minimises the NLL: nearby temperatures do worse
    def nll(temps):
        p = 1.0 / (1.0 + np.exp(-z / temps[g]))
        return -np.sum(np.where(t, np.log(p), np.log1p(-p)))

    for k in range(len(known)):
        for f in (0.97, 1.03):
            moved = fitted.copy()
            moved[k] *= f
            assert nll(moved) > nll(fitted)


def test_groups_without_entries_or_without_errors_keep_temperature_one():
    z = np.array([3.0, -2.0, 1.0, -1.0, 0.5])
    t = np.array([True, False, False, True, True])
    g = np.array([0, 0, 1, 1, 1])
    temps = cal.fit_temperatures(z, t, g, 3)
    assert temps[0] == 1.0  # perfectly separated: no finite optimum
    assert temps[2] == 1.0  # no entries
    assert temps[1] != 1.0


def test_ece_of_a_calibrated_source_is_near_zero_and_of_an_overconfident_one_is_not():
    rng = np.random.default_rng(1)
    p = rng.random(200_000)
    t = rng.random(p.shape) < p
    assert cal.ece(p, t) < 0.01
    sharp = np.where(p > 0.5, 1.0, 0.0)
    assert cal.ece(sharp, t) > 0.2
    assert cal.ece(np.zeros(0), np.zeros(0, bool)) is None


def test_ece_by_hand():
    # two bins used: [0, 1/15) holds p=0.0 (truth 1) and 0.05 (truth 0); the last p=1 (truth 1)
    p = np.array([0.0, 0.05, 1.0])
    t = np.array([True, False, True])
    assert cal.ece(p, t) == pytest.approx((2 / 3) * abs(0.025 - 0.5) + 0.0)


def test_calibration_lowers_the_ece_of_overconfident_logits():
    rng = np.random.default_rng(2)
    z, t, g = _synthetic(rng, np.array([3.0, 0.5]), 50_000)
    temps = cal.fit_temperatures(z, t, g, 2)
    before = cal.ece_table(z, t, np.arange(2)[g], np.arange(2), ["a", "b"])
    after = cal.ece_table(z, t, np.arange(2)[g], np.arange(2), ["a", "b"], temps)
    assert after["overall"] < 0.01 < before["overall"]
    assert all(after["per_predicate"][k] < before["per_predicate"][k] for k in "ab")


def test_labelled_entries_keep_known_valid_labels():
    logits = np.arange(8.0).reshape(1, 2, 4)
    labels = np.zeros((1, 2, 2, 4), bool)
    labels[0, 0, 0, 1] = True  # pre: prop 1 true
    labels[0, 1, 1, 3] = True  # post: prop 3 false
    labels[0, 1, 0, 2] = True  # post: prop 2 true, but not valid
    valid = np.ones((1, 2, 4), bool)
    valid[0, 1, 2] = False
    z, t, n = cal.labelled_entries(logits, labels, valid)
    assert z.tolist() == [1.0, 7.0] and t.tolist() == [True, False] and n.tolist() == [1, 3]
    with pytest.raises(ValueError, match="pos | neg"):
        cal.labelled_entries(logits, labels[..., 0, :])


def test_temperatures_from_metadata():
    assert cal.temperatures_from_metadata({}, ["a"]) is None
    got = cal.temperatures_from_metadata({"temperatures": {"a": 2.0, "b": 0.5}}, ["b", "a"])
    assert got.tolist() == [0.5, 2.0]
    with pytest.raises(ValueError, match="every predicate"):
        cal.temperatures_from_metadata({"temperatures": {"a": 2.0}}, ["a", "b"])
    with pytest.raises(ValueError, match="positive"):
        cal.temperatures_from_metadata({"temperatures": {"a": -1.0}}, ["a"])
    for bad in ("x", None, float("nan"), [1.0]):  # a clear error, not numpy's
        with pytest.raises(ValueError, match="'temperatures' must be finite numbers"):
            cal.temperatures_from_metadata({"temperatures": {"a": bad}}, ["a"])


def test_biases_from_metadata_go_with_temperatures():
    meta = {"temperatures": {"a": 2.0, "b": 0.5}, "biases": {"a": -1.0, "b": 3.0}}
    assert cal.biases_from_metadata(meta, ["b", "a"]).tolist() == [3.0, -1.0]
    assert cal.biases_from_metadata({"temperatures": {"a": 1.0}}, ["a"]) is None
    with pytest.raises(ValueError, match="'biases' without 'temperatures'"):
        cal.biases_from_metadata({"biases": {"a": 1.0}}, ["a"])
    with pytest.raises(ValueError, match="'biases' must be finite numbers"):
        cal.biases_from_metadata({"temperatures": {"a": 1.0}, "biases": {"a": "x"}}, ["a"])


def test_reliability_diagram_is_a_png(tmp_path):
    rng = np.random.default_rng(3)
    p = rng.random(1000)
    path = tmp_path / "calibration.png"
    cal.plot_reliability({"before": (p, rng.random(1000) < p)}, path, "test")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_platt_recovers_known_temperatures_and_biases():
    """Entries with true log-odds u, logits (u - b) * T: the fit finds T and b per group, and
    a temperature alone cannot undo the shift."""
    rng = np.random.default_rng(4)
    temps, biases = np.array([0.5, 2.0, 1.0]), np.array([1.5, -2.0, 0.0])
    g = rng.integers(0, 3, 300_000)
    u = rng.normal(0.0, 2.0, g.size)
    t = rng.random(g.size) < 1.0 / (1.0 + np.exp(-u))
    z = (u - biases[g]) * temps[g]
    fitted_t, fitted_b = cal.fit_platt(z, t, g, 3)
    np.testing.assert_allclose(fitted_t, temps, rtol=0.05)
    np.testing.assert_allclose(fitted_b, biases, atol=0.05)
    only_t = cal.fit_temperatures(z, t, g, 3)
    platt = cal.ece_table(z, t, g, np.arange(3), ["a", "b", "c"], fitted_t, fitted_b)
    temp = cal.ece_table(z, t, g, np.arange(3), ["a", "b", "c"], only_t)
    assert platt["overall"] < 0.01 < temp["overall"]


def test_platt_keeps_the_identity_where_there_is_no_finite_optimum():
    z = np.array([3.0, -2.0, 1.0, -1.0, 0.5, 0.2, -0.4])
    t = np.array([True, False, False, False, True, True, False])
    g = np.array([0, 0, 1, 1, 2, 2, 2])
    temps, biases = cal.fit_platt(z, t, g, 4)
    assert (temps[[0, 1, 3]] == 1.0).all() and (biases[[0, 1, 3]] == 0.0).all()  # separable,
    assert np.isfinite(temps).all() and np.isfinite(biases).all()  # one class, no entries


def test_biases_from_metadata():
    meta = {"temperatures": {"a": 2.0, "b": 0.5}, "biases": {"a": 0.25, "b": -1.0}}
    assert cal.biases_from_metadata({"temperatures": {"a": 1.0}}, ["a"]) is None
    assert cal.biases_from_metadata(meta, ["b", "a"]).tolist() == [-1.0, 0.25]
    with pytest.raises(ValueError, match="every predicate"):
        cal.biases_from_metadata({**meta, "biases": {"a": 0.0}}, ["a", "b"])
    with pytest.raises(ValueError, match="without 'temperatures'"):
        cal.biases_from_metadata({"biases": {"a": 0.0}}, ["a"])
    with pytest.raises(ValueError, match="finite"):
        cal.biases_from_metadata({**meta, "biases": {"a": float("nan"), "b": 0.0}}, ["a", "b"])
