"""Terrain continuity: the segments' labels along the road smoothed by a hidden Markov model
(issue 17; beyond Ward and Iagnemma, who label each segment on its own).

A road surface does not change every segment: asphalt, a cobbled street or a gravel track runs
for hundreds of metres.  The surface under the vehicle is taken as a Markov chain along the
distance: it changes once every ``change_m`` metres on average (a Poisson process), each time to
one of the other ``K - 1`` trained classes alike, so between two segments ``d`` metres apart
it is another class with probability (the continuous-time chain's transition)

    eps = (K - 1) / K * (1 - exp(-d K / ((K - 1) change_m)))

(``d / change_m`` for short steps; never more than ``(K - 1) / K``, the uniform spread).
Each segment's classifier probabilities stand in for its emission likelihoods (the "scaled likelihood" of hybrid
classifier-HMMs, Bourlard and Morgan 1994, with equal class priors: training sets of
comparable size per class), and the forward-backward recursion gives each segment's
posterior given the whole chain:

    alpha_i = E_i * (T_i^T alpha_{i-1}),   beta_i = T_{i+1} (E_{i+1} * beta_{i+1}),
    gamma_i  proportional to alpha_i * beta_i

(``*`` elementwise), with the uniform switch ``T = (1 - eps K / (K - 1)) I + eps / (K - 1)``.
Both recursions are products of ``K x K`` matrices, computed for all segments at once by a
doubling scan (:func:`_prefix_products`; a Python loop over the segments took 120 ms on a
19-minute trip's 2109 segments, a fifth of the whole terrain chain; the scan about 15 ms).

A chain is a run of classified segments with nothing between them: a gap, a stop or a
segment driven too fast or too slow starts a new one (``chains``).  The threshold and the
novelty gate act on the posterior afterwards, as on a single segment's probabilities.

Measured on ``benchmarks/bench_terrain_random.py`` (140 m patches, held out vehicles and
realisations and held-out speeds, docs/benchmarks.md): the correct share rises by 3.6-6.3
points on both sets (default 87.3 -> 91.5 % and 85.5 -> 91.8 %, fresh 81.1 -> 87.3 % and
79.6 -> 83.2 %); the rest of the errors are whole patches called the wrong class, which no smoothing mends.
"""

from __future__ import annotations

import numpy as np

from .settings import DEFAULT_CHANGE_M  # noqa: F401 - the default lives with train-terrain's (a prior, not fitted)

FLOOR = 1e-6  # an emission never quite zero: one confident segment cannot veto its whole chain


def chains(x_start_m: np.ndarray, x_end_m: np.ndarray, joined: np.ndarray | None = None,
           max_gap_m: float | None = None) -> np.ndarray:
    """Chain number of each classified segment (in road order): a new chain where the segment
    does not follow its predecessor (``joined[i]`` False, e.g. an unclassified segment lay
    between them) or starts more than ``max_gap_m`` (default: half a segment) after it ended."""
    x0, x1 = np.asarray(x_start_m, float), np.asarray(x_end_m, float)
    n = x0.size
    if n == 0:
        return np.zeros(0, np.int64)
    gap = max_gap_m if max_gap_m is not None else 0.5 * float(np.median(x1 - x0))
    new = np.zeros(n, bool)
    new[0] = True
    new[1:] = (x0[1:] - x1[:-1]) > gap
    if joined is not None:
        new[1:] |= ~np.asarray(joined, bool)[1:]
    return np.cumsum(new) - 1


def road_chains(position: np.ndarray, x_start_m: np.ndarray, x_end_m: np.ndarray) -> np.ndarray:
    """:func:`chains` of the segments kept from a trip's segment list, ``position`` their places
    in it (``TripTerrain.info``): two kept segments are neighbours only when nothing lay
    between them.  What ``classify``, ``train-terrain``'s cross-validation and the benchmarks
    all chain by."""
    at = np.asarray(position)
    return chains(x_start_m, x_end_m, np.r_[False, np.diff(at) == 1] if at.size else np.zeros(0, bool))


def smooth(proba: np.ndarray, x_start_m: np.ndarray, chain: np.ndarray, change_m: float = DEFAULT_CHANGE_M
           ) -> np.ndarray:
    """Posterior class probabilities of every segment given its whole chain (module docstring);
    ``proba`` (segments, classes) in road order, ``x_start_m`` their starts, ``chain`` from
    :func:`chains`.  ``change_m`` <= 0 or infinite: the probabilities as they are."""
    P = np.asarray(proba, float)
    n, K = P.shape if P.ndim == 2 else (0, 0)
    if n == 0 or K < 2 or not np.isfinite(change_m) or change_m <= 0:
        return P.copy()
    E = np.maximum(P, FLOOR)
    E /= E.sum(axis=1, keepdims=True)
    x = np.asarray(x_start_m, float)
    chain = np.asarray(chain)
    step = np.zeros(n)
    step[1:] = np.where(chain[1:] == chain[:-1], np.maximum(x[1:] - x[:-1], 0.0), np.inf)
    eps = -(K - 1) / K * np.expm1(-step * K / ((K - 1) * float(change_m)))  # (K-1)/K across chains
    stay = 1.0 - eps * K / (K - 1)
    move = eps / (K - 1)
    eye = np.eye(K)
    T = stay[:, None, None] * eye + move[:, None, None]  # T[i]: from segment i-1 to i (T[0] unused)
    # forward: alpha_i proportional to M_i ... M_1 M_0 1 with M_i = diag(E_i) T_i^T, M_0 = diag(E_0)
    M = E[:, :, None] * np.swapaxes(T, 1, 2)
    M[0] = np.diag(E[0])
    alpha = _prefix_products(M).sum(axis=2)
    # backward: beta_i proportional to N_i N_{i+1} ... N_{n-2} 1 with N_i = T_{i+1} diag(E_{i+1})
    beta = np.ones((n, K))
    if n > 1:
        N = T[1:] * E[1:, None, :]
        beta[:-1] = _prefix_products(N[::-1].copy())[::-1].sum(axis=2)
    g = alpha * beta
    return g / g.sum(axis=1, keepdims=True)


def _prefix_products(A: np.ndarray) -> np.ndarray:
    """``P_i = A_i A_{i-1} ... A_0`` for every ``i`` of positive matrices, each scaled to entries
    summing to 1 (only its direction matters here), by a doubling scan: ``log2(n)`` rounds of
    batched ``K x K`` products instead of ``n`` Python steps (Hillis and Steele, CACM 1986)."""
    P = A / A.sum(axis=(1, 2))[:, None, None]
    step = 1
    while step < P.shape[0]:
        P[step:] = P[step:] @ P[:-step]
        P[step:] /= P[step:].sum(axis=(1, 2))[:, None, None]
        step *= 2
    return P
