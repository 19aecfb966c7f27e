"""The terrain continuity prior (terrain/continuity.py): the forward-backward posterior against
an enumeration of every label sequence, chains, and the rows classify() writes."""

from __future__ import annotations

import itertools
from types import SimpleNamespace

import numpy as np
import pytest

from vehest_cli.terrain.continuity import FLOOR, chains, road_chains, smooth


def _enumerated(P: np.ndarray, x: np.ndarray, chain: np.ndarray, change_m: float) -> np.ndarray:
    """Posterior marginals by summing over all K^n label sequences: the uniform start; within a
    chain the transition of a continuous-time chain with rate 1 / change_m to each other class
    alike, from its generator's matrix exponential (scipy); none across chains."""
    from scipy.linalg import expm
    n, K = P.shape
    E = np.maximum(P, FLOOR)
    E = E / E.sum(axis=1, keepdims=True)
    out = np.zeros((n, K))
    Q = (np.ones((K, K)) - K * np.eye(K)) / ((K - 1) * change_m)  # the generator: rows sum to 0
    T = [None] + [expm(Q * (x[i] - x[i - 1])) for i in range(1, n)]
    for seq in itertools.product(range(K), repeat=n):
        w = np.prod([E[i, s] for i, s in enumerate(seq)])
        for i in range(1, n):
            if chain[i] != chain[i - 1]:
                continue  # independent: any label equally likely a priori
            w *= T[i][seq[i - 1], seq[i]]
        for i, s in enumerate(seq):
            out[i, s] += w
    return out / out.sum(axis=1, keepdims=True)


@pytest.mark.parametrize("change_m", [5.0, 40.0, 400.0])
def test_posterior_equals_the_enumeration(change_m):
    rng = np.random.default_rng(3)
    n, K = 7, 3
    P = rng.dirichlet(np.ones(K) * 0.7, n)
    x = np.cumsum(rng.uniform(4, 12, n))
    chain = np.array([0, 0, 0, 1, 1, 1, 1])
    got = smooth(P, x, chain, change_m)
    np.testing.assert_allclose(got, _enumerated(P, x, chain, change_m), rtol=1e-9, atol=1e-12)


def test_chains_are_independent_and_zero_change_is_the_input():
    rng = np.random.default_rng(5)
    P = rng.dirichlet(np.ones(4), 12)
    x = np.arange(12) * 8.0
    chain = np.repeat([0, 1, 2], 4)
    both = smooth(P, x, chain, 100.0)
    for c in range(3):
        sel = chain == c
        np.testing.assert_allclose(both[sel], smooth(P[sel], x[sel], np.zeros(4, int), 100.0), rtol=1e-12)
    np.testing.assert_array_equal(smooth(P, x, chain, 0.0), P)
    np.testing.assert_array_equal(smooth(P, x, chain, float("inf")), P)
    assert smooth(np.zeros((0, 4)), np.zeros(0), np.zeros(0, int)).shape == (0, 4)


def test_an_odd_segment_inside_a_stretch_takes_the_stretch_label():
    P = np.tile([0.8, 0.1, 0.1], (9, 1))
    P[4] = [0.3, 0.6, 0.1]  # one segment leaning to class 1
    post = smooth(P, np.arange(9) * 8.0, np.zeros(9, int), 250.0)
    assert post.argmax(axis=1).tolist() == [0] * 9
    # a real change (several segments of strong evidence) survives the prior
    P[4:] = [0.05, 0.9, 0.05]
    post = smooth(P, np.arange(9) * 8.0, np.zeros(9, int), 250.0)
    assert post.argmax(axis=1).tolist() == [0] * 4 + [1] * 5


def test_chains_break_at_gaps_and_unjoined_neighbours():
    x0 = np.array([0.0, 8.0, 16.0, 40.0, 48.0, 56.0])
    x1 = x0 + 8.0
    assert chains(x0, x1).tolist() == [0, 0, 0, 1, 1, 1]
    joined = np.array([False, True, True, True, False, True])
    assert chains(x0, x1, joined).tolist() == [0, 0, 0, 1, 2, 2]
    assert chains(np.zeros(0), np.zeros(0)).size == 0
    # kept segments at places 0, 1, 2, 4, 5 of the trip's list: place 3 (unclassified) splits them
    assert road_chains(np.array([0, 1, 2, 4, 5, 6]), x0, x1).tolist() == [0, 0, 0, 1, 1, 1]
    assert road_chains(np.array([0, 1, 3, 4, 5, 6]), x0, x1).tolist() == [0, 0, 1, 2, 2, 2]
    assert road_chains(np.zeros(0), np.zeros(0), np.zeros(0)).size == 0


