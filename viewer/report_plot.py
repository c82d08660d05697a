"""The PNG plot next to ``modan optimize``'s report: residual, torques and contact forces over time."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np


def plot_optimization(path: str | os.PathLike[str], times_s: np.ndarray, root_residual: np.ndarray,
                      tau_Nm: np.ndarray, contact_forces_N: np.ndarray, correction_sq: np.ndarray,
                      *, title: str = "") -> Path:
    """Write a four-panel PNG (atomically) of an optimization result.

    Args:
        path: Output ``.png``.
        times_s: (F,) frame times, s.
        root_residual: (F, 6) root residual force (N) and torque (N m).
        tau_Nm: (F, nv) joint torques, N m.
        contact_forces_N: (F, P, 3) contact forces, N.
        correction_sq: (I,) sum of squared unrelaxed corrections per iteration.
        title: Figure title.

    Returns:
        The written path.
    """
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(11, 7), constrained_layout=True)
    ax = axes[0, 0]
    ax.plot(times_s, np.linalg.norm(root_residual[:, :3], axis=1), label="force (N)")
    ax.plot(times_s, np.linalg.norm(root_residual[:, 3:], axis=1), label="torque (N m)")
    ax.set(title="root residual (ghost) wrench", xlabel="t (s)")
    ax.legend()
    ax = axes[0, 1]
    ax.plot(times_s, np.abs(tau_Nm[:, 6:]), lw=0.7)
    ax.set(title="joint torques |tau| (N m)", xlabel="t (s)")
    ax = axes[1, 0]
    ax.plot(times_s, np.linalg.norm(contact_forces_N, axis=2).sum(axis=1), label="sum |f|")
    ax.set(title="ground contact force (N)", xlabel="t (s)")
    ax = axes[1, 1]
    ax.semilogy(np.arange(1, correction_sq.size + 1), np.maximum(correction_sq, 1e-300), marker="o", ms=3)
    ax.set(title="sum of squared corrections", xlabel="iteration")
    if title:
        fig.suptitle(title)
    path = Path(path).resolve()
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=".png", dir=path.parent)
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=90)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    finally:
        plt.close(fig)
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path
