"""Exact derivatives of the discrete simulation: the RK4 scheme itself, not the ODE, differentiated.

The simulator (:func:`finger_tap.model.simulation._integrate`) takes fixed RK4 steps of h on
a grid, each split into m equal substeps by :func:`~finger_tap.model.dynamics.substep_count`
(piecewise constant in the state; held fixed here, so these are the derivatives of the
branch the simulator takes), and sums J1, J2 by the trapezoid rule on the step grid.
A forward pass (:func:`_record`) repeats that computation operation for operation, so its
states and costs are the simulator's, and stores the Jacobian of
:func:`~finger_tap.model.dynamics.derivatives` at every RK4 stage (each stage evaluates the
curves once for both: :func:`~finger_tap.model.dynamics.derivatives_with_partials`); two linear passes over
that record give the derivatives:

- the **adjoint** (reverse) pass, :func:`_adjoint`: dJ1 and dJ2 with respect to the
  excitation at every stage time and to the start state, in one backward sweep; the
  coefficient gradient is then basis' times the excitation adjoint;
- the **tangent** (forward) pass, :func:`_tangent`: the sensitivities of the state to
  each coefficient (and start-state entry) at every step, for the Gauss-Newton residual
  Jacobian and the end-state (one-period map) Jacobian.

The adjoint serves the gradient because it costs one backward sweep whatever the
number of coefficients (measured: docs/OPTIMIZATION.md, "Exact derivatives"). The default
start (a = clamp(u(0)), fibres in static equilibrium) depends on the coefficients
through u(0): :func:`start_sensitivity` gives that dependence (implicit function theorem
on the equilibrium residual), and the chain rule adds it.

Nothing here knows the task: :class:`finger_tap.optim.derivatives.TaskDerivatives` puts its
grid, theta_d, J and start around these passes (as :class:`~finger_tap.optim.batch.BatchSimulator`
does around the simulation kernels).

Coefficient derivatives are with respect to the linear form, flexor block then extensor
block, ``[A0, alpha_1..alpha_K, beta_1..beta_K]`` each, u = basis @ c (:mod:`excitation`).

The small per-stage helpers are ``inline="always"``: as calls (numba did not inline them)
they took two thirds of the adjoint pass. The recording step itself is not inlined into the
pass (inlining the stage Jacobian into its four stages quadrupled the compile time).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from finger_tap.model import layout as L
from finger_tap.model.dynamics import (
    _quadratic,
    derivatives_with_partials,
    quadratic_weights,
    rk4_combine,
    rk4_stages,
    substep_count,
    substep_fractions,
)
from finger_tap.model.muscle import clamp_activation_slope, musculotendon_length, static_fiber_length_slope

#: Partials per RK4 stage: entries 7 on of :func:`~finger_tap.model.dynamics.derivatives_with_partials`.
N_PARTIALS = 13
#: Functionals of the adjoint pass: J1 (effort), J2 (tracking).
N_COSTS = 2


@njit(cache=True, error_model="numpy", inline="always")
def _store_partials(partials, row, k):
    """Write the state Jacobian of one stage (entries 7 on of its
    :func:`~finger_tap.model.dynamics.derivatives_with_partials`) into ``partials[row]``."""
    for j in range(N_PARTIALS):
        partials[row, j] = k[7 + j]


@njit(cache=True, error_model="numpy")
def _recorded_rk4(x0, x1, x2, x3, x4, x5, k1, ufm, uem, uf1, ue1, h, p, partials, row):
    """One RK4 (sub)step as :func:`~finger_tap.model.dynamics.rk4_step` takes it, from its first stage k1
    (a :func:`~finger_tap.model.dynamics.derivatives_with_partials` result), recording the Jacobian at its
    four stages in ``partials[row : row + 4]``."""
    _, k2, _, k3, _, k4 = rk4_stages(derivatives_with_partials, x0, x1, x2, x3, x4, x5, k1, ufm, uem, uf1, ue1, h, p)
    _store_partials(partials, row, k1)
    _store_partials(partials, row + 1, k2)
    _store_partials(partials, row + 2, k3)
    _store_partials(partials, row + 3, k4)
    return rk4_combine(x0, x1, x2, x3, x4, x5, k1, k2, k3, k4, h)


@njit(cache=True, error_model="numpy")
def _grown(partials, rows):
    """``partials`` copied into a buffer of at least ``rows`` rows (substeps need more than 4 per step)."""
    out = np.empty((max(rows, 2 * partials.shape[0]), N_PARTIALS))
    out[: partials.shape[0]] = partials
    return out


@njit(cache=True, error_model="numpy", nogil=True)
def _record(p, u, h, x0, theta_d, amplitude, states, effort_weight, cutoff):
    """Forward pass over the grid, as :func:`~finger_tap.model.simulation._integrate` computes it.

    u (2n+1, 2) excitations at half steps, theta_d (n+1,) rad, x0 (6,) start state; fills
    ``states`` (n+1, 6). Returns (J1, J2, stage Jacobians (4 sum(m), 13), substeps per step (n,)).

    The pass stops after the first step k at which the cost so far, ``effort_weight`` J1 + (1 -
    ``effort_weight``) J2 of the steps up to k over the whole horizon, exceeds ``cutoff`` (``inf``: never):
    J1 and J2 are then those partial sums (lower bounds of the full ones: every term is >= 0), the
    substeps (k + 1,) say how far it went, and ``states`` beyond row k + 1 are unset.
    """
    n = (u.shape[0] - 1) // 2
    t_end = n * h
    partials = np.empty((4 * n, N_PARTIALS))
    substeps = np.empty(n, dtype=np.int64)
    x0_, x1, x2, x3, x4, x5 = x0[0], x0[1], x0[2], x0[3], x0[4], x0[5]
    states[0, 0], states[0, 1], states[0, 2], states[0, 3], states[0, 4], states[0, 5] = x0_, x1, x2, x3, x4, x5
    e_prev = x2 * x2 + x3 * x3
    r = (x0_ - theta_d[0]) / amplitude
    t_prev = r * r
    j1 = 0.0
    j2 = 0.0
    row = 0
    for k in range(n):
        uf0, ue0 = u[2 * k, 0], u[2 * k, 1]
        ufm, uem = u[2 * k + 1, 0], u[2 * k + 1, 1]
        uf1, ue1 = u[2 * k + 2, 0], u[2 * k + 2, 1]
        k1 = derivatives_with_partials(x0_, x1, x2, x3, x4, x5, uf0, ue0, p)
        m = substep_count(k1[6], h)
        substeps[k] = m
        if row + 4 * m > partials.shape[0]:
            partials = _grown(partials, row + 4 * m)
        if m == 1:
            x0_, x1, x2, x3, x4, x5 = _recorded_rk4(x0_, x1, x2, x3, x4, x5, k1, ufm, uem, uf1, ue1, h, p,
                                                    partials, row)
            row += 4
        else:
            hs = h / m
            for i in range(m):
                s0, sm, s1 = substep_fractions(i, m)
                uf_0, ue_0 = _quadratic(uf0, ufm, uf1, s0), _quadratic(ue0, uem, ue1, s0)
                if i > 0:
                    k1 = derivatives_with_partials(x0_, x1, x2, x3, x4, x5, uf_0, ue_0, p)
                x0_, x1, x2, x3, x4, x5 = _recorded_rk4(
                    x0_, x1, x2, x3, x4, x5, k1,
                    _quadratic(uf0, ufm, uf1, sm), _quadratic(ue0, uem, ue1, sm),
                    _quadratic(uf0, ufm, uf1, s1), _quadratic(ue0, uem, ue1, s1),
                    hs, p, partials, row,
                )
                row += 4
        states[k + 1, 0], states[k + 1, 1], states[k + 1, 2] = x0_, x1, x2
        states[k + 1, 3], states[k + 1, 4], states[k + 1, 5] = x3, x4, x5
        e = x2 * x2 + x3 * x3
        r = (x0_ - theta_d[k + 1]) / amplitude
        tr = r * r
        j1 += 0.5 * h * (e_prev + e)
        j2 += 0.5 * h * (t_prev + tr)
        e_prev = e
        t_prev = tr
        if effort_weight * (j1 / t_end) + (1.0 - effort_weight) * (j2 / t_end) > cutoff:
            return j1 / t_end, j2 / t_end, partials[:row], substeps[: k + 1]
    return j1 / t_end, j2 / t_end, partials[:row], substeps


@njit(cache=True, error_model="numpy", inline="always")
def _interpolated_basis(basis, k, s, out):
    """d u / d c at fraction s of step k: the basis rows at its start, middle and end, weighted as the
    substep excitations interpolate them (exactly one row at s = 0, 1/2, 1)."""
    w0, wm, w1 = quadratic_weights(s)
    for j in range(basis.shape[1]):
        out[j] = w0 * basis[2 * k, j] + wm * basis[2 * k + 1, j] + w1 * basis[2 * k + 2, j]


@njit(cache=True, error_model="numpy", inline="always")
def _stage_tangent(P, X, du, n_coef, out):
    """out = (d f / d x) X + (d f / d u) du for the D directions in the columns of X (6, D).

    Columns [0, n_coef) are flexor coefficients, [n_coef, 2 n_coef) extensor ones (their
    excitation moves by du (n_coef,)), further columns start-state entries (no excitation).
    """
    for d in range(X.shape[1]):
        th, lf, le = X[0, d], X[4, d], X[5, d]
        out[0, d] = X[1, d]
        out[1, d] = P[0] * th + P[1] * lf + P[2] * le
        out[2, d] = P[3] * X[2, d]
        out[3, d] = P[5] * X[3, d]
        out[4, d] = P[7] * th + P[8] * X[2, d] + P[9] * lf
        out[5, d] = P[10] * th + P[11] * X[3, d] + P[12] * le
    for j in range(n_coef):
        out[2, j] += P[4] * du[j]
        out[3, n_coef + j] += P[6] * du[j]


@njit(cache=True, error_model="numpy", inline="always")
def _stage_state(S, dK, c, out):
    """out = S + c dK: the sensitivity of the next stage's state."""
    for a in range(6):
        for d in range(S.shape[1]):
            out[a, d] = S[a, d] + c * dK[a, d]


