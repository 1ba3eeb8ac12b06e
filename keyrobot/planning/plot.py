"""PNG of a synthesis: the key-poses as stick figures in the scene, and the joint curves."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from keyrobot.character.rotations import quat_to_matrix
from keyrobot.plotting import pyplot, save_figure
from keyrobot.scene.base import Geom

_CURVES = ("l_hip_flex", "l_knee", "l_ank_flex", "r_hip_flex", "r_knee", "r_ank_flex", "spine_flex",
           "l_sho_flex", "r_sho_flex", "l_elbow")  # fmt: skip


def _draw_geom(ax, g: Geom) -> None:
    """Wire outline of a geom projected on the 3-D axes (boxes as edges, others as their axis)."""
    R = quat_to_matrix(np.asarray(g.quat))
    if g.type == "box":
        h = np.asarray(g.size)
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * h
        pts = corners @ R.T + g.pos
        for i in range(8):
            for j in range(i + 1, 8):
                if np.sum(corners[i] != corners[j]) == 1:
                    ax.plot(*pts[[i, j]].T, color="0.55", lw=0.8)
    elif g.type == "cylinder" and g.size[0] > 4 * g.size[1]:  # a disc (wheel): its rim
        r = g.size[0]
        a = np.linspace(0, 2 * np.pi, 33)
        rim = np.stack([r * np.cos(a), r * np.sin(a), 0 * a], 1) @ R.T + g.pos
        ax.plot(*rim.T, color="0.55", lw=1.0)
    else:
        r, hl = g.size
        ends = np.array([[0, 0, -hl], [0, 0, hl]]) @ R.T + g.pos
        ax.plot(*ends.T, color="0.55", lw=max(1.0, min(6.0, 120 * r)))


def plot_synthesis(result, path: str | Path) -> Path:
    """Write the figure of a :class:`~keyrobot.planning.synthesize.Synthesis` to ``path`` (atomic)."""
    plt = pyplot()
    skeleton, m, kps = result.skeleton, result.motion, result.keyposes
    fig = plt.figure(figsize=(14, 6.5))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    for g in result.scenario.scene.geoms():
        _draw_geom(ax, g)
    q = np.stack([kp.q for kp in kps])
    tf = skeleton.forward_kinematics(q, np.stack([kp.root for kp in kps]), np.stack([kp.R_root for kp in kps]))
    colors = plt.cm.viridis(np.linspace(0, 1, len(kps)))
    for k, kp in enumerate(kps):
        P = tf.positions[k]
        for i, seg in enumerate(skeleton.segments):
            if seg.parent >= 0:
                ax.plot(*P[[seg.parent, i]].T, color=colors[k], lw=1.6)
        ax.scatter(*kp.com, color=colors[k], s=12, marker="x")
    lo = np.min(tf.positions.reshape(-1, 3), axis=0)
    hi = np.max(tf.positions.reshape(-1, 3), axis=0)
    c, r = 0.5 * (lo + hi), 0.55 * float(np.max(hi - lo))
    ax.set_xlim(c[0] - r, c[0] + r)
    ax.set_ylim(c[1] - r, c[1] + r)
    ax.set_zlim(0.0, 2 * r)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title(f"{result.scenario.name}: {len(kps)} key-poses (dark = first, x = CoM)")
    ax2 = fig.add_subplot(1, 2, 2)
    for name in _CURVES:
        ax2.plot(m.times, np.degrees(m.joint_positions[:, skeleton.joint_index(name)]), label=name, lw=1.2)
    for kp in kps:
        ax2.axvline(kp.time, color="0.8", lw=0.8, zorder=0)
        ax2.text(kp.time, 0.0, kp.name[:4], rotation=90, fontsize=6, color="0.4")
    ax2.set_xlabel("time [s]")
    ax2.set_ylabel("joint angle [deg]")
    ax2.legend(fontsize=7, ncol=2, loc="best")
    ax2.set_title("joint curves (vertical lines: key-poses)")
    fig.tight_layout()
    return save_figure(fig, path, dpi=110)
