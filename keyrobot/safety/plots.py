"""PNG plots of a dry-run: joint positions against limits, torques against limits, balance margin over time."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from keyrobot.safety.checks.balance import balance_series

if TYPE_CHECKING:
    from keyrobot.safety.api import DryRun


def _grid(count: int):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = 4
    rows = int(np.ceil(count / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 2.2 * rows), sharex=True, squeeze=False)
    for ax in axes.flat[count:]:
        ax.set_visible(False)
    return plt, fig, axes.flat


def write_plots(run: DryRun, folder: str | Path) -> list[Path]:
    """Write ``joints.png``, ``torques.png`` and ``balance.png`` into ``folder``; returns their paths."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    ctx, cfg, t = run.context, run.config, run.trace.t
    names = run.scene.joint_names
    paths = []

    plt, fig, axes = _grid(len(names))
    for j, ax in enumerate(axes):
        if j >= len(names):
            break
        ax.plot(t, ctx.q[:, j], lw=1, label="simulated")
        ax.plot(t, run.trace.ctrl[:, j], lw=0.8, ls="--", label="goal")
        ax.axhline(cfg.lower[j], color="r", lw=0.8)
        ax.axhline(cfg.upper[j], color="r", lw=0.8)
        ax.set_title(f"{names[j]} [rad]", fontsize=8)
        ax.tick_params(labelsize=7)
    axes[0].legend(fontsize=6)
    fig.suptitle("joint positions vs configured limits (red); time [s], 0 = first frame")
    fig.tight_layout()
    paths.append(folder / "joints.png")
    fig.savefig(paths[-1], dpi=80)
    plt.close(fig)

    plt, fig, axes = _grid(len(names))
    for j, ax in enumerate(axes):
        if j >= len(names):
            break
        ax.plot(t, ctx.tau[:, j], lw=1)
        for sign in (-1, 1):
            ax.axhline(sign * run.thresholds.max_torque, color="r", lw=0.8)
            ax.axhline(sign * run.thresholds.continuous_torque, color="orange", lw=0.6, ls=":")
        ax.set_title(f"{names[j]} [N m]", fontsize=8)
        ax.tick_params(labelsize=7)
    fig.suptitle("actuator torque vs max_torque (red) and continuous rating (orange)")
    fig.tight_layout()
    paths.append(folder / "torques.png")
    fig.savefig(paths[-1], dpi=80)
    plt.close(fig)

    series = balance_series(ctx)
    fig, ax = plt.subplots(figsize=(9, 3.5))
    if len(series.rows):
        # no support at all is -1 m: clipped so the interesting range stays readable
        ax.plot(t[series.rows], series.com.clip(min=-0.1), ".", ms=2, label="CoM margin")
        cop = np.where(np.isfinite(series.cop), series.cop, np.nan).clip(min=-0.1)
        ax.plot(t[series.rows], cop, ".", ms=2, label="CoP margin")
    ax.axhline(run.thresholds.balance_margin, color="r", lw=0.8, label="threshold")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("margin inside support polygon [m]")
    ax.set_title("balance margin, every command period (multi-contact phases: CoP only)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    paths.append(folder / "balance.png")
    fig.savefig(paths[-1], dpi=80)
    plt.close(fig)
    return paths