@njit(cache=True, error_model="numpy", nogil=True)
def _tangent(partials, substeps, basis, h, S, out):
    """Forward sensitivity pass: S (6, D), d x / d(directions) at the start, becomes that at the end.

    The first 2K columns of S are the coefficient directions (K = basis columns). ``out``
    (n+1, 3, D) receives the rows (theta, a_f, a_e) of S at every step, or has no rows.
    """
    n_coef = basis.shape[1]
    D = S.shape[1]
    dK1, dK2, dK3, dK4, dX = np.empty((6, D)), np.empty((6, D)), np.empty((6, D)), np.empty((6, D)), np.empty((6, D))
    du = np.empty(n_coef)
    store = out.shape[0] > 0
    if store:
        _store_residual_rows(S, out, 0)
    row = 0
    for k in range(substeps.size):
        m = substeps[k]
        hs = h / m
        for i in range(m):
            s0, sm, s1 = substep_fractions(i, m)
            _interpolated_basis(basis, k, s0, du)
            _stage_tangent(partials[row], S, du, n_coef, dK1)
            _stage_state(S, dK1, 0.5 * hs, dX)
            _interpolated_basis(basis, k, sm, du)
            _stage_tangent(partials[row + 1], dX, du, n_coef, dK2)
            _stage_state(S, dK2, 0.5 * hs, dX)
            _stage_tangent(partials[row + 2], dX, du, n_coef, dK3)
            _stage_state(S, dK3, hs, dX)
            _interpolated_basis(basis, k, s1, du)
            _stage_tangent(partials[row + 3], dX, du, n_coef, dK4)
            w = hs / 6.0
            for a in range(6):
                for d in range(D):
                    S[a, d] += w * (dK1[a, d] + 2.0 * dK2[a, d] + 2.0 * dK3[a, d] + dK4[a, d])
            row += 4
        if store:
            _store_residual_rows(S, out, k + 1)
    return S


