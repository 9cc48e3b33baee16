"""The study's figures (matplotlib, Agg backend, PNG), drawn from the study's case records."""

from __future__ import annotations

import io
from collections.abc import Callable, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from finger_tap.model import Plant, Trajectory
from finger_tap.optim.activation_response import OperatingPointResponse
from finger_tap.optim.case_metrics import last_period, resimulate
from finger_tap.optim.force_surface import ForceSurface
from finger_tap.optim.records import CaseRecord
from finger_tap.optim.study import Case
from finger_tap.optim.task import Task

MUSCLE_COLOURS = {"flexor": "tab:red", "extensor": "tab:blue"}


def png(draw: Callable[..., None], *arguments) -> bytes:
    """The PNG file ``draw(*arguments, file)`` writes, as bytes (a figure drawn in another process)."""
    buffer = io.BytesIO()
    draw(*arguments, buffer)
    return buffer.getvalue()


def case_trajectory(plant: Plant, task: Task, record: CaseRecord) -> tuple[Trajectory, Task]:
    """The re-simulated optimum of a record, on its case's plant and task, and that task."""
    plant, task = Case.of("figure", record).problem(plant, task)
    return resimulate(plant, task, record.excitation()), task


def _case_axes(axes: Sequence[plt.Axes], plant: Plant, task: Task, record: CaseRecord, label: str = "") -> None:
    """theta_d vs theta (all cycles); u and a per muscle; forces (last period) on three axes."""
    tr, _ = case_trajectory(plant, task, record)
    last = last_period(tr, record.frequency)
    t1 = tr.t[last] - tr.t[last][0]
    axes[0].plot(tr.t, np.degrees(tr.theta_desired), "k--", lw=1, label="theta_d" if not label else None)
    axes[0].plot(tr.t, np.degrees(tr.theta), lw=1.5, label=f"theta {label}".strip())
    axes[0].set_ylabel("angle (deg)")
    for i, name in enumerate(MUSCLE_COLOURS):
        colour = MUSCLE_COLOURS[name]
        style = "-" if not label or "50" not in label else ":"
        axes[1].plot(t1, tr.excitation[last, i], style, color=colour, lw=1, alpha=0.6, label=f"u {name} {label}")
        axes[1].plot(t1, tr.activation[last, i], style, color=colour, lw=2, label=f"a {name} {label}")
        axes[2].plot(t1, tr.tendon_force[last, i], style, color=colour, lw=1.5, label=f"{name} {label}")
    axes[1].set_ylabel("u, a")
    axes[1].set_ylim(-0.02, 1.05)
    axes[2].set_ylabel("force (N)")
    for ax in axes:
        ax.set_xlabel("t (s)")
        ax.grid(alpha=0.3)


def figure_case(plant: Plant, task: Task, record: CaseRecord, path: Path | io.BytesIO) -> None:
    """The paper's Fig. 2 row for one frequency."""
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.4))
    _case_axes(axes, plant, task, record)
    axes[0].set_title(f"{record.frequency:g} Hz: rms error {record.rms_error_deg:.2f} deg")
    axes[1].set_title("excitation (thin), activation (thick), last period")
    axes[2].set_title("tendon force, last period")
    axes[0].legend(fontsize=7)
    axes[1].legend(fontsize=6, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def figure_mass(plant: Plant, task: Task, full: CaseRecord, half: CaseRecord, path: Path | io.BytesIO) -> None:
    """2 Hz with full and 50 % finger mass and inertia, overlaid."""
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    _case_axes(axes, plant, task, full, "(100 % mass)")
    _case_axes(axes, plant, task, half, "(50 % mass)")
    axes[0].set_title("2 Hz: 100 % vs 50 % finger mass and inertia")
    for ax in axes:
        ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def figure_costs(sweep: Sequence[CaseRecord], small: Sequence[CaseRecord], path: Path) -> None:
    """Fig. 4: J1, J2, J (log) and the tracking share against frequency, small amplitude overlaid."""
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(12, 4))
    for records, style, tag in ((sweep, "-o", "A = 0.31"), (small, "--s", "A = 25 %")):
        if not records:
            continue
        f = [r.frequency for r in records]
        for key, colour in (("J1", "tab:green"), ("J2", "tab:red"), ("J", "k")):
            ax.semilogy(f, [getattr(r, key) for r in records], style, color=colour, ms=4, label=f"{key} ({tag})")
        ax2.plot(f, [r.tracking_share for r in records], style, ms=4, label=tag)
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("cost")
    ax.legend(fontsize=7, ncol=2)
    ax.grid(alpha=0.3, which="both")
    ax2.set_xlabel("frequency (Hz)")
    ax2.set_ylabel("(1 - mu) J2 / J")
    ax2.set_ylim(0, 1)
    ax2.legend()
    ax2.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def figure_frequency_response(responses: Sequence[OperatingPointResponse], path: Path) -> None:
    """Fig. 5: gain (dB) and phase of activation against excitation."""
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(12, 4))
    for r in responses:
        bandwidth = "none in range" if r.bandwidth_3db_hz is None else f"{r.bandwidth_3db_hz:.2f} Hz"
        label = f"c = {r.c:g}, A = {r.A:g} (-3 dB: {bandwidth})"
        ax.plot(r.frequencies, r.gain_db, label=label)
        ax2.plot(r.frequencies, r.phase_deg, label=f"c = {r.c:g}, A = {r.A:g}")
    ax.axhline(-3.0, color="grey", ls="--", lw=1)
    ax.axvline(6.0, color="grey", ls=":", lw=1)
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("gain amp(a)/amp(u) (dB)")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    ax2.set_xlabel("frequency (Hz)")
    ax2.set_ylabel("phase (deg)")
    ax2.legend(fontsize=7)
    ax2.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def figure_force_surface(surface: ForceSurface, path: Path, fastest: float | None = None) -> None:
    """Fig. 6: fibre force over normalized length and velocity at full activation."""
    fig = plt.figure(figsize=(7, 5))
    ax = fig.add_subplot(projection="3d")
    L, V = np.meshgrid(surface.length, surface.velocity)
    ax.plot_surface(L, V, surface.total, cmap="viridis", linewidth=0, alpha=0.9)
    if fastest is not None:
        ax.plot([surface.length[0], surface.length[-1]], [fastest, fastest], [0, 0], "r-", lw=2)
    ax.set_xlabel("l_ce / L_opt")
    ax.set_ylabel("v_ce / v_max (shortening < 0)")
    ax.set_zlabel("F / F_max")
    ax.set_title(f"Thelen 2003 fibre, a = {surface.activation:g}")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
