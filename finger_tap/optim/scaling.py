"""Gauss-Newton scaling of the coefficients: z-coordinates in which J's curvature is about the identity.

J = |r(x)|^2 is very badly conditioned in the Fourier coefficients (Gauss-Newton
Hessian eigenvalues span about ten decades at 2 Hz: the mean excitation drifts the
finger over three cycles, the high harmonics barely move it). With H = 2 R'R = V W V'
the map x = x0 + S z, S = V W^-1/2 (eigenvalues floored), makes both the quasi-Newton
local stage and CMA-ES's sampling start from a well-scaled problem.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from finger_tap.optim.objective import Objective

#: Smallest eigenvalue kept, relative to the largest (caps the condition number of S). Along the
#: flattest Gauss-Newton directions the true curvature is far above the Gauss-Newton one (the
#: a_min clamp, large residuals); 1e-8 left them so loosely scaled that SLSQP crept (2 Hz: 4.70e-4
#: after a round from the default optimum, 4.58e-4 with 1e-4, 4.68e-4 with 1e-5, central
#: differences both; all reach 4.49e-4 after 8 rounds; docs/OPTIMIZATION.md).
EIGENVALUE_FLOOR = 1e-5


@dataclass(frozen=True, eq=False)
class Scaling:
    """x = origin + matrix @ z, and its inverse."""

    origin: np.ndarray  #: (30,) linear-form coefficients at z = 0
    matrix: np.ndarray  #: (30, 30) S
    inverse: np.ndarray  #: (30, 30) S^-1

    def to_x(self, z: np.ndarray) -> np.ndarray:
        """Coefficients of z (..., 30)."""
        return self.origin + np.asarray(z) @ self.matrix.T

    def to_z(self, x: np.ndarray) -> np.ndarray:
        """z of coefficients x (..., 30)."""
        return (np.asarray(x) - self.origin) @ self.inverse.T


def gauss_newton_scaling(objective: Objective, x: np.ndarray) -> Scaling:
    """The scaling at x from the exact residual Jacobian (a tangent pass, about 3.3 simulations' time)."""
    _, R = objective.residuals_and_jacobian(x)
    w, V = np.linalg.eigh(2.0 * R.T @ R)
    w = np.maximum(w, EIGENVALUE_FLOOR * max(w.max(), 1e-300))
    return Scaling(np.asarray(x, dtype=float).copy(), V / np.sqrt(w), (V * np.sqrt(w)).T)
