"""First-order (state-space) form of the vehicle equations and its exact discretisation.

x = [q, q'] (34 states). Li, thesis, Eq. (4-4), (4-5):
x' = A x + B u with A = [[0, I], [-M^-1 K, -M^-1 D]], K = N(lambda) + E,
D = G(v) + C. The creep damping 2 f22 / v makes A very stiff at low speed, so
time stepping uses the exact zero-order-hold / first-order-hold discretisation
(matrix exponential), never a small-step explicit scheme.
"""
from __future__ import annotations

import numpy as np
import scipy.linalg

from bogie_core.errors import ParameterError


def state_matrix(model, speed: float, conicity: float) -> np.ndarray:
    """State matrix A (34, 34) at ``speed`` [m/s] and ``conicity`` [-]."""
    return state_matrices(model, np.atleast_1d(float(speed)), conicity)[0]


def state_matrices(model, speeds, conicity: float) -> np.ndarray:
    """State matrices for many speeds [m/s] at once, shape (n, 34, 34)."""
    speeds = np.asarray(speeds, dtype=float)
    if np.any(~(speeds > 0)):
        raise ParameterError(f"speed must be > 0 m/s, got {speeds[~(speeds > 0)][0]!r}")
    if not conicity > 0:
        raise ParameterError(f"conicity must be > 0, got {conicity!r}")
    Minv = 1.0 / np.diag(model.M)
    K = model.N(conicity) + model.E
    n = model.M.shape[0]
    A = np.zeros((len(speeds), 2 * n, 2 * n))
    A[:, :n, n:] = np.eye(n)
    A[:, n:, :n] = -Minv[:, None] * K
    A[:, n:, n:] = -Minv[:, None] * (model.C[None, :, :] + model.G0[None, :, :] / speeds[:, None, None])
    return A


def force_input_matrix(model) -> np.ndarray:
    """Input matrix mapping a generalised force Q (17,) to state rates, shape (34, 17)."""
    n = model.M.shape[0]
    B = np.zeros((2 * n, n))
    B[n:, :] = np.diag(1.0 / np.diag(model.M))
    return B


def discretise_foh(A: np.ndarray, B: np.ndarray, h: float):
    """Exact discretisation for inputs linear within each step (first-order hold).

    x[k+1] = Phi x[k] + Gamma0 u[k] + Gamma1 (u[k+1] - u[k]),
    with Phi = e^{Ah}, Gamma0 = int_0^h e^{As} ds B, Gamma1 = int_0^h e^{As}(h - s)/h ds B.
    Computed from one matrix exponential of an augmented matrix (Van Loan).

    Parameters
    ----------
    A : ndarray (n, n)
    B : ndarray (n, m)
    h : float
        Step [s], > 0.

    Returns
    -------
    Phi, Gamma0, Gamma1 : ndarray
    """
    if not h > 0:
        raise ParameterError(f"step size must be > 0 s, got {h!r}")
    n, m = B.shape
    aug = np.zeros((n + 2 * m, n + 2 * m))
    aug[:n, :n] = A * h
    aug[:n, n:n + m] = B * h
    aug[n:n + m, n + m:] = np.eye(m)
    ex = scipy.linalg.expm(aug)
    Phi = ex[:n, :n]
    Gamma0 = ex[:n, n:n + m]
    Gamma1 = ex[:n, n + m:]
    return Phi, Gamma0, Gamma1