@njit(cache=True, error_model="numpy", inline="always")
def _store_residual_rows(S, out, k):
    """out[k] = rows (theta, a_f, a_e) of S: the states the residuals weigh."""
    for d in range(S.shape[1]):
        out[k, 0, d] = S[0, d]
        out[k, 1, d] = S[2, d]
        out[k, 2, d] = S[3, d]


@njit(cache=True, error_model="numpy", inline="always")
def _stage_adjoint(P, kbar, xbar):
    """xbar = (d f / d x)' kbar for each cost column of kbar (6, F); returns nothing, writes xbar."""
    for f in range(kbar.shape[1]):
        xbar[0, f] = P[0] * kbar[1, f] + P[7] * kbar[4, f] + P[10] * kbar[5, f]
        xbar[1, f] = kbar[0, f]
        xbar[2, f] = P[3] * kbar[2, f] + P[8] * kbar[4, f]
        xbar[3, f] = P[5] * kbar[3, f] + P[11] * kbar[5, f]
        xbar[4, f] = P[1] * kbar[1, f] + P[9] * kbar[4, f]
        xbar[5, f] = P[2] * kbar[1, f] + P[12] * kbar[5, f]


@njit(cache=True, error_model="numpy", inline="always")
def _excitation_adjoint(P, kbar, ubar, k, s):
    """Add (d f / d u)' kbar at fraction s of step k to the excitation adjoint ubar (2n+1, 2, F),
    spread over the step's three samples as the substep interpolation weighs them."""
    weights = quadratic_weights(s)
    for j in range(3):
        w = weights[j]
        if w != 0.0:
            for f in range(kbar.shape[1]):
                ubar[2 * k + j, 0, f] += w * P[4] * kbar[2, f]
                ubar[2 * k + j, 1, f] += w * P[6] * kbar[3, f]


