"""PNG plots of a dry-run: joint positions against limits, torques against limits, balance margin over time."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from keyrobot.plotting import Curve, Guide, pyplot, save_figure, strip_chart
from keyrobot.safety.checks.balance import balance_series

if TYPE_CHECKING:
    from keyrobot.safety.api import DryRun


def write_plots(run: DryRun, folder: str | Path) -> list[Path]:
    """Write ``joints.png``, ``torques.png`` and ``balance.png`` into ``folder``; returns their paths."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    ctx, cfg, t = run.context, run.config, run.trace.t
    names = run.scene.joint_names
    limit = np.full(len(names), run.thresholds.max_torque)
    continuous = np.full(len(names), run.thresholds.continuous_torque)
    paths = [
        strip_chart(folder / "joints.png", t, names, cfg.lower, cfg.upper,
                    [Curve(ctx.q, "simulated"), Curve(run.trace.ctrl, "goal", "tab:orange", 0.8, "--")],
                    "joint positions vs configured limits; 0 s = first frame", "rad"),
        strip_chart(folder / "torques.png", t, names, -limit, limit, [Curve(ctx.tau, "actuator torque")],
                    "actuator torque vs max_torque", "N m",
                    [Guide(continuous, "continuous rating", "tab:orange", ":"), Guide(-continuous, "", "tab:orange", ":")]),
    ]  # fmt: skip

    plt = pyplot()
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
    paths.append(save_figure(fig, folder / "balance.png"))
    return paths
