"""Exact discretisation of ``x' = A x + B u`` for sampled inputs.

**Zero-order hold** (input constant over each sample) delays a smooth input by half a sample;
at the 100 Hz estimation rate that lag biased every base-excitation estimate about 1.7 % low,
measured on the estimators' own model (``benchmarks/bench_discretisation.py``).

**First-order hold** (input linear between samples, Franklin, Powell and Workman, *Digital
Control of Dynamic Systems*, section 6.3.2): with ``u(t_k + s) = u_k + (u_{k+1} - u_k) s/h``,

    x_{k+1} = Phi x_k + G0 u_k + G1 (u_{k+1} - u_k),
    Phi = e^{A h},  G0 = int_0^h e^{A(h-s)} B ds,  G1 = (1/h) int_0^h e^{A(h-s)} B s ds,

read off one matrix exponential: ``expm([[A, B, 0], [0, 0, I/h], [0, 0, 0]] h)`` holds
``Phi, G0, G1`` in its first block row.  In the causal form ``xi_k = x_k - G1 u_k``:

    xi_{k+1} = Phi xi_k + (G0 - G1 + Phi G1) u_k,      x_k = xi_k + G1 u_k

so a recursive filter needs only the current input (scipy's ``cont2discrete(method="foh")`` is
the same system).  Both functions accept stacks of matrices ``(..., n, n)``.
"""

from __future__ import annotations

import numpy as np


def zoh(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """``(Phi, G0)`` from ``expm([[A, B], [0, 0]] dt)``."""
    from scipy.linalg import expm

    n, m = A.shape[-1], B.shape[-1]
    M = np.zeros(A.shape[:-2] + (n + m, n + m))
    M[..., :n, :n], M[..., :n, n:] = A, B
    E = expm(M * dt)
    return E[..., :n, :n], E[..., :n, n:]


def foh(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(Phi, Bd, G1)`` of the causal first-order-hold form above: ``xi+ = Phi xi + Bd u``,
    ``x = xi + G1 u``."""
    from scipy.linalg import expm

    n, m = A.shape[-1], B.shape[-1]
    M = np.zeros(A.shape[:-2] + (n + 2 * m, n + 2 * m))
    M[..., :n, :n], M[..., :n, n:n + m] = A, B
    M[..., n:n + m, n + m:] = np.eye(m) / dt
    E = expm(M * dt)
    Phi, G0, G1 = E[..., :n, :n], E[..., :n, n:n + m], E[..., :n, n + m:]
    return Phi, G0 - G1 + Phi @ G1, G1