@njit(cache=True, error_model="numpy", inline="always")
def _stage_cotangent(lam, weight, xbar, c, kbar):
    """kbar = weight lam + c xbar: a stage's adjoint, from its weight in the update and its use in the next stage."""
    for a in range(6):
        for f in range(lam.shape[1]):
            kbar[a, f] = weight * lam[a, f] + c * xbar[a, f]


@njit(cache=True, error_model="numpy", inline="always")
def _substep_adjoint(partials, row, lam, hs, ubar, k, s0, sm, s1, kbar, xbar, before):
    """Back through one recorded RK4 (sub)step: lam (6, F), dJ/dx after it, becomes dJ/dx before it.

    kbar, xbar, before are (6, F) work buffers; stages in reverse order, stage i evaluated at
    x + c_i k_(i-1) (c = 0, hs/2, hs/2, hs) and weighted (1, 2, 2, 1) hs/6 in the update.
    """
    w = hs / 6.0
    before[:] = lam
    xbar[:] = 0.0
    for stage, weight, c_next, s in ((3, w, 0.0, s1), (2, 2.0 * w, hs, sm), (1, 2.0 * w, 0.5 * hs, sm),
                                     (0, w, 0.5 * hs, s0)):
        _stage_cotangent(lam, weight, xbar, c_next, kbar)
        _excitation_adjoint(partials[row + stage], kbar, ubar, k, s)
        _stage_adjoint(partials[row + stage], kbar, xbar)
        for a in range(6):
            for f in range(lam.shape[1]):
                before[a, f] += xbar[a, f]
    lam[:] = before


@njit(cache=True, error_model="numpy", inline="always")
def _add_cost_partials(lam, states, theta_d, amplitude, k, weight):
    """lam += d(J1, J2)/d x_k for node k of the trapezoid sums; ``weight`` is its quadrature weight over t_end."""
    lam[2, 0] += 2.0 * weight * states[k, 2]
    lam[3, 0] += 2.0 * weight * states[k, 3]
    lam[0, 1] += 2.0 * weight * (states[k, 0] - theta_d[k]) / (amplitude * amplitude)


@njit(cache=True, error_model="numpy", nogil=True)
def _adjoint(partials, substeps, h, states, theta_d, amplitude):
    """Reverse pass: (dJ/dx0 (6, 2), dJ/du at every stage sample (2n+1, 2 muscles, 2)); columns J1, J2."""
    n = substeps.size
    end_weight = 0.5 * h / (n * h)  # the trapezoid weight of an end node, as _integrate sums it
    lam = np.zeros((6, N_COSTS))
    ubar = np.zeros((2 * n + 1, 2, N_COSTS))
    _add_cost_partials(lam, states, theta_d, amplitude, n, end_weight)
    kbar, xbar, before = np.empty((6, N_COSTS)), np.empty((6, N_COSTS)), np.empty((6, N_COSTS))
    row = partials.shape[0]
    for k in range(n - 1, -1, -1):
        m = substeps[k]
        hs = h / m
        for i in range(m - 1, -1, -1):
            row -= 4
            s0, sm, s1 = substep_fractions(i, m)
            _substep_adjoint(partials, row, lam, hs, ubar, k, s0, sm, s1, kbar, xbar, before)
        _add_cost_partials(lam, states, theta_d, amplitude, k, end_weight if k == 0 else 2.0 * end_weight)
    return lam, ubar


@njit(cache=True, error_model="numpy")
def start_sensitivity(p, x0, u_f0: float, u_e0: float):
    """d x0 / d(u_f(0), u_e(0)) (6, 2) of the default start: a = clamp(u(0)), fibres in static equilibrium.

    theta and omega do not depend on u(0); a depends through the clamp; the fibre length
    through a, by the implicit function theorem on the static residual
    (:func:`~finger_tap.model.muscle.static_fiber_length_slope`).
    """
    out = np.zeros((6, 2))
    for j in range(2):
        base = L.FLEXOR if j == 0 else L.EXTENSOR
        da_du = clamp_activation_slope(u_f0 if j == 0 else u_e0, p[L.A_MIN])
        l_mt = musculotendon_length(x0[0], p, base)
        out[2 + j, j] = da_du
        out[4 + j, j] = da_du * static_fiber_length_slope(x0[2 + j], l_mt, x0[4 + j], p, base)
    return out
