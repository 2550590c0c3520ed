"""Trust-weighted fusion at HQ (SPEC 6.1, 6.2; paper Eq. 4).

More reliable sources weigh more. An agent's reliability is the information of its measurement
noise at 1 m, tr(R_a⁻¹); normalised by the most reliable agent's it gives w̃_a ∈ (0, 1], the
factor by which HQ tempers the agent's evidence (search grid) before adding it. Tracks from
several agents are fused by covariance intersection with weights ∝ tr(P_a⁻¹), which stays
consistent even when the agents' estimates are correlated (they saw the same target).
"""

from __future__ import annotations

import numpy as np


def reliability_weights(noise_at_1m_m: np.ndarray, localization_sigma_m: float = 0.0) -> np.ndarray:
    """w̃_a = tr(R_a⁻¹) / max_b tr(R_b⁻¹) with R_a = (σ_o,a² + σ_loc²) I (noise at 1 m)."""
    var = np.asarray(noise_at_1m_m, dtype=float) ** 2 + localization_sigma_m**2
    info = 2.0 / np.maximum(var, 1e-12)
    return info / info.max()


def average_weights(noise_at_1m_m: np.ndarray, localization_sigma_m: float = 0.0) -> np.ndarray:
    """The paper's literal Eq. 4 weights: w_a ∝ tr(R_a⁻¹), normalised to sum to one."""
    w = reliability_weights(noise_at_1m_m, localization_sigma_m)
    return w / w.sum()


def covariance_intersection(x: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Fuse estimates x (n, d), P (n, d, d) by covariance intersection, ω_i ∝ tr(P_i⁻¹).

    P_f⁻¹ = Σ ω_i P_i⁻¹,  x_f = P_f Σ ω_i P_i⁻¹ x_i,  Σ ω_i = 1.
    """
    x = np.asarray(x, dtype=float)
    p = np.asarray(p, dtype=float)
    if len(x) == 1:
        return x[0].copy(), p[0].copy()
    info = np.linalg.inv(p)
    omega = np.trace(info, axis1=1, axis2=2)
    omega = omega / omega.sum()
    info_f = np.einsum("n,nij->ij", omega, info)
    p_f = np.linalg.inv(info_f)
    x_f = p_f @ np.einsum("n,nij,nj->i", omega, info, x)
    return x_f, 0.5 * (p_f + p_f.T)
