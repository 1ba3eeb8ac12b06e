"""Joint strip charts: every joint in one band of one axes, the band's edges its limits (matplotlib, Agg).

One axes with a line collection renders in about 0.1 s where a 20-panel grid of subplots takes 1.5-2.5 s
(matplotlib builds ticks and text per axes); the retarget and the dry-run each write two or three of them.
A band spans a joint's [lower, upper] range, so a curve touching a band's edge is at its limit whatever its
unit, and the range itself is printed beside the band.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

BAND_GAP = 0.3  # empty space between two bands, in band heights


@dataclass(frozen=True)
class Curve:
    """One series per joint (shape (T, J)), drawn in every band with one style."""

    values: np.ndarray
    label: str
    color: str = "tab:blue"
    width: float = 1.0
    style: str = "-"


@dataclass(frozen=True)
class Guide:
    """A level per joint (shape (J,)) drawn across its band, e.g. a margin inside the limits."""

    levels: np.ndarray
    label: str
    color: str = "tab:red"
    style: str = "--"


def pyplot():
    """matplotlib's pyplot on the Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def strip_chart(
    path: str | Path,
    times: np.ndarray,
    names: Sequence[str],
    lower: np.ndarray,
    upper: np.ndarray,
    curves: Sequence[Curve],
    title: str,
    unit: str,
    guides: Sequence[Guide] = (),
) -> Path:
    """Write a PNG with one band per joint, scaled so the band's bottom is ``lower`` and its top ``upper``."""
    from matplotlib.collections import LineCollection

    plt = pyplot()
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    span = np.where(upper - lower > 1e-12, upper - lower, 1.0)
    count = len(names)
    base = (count - 1 - np.arange(count)) * (1.0 + BAND_GAP)  # first joint on top

    def placed(values: np.ndarray) -> np.ndarray:
        return (np.asarray(values, float) - lower) / span + base

    fig, ax = plt.subplots(figsize=(11, 0.42 * count + 1.4))
    t = np.asarray(times, float)
    for curve in curves:
        y = placed(curve.values)  # (T, J)
        segments = np.stack([np.broadcast_to(t[:, None], y.shape), y], axis=-1).transpose(1, 0, 2)
        ax.add_collection(LineCollection(segments, colors=curve.color, linewidths=curve.width,
                                         linestyles=curve.style, label=curve.label))  # fmt: skip
    ax.hlines(np.r_[base, base + 1.0], t[0], t[-1], colors="tab:red", linewidths=0.7, label="limits")
    for guide in guides:
        ax.hlines(placed(guide.levels), t[0], t[-1], colors=guide.color, linewidths=0.6,
                  linestyles=guide.style, label=guide.label)  # fmt: skip
    ax.set_yticks(base + 0.5, list(names), fontsize=7)
    for j in range(count):
        ax.text(1.003, base[j] + 0.5, f"{lower[j]:+.2f}..{upper[j]:+.2f}", transform=ax.get_yaxis_transform(),
                fontsize=6, va="center", color="0.35")  # fmt: skip
    ax.set_xlim(t[0], t[-1] if t[-1] > t[0] else t[0] + 1.0)
    ax.set_ylim(-BAND_GAP, base[0] + 1.0 + BAND_GAP)
    ax.set_xlabel("time [s]")
    ax.set_title(f"{title} (each band: lower to upper, {unit})", fontsize=9)
    ax.legend(fontsize=7, loc="upper right", bbox_to_anchor=(1.0, 1.0 + 0.6 / (0.42 * count + 1.4)), ncol=4,
              frameon=False)  # fmt: skip
    fig.subplots_adjust(left=0.13, right=0.9, bottom=0.35 / (0.42 * count + 1.4) + 0.02, top=0.95)
    return save_figure(fig, path)


def save_figure(fig, path: str | Path, dpi: int = 80) -> Path:
    """Save ``fig`` as PNG at ``path`` atomically (a temporary file beside it, then renamed) and close it."""
    plt = pyplot()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".png", dir=path.parent)
    os.close(handle)
    try:
        fig.savefig(tmp, dpi=dpi, format="png")
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    finally:
        plt.close(fig)
    return path