class _Fixed:
    """A classifier stub that returns fixed probabilities (the chain, not the SVM, is tested)."""

    classes_ = np.array(["asphalt", "brick"], dtype=object)

    def __init__(self, P):
        self.P = P

    def predict_proba(self, X):
        return self.P[: X.shape[0]]

    def novelty(self, X):
        return np.zeros(X.shape[0])


def test_classify_rows_carry_both_labels_and_the_gap_splits_the_chain():
    from vehest_cli.terrain.model import classify

    P = np.array([[0.9, 0.1], [0.9, 0.1], [0.4, 0.6], [0.9, 0.1], [0.3, 0.7], [0.9, 0.1]])
    info = [(i, i + 1, 8.0 * i, 8.0 * i + 8, 10.0, "") for i in range(4)]
    info.append((4, 5, 32.0, 40.0, 10.0, "gap"))  # an unclassified segment: the chain ends here
    info += [(5 + i, 6 + i, 40.0 + 8 * i, 48.0 + 8 * i, 10.0, "") for i in range(2)]
    tt = SimpleNamespace(X=np.zeros((6, 3)), info=info)
    model = SimpleNamespace(classifier=_Fixed(P), threshold=0.65, change_m=250.0)
    rows = classify(model, tt)
    assert [r["segment_label"] for r in rows] == ["asphalt", "asphalt", "unknown", "asphalt", "unknown",
                                                  "brick", "asphalt"]
    # the third segment (0.6 brick, below the threshold) is asphalt within its chain; after the
    # gap the two segments form their own chain
    assert [r["label"] for r in rows][:4] == ["asphalt"] * 4
    assert rows[4]["reason"] == "gap" and rows[4]["probability"] is None
    assert rows[2]["segment_probability"] == pytest.approx(0.6)
    expected = smooth(P[4:], np.array([40.0, 48.0]), np.zeros(2, int), 250.0)
    assert rows[5]["probability"] == pytest.approx(expected[0].max())
    model.change_m = 0.0
    assert [r["label"] for r in classify(model, tt)] == [r["segment_label"] for r in rows]


def _loop(P, x, chain, change_m):
    """The textbook recursion, one segment at a time, renormalised at each step."""
    n, K = P.shape
    E = np.maximum(P, FLOOR)
    E = E / E.sum(axis=1, keepdims=True)

    def T(i):
        if chain[i] != chain[i - 1]:
            return np.full((K, K), 1.0 / K)
        eps = (K - 1) / K * (1 - np.exp(-(x[i] - x[i - 1]) * K / ((K - 1) * change_m)))
        return np.full((K, K), eps / (K - 1)) + np.eye(K) * (1 - eps - eps / (K - 1))

    a = np.empty((n, K))
    b = np.ones((n, K))
    a[0] = E[0] / E[0].sum()
    for i in range(1, n):
        a[i] = (T(i).T @ a[i - 1]) * E[i]
        a[i] /= a[i].sum()
    for i in range(n - 2, -1, -1):
        b[i] = T(i + 1) @ (E[i + 1] * b[i + 1])
        b[i] /= b[i].sum()
    g = a * b
    return g / g.sum(axis=1, keepdims=True)


def test_a_long_trip_with_confident_changes_matches_the_step_by_step_recursion():
    rng = np.random.default_rng(11)
    n, K = 3000, 5
    stretch = np.repeat(rng.integers(0, K, n // 50), 50)  # 50-segment stretches of one class
    odd = rng.random(n) < 0.3
    labels = np.where(odd, rng.integers(0, K, n), stretch)  # and odd segments anywhere
    P = np.full((n, K), 1e-9)  # confident to the floor: the products would underflow unscaled
    P[np.arange(n), labels] = 1.0
    soft = rng.random(n) < 0.5
    P[soft] = 0.5 * P[soft] + 0.5 * rng.dirichlet(np.ones(K), soft.sum())
    x = np.cumsum(rng.uniform(0, 16, n))
    chain = np.cumsum(rng.random(n) < 0.01)
    got = smooth(P, x, chain, 250.0)
    assert np.isfinite(got).all()
    np.testing.assert_allclose(got, _loop(P, x, chain, 250.0), rtol=1e-7, atol=1e-10)
