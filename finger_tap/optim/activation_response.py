"""Frequency response of the excitation-to-activation dynamics (the paper's Fig. 5).

u(t) = c + A sin(2 pi f t) drives da/dt = activation_rate(u, a) (the model's compiled
Thelen 2003 law, MODEL.md section 4) with a fine fixed RK4 step; after the transient
(the first cycles are discarded) the gain is amp(a)/amp(u) with amp half the
peak-to-peak range, as in the paper, and the phase is that of a's fundamental
relative to u's. The first-order law is nonlinear (tau depends on a and on the sign
of u - a), so the response depends on the operating point (c, A).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from finger_tap.model import Plant
from finger_tap.model.muscle import activation_rate

#: Integration steps per excitation period, cycles simulated, cycles discarded as transient.
STEPS_PER_CYCLE = 2000
CYCLES = 12
TRANSIENT_CYCLES = 8


@dataclass(frozen=True)
class OperatingPointResponse:
    """Gain and phase of a(t) against u(t) = c + A sin(2 pi f t) over a range of f."""

    c: float  #: mean excitation
    A: float  #: excitation amplitude
    frequencies: np.ndarray  #: Hz
    gain: np.ndarray  #: amp(a) / amp(u)
    phase_deg: np.ndarray  #: degrees, negative = activation lags

    @property
    def gain_db(self) -> np.ndarray:
        """20 log10(gain), dB."""
        return 20.0 * np.log10(self.gain)

    @property
    def bandwidth_3db_hz(self) -> float | None:
        """Lowest frequency where the gain falls to -3 dB (log-linear interpolation), Hz; None if not in range."""
        db = self.gain_db
        below = np.flatnonzero(db <= -3.0)
        if below.size == 0 or below[0] == 0:
            return None
        i = below[0]
        lf = np.log(self.frequencies[i - 1 : i + 1])
        return float(np.exp(np.interp(-3.0, db[i - 1 : i + 1][::-1], lf[::-1])))

    def attenuation_db(self, frequency: float) -> float:
        """-gain in dB at ``frequency`` (interpolated in log f), dB; positive = attenuated."""
        return float(-np.interp(math.log(frequency), np.log(self.frequencies), self.gain_db))


@njit(cache=True, error_model="numpy")
def _activation_run(c, amplitude, frequency, t_act, t_deact, a_min, steps_per_cycle, cycles):
    """a(t) on the step grid of ``cycles`` periods by classical RK4, a(0) = clamp(c)."""
    n = steps_per_cycle * cycles
    h = 1.0 / (frequency * steps_per_cycle)
    w = 2.0 * math.pi * frequency
    a = np.empty(n + 1)
    a[0] = min(max(c, a_min), 1.0)
    for k in range(n):
        t = k * h
        u0 = c + amplitude * math.sin(w * t)
        um = c + amplitude * math.sin(w * (t + 0.5 * h))
        u1 = c + amplitude * math.sin(w * (t + h))
        x = a[k]
        k1 = activation_rate(u0, x, t_act, t_deact, a_min)
        k2 = activation_rate(um, x + 0.5 * h * k1, t_act, t_deact, a_min)
        k3 = activation_rate(um, x + 0.5 * h * k2, t_act, t_deact, a_min)
        k4 = activation_rate(u1, x + h * k3, t_act, t_deact, a_min)
        a[k + 1] = x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return a


def response(plant: Plant, c: float, A: float, frequencies: np.ndarray) -> OperatingPointResponse:
    """Steady-state gain and phase at each frequency (Hz) for u = c + A sin(2 pi f t)."""
    m = plant.muscle
    gains, phases = [], []
    for f in np.asarray(frequencies, dtype=float):
        a = _activation_run(c, A, f, m.activation_time_constant, m.deactivation_time_constant,
                            m.minimum_activation, STEPS_PER_CYCLE, CYCLES)
        tail = a[TRANSIENT_CYCLES * STEPS_PER_CYCLE : -1]
        gains.append(0.5 * (tail.max() - tail.min()) / A)
        phase = 2.0 * math.pi * np.arange(tail.size) / STEPS_PER_CYCLE
        # fundamental of a against sin: a ~ p sin + q cos, phase = atan2(q, p)
        phases.append(math.degrees(math.atan2(tail @ np.cos(phase), tail @ np.sin(phase))))
    return OperatingPointResponse(float(c), float(A), np.asarray(frequencies, dtype=float),
                                  np.array(gains), np.array(phases))
