"""BVH export (and a small reader used by the tests) of character motions.

BVH is y-up; our world is z-up facing +x. The axes are renamed, which keeps every sign:
BVH X = our y (left), BVH Y = our z (up), BVH Z = our x (forward): the character faces +Z.
Lengths are written in metres (Blender: import with scale 1.0 for metres).

Channels: the ROOT has ``Xposition Yposition Zposition Yrotation Xrotation Zrotation``
(= our yaw about z, then pitch about y, then roll about x). Every JOINT has three rotation
channels: its DOFs first, in the skeleton's documented Euler order, then the missing axes
(always 0). A DOF's value in the motion file [rad] is therefore exactly its BVH channel [deg].
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

from keyrobot.character.rotations import matrix_to_euler, quat_to_matrix
from keyrobot.character.skeleton import Skeleton

_TO_BVH = {"x": "Z", "y": "X", "z": "Y"}


def _vec(v: np.ndarray) -> str:
    """Our (x, y, z) as BVH (X, Y, Z) = (y, z, x)."""
    return f"{v[1]:.6f} {v[2]:.6f} {v[0]:.6f}"


def joint_channel_order(order: str) -> str:
    """Our axes of one joint: its DOF order then the missing axes (e.g. ``"y"`` -> ``"yxz"``)."""
    return order + "".join(a for a in "yxz" if a not in order)


def _end_site(skeleton: Skeleton, name: str) -> np.ndarray | None:
    d = skeleton.dims
    if name == "head":
        return np.array([0.0, 0.0, d.head])
    if name.endswith("_hand"):
        return np.array([0.0, 0.0, -d.hand])
    if name.endswith("_toes"):
        return np.array([d.toe_length, 0.0, 0.0])
    return None


def bvh_text(skeleton: Skeleton, joint_positions: np.ndarray, root_position: np.ndarray,
             root_orientation: np.ndarray, frame_time: float) -> str:  # fmt: skip
    """The whole BVH file as text. joint_positions (T,J) [rad]; root_position (T,3) [m]; quats (T,4)."""
    segs = skeleton.segments
    children: dict[int, list[int]] = {i: [] for i in range(len(segs))}
    for i, s in enumerate(segs):
        if s.parent >= 0:
            children[s.parent].append(i)
    lines = ["HIERARCHY"]

    def emit(i: int, depth: int) -> None:
        pad = "  " * depth
        s = segs[i]
        if s.parent < 0:
            lines.append(f"{pad}ROOT {s.name}")
            lines.append(pad + "{")
            lines.append(f"{pad}  OFFSET 0.000000 0.000000 0.000000")
            lines.append(f"{pad}  CHANNELS 6 Xposition Yposition Zposition Yrotation Xrotation Zrotation")
        else:
            lines.append(f"{pad}JOINT {s.name}")
            lines.append(pad + "{")
            lines.append(f"{pad}  OFFSET {_vec(s.offset)}")
            names = " ".join(f"{_TO_BVH[a]}rotation" for a in joint_channel_order(s.composition))
            lines.append(f"{pad}  CHANNELS 3 {names}")
        for c in children[i]:
            emit(c, depth + 1)
        end = _end_site(skeleton, s.name)
        if end is not None and not children[i]:
            lines.append(f"{pad}  End Site")
            lines.append(pad + "  {")
            lines.append(f"{pad}    OFFSET {_vec(end)}")
            lines.append(pad + "  }")
        lines.append(pad + "}")

    emit(0, 0)
    q = np.asarray(joint_positions, float)
    T = q.shape[0]
    cols = [np.asarray(root_position, float)[:, [1, 2, 0]]]
    root_euler = matrix_to_euler(quat_to_matrix(root_orientation), "zyx")  # yaw, pitch, roll
    cols.append(np.degrees(np.unwrap(root_euler, axis=0)))
    for s in segs:
        if s.parent < 0:
            continue
        sl = skeleton.dof_slice(s.name)
        block = np.zeros((T, 3))  # the channels in composition order (a robot's hip: yaw, roll, pitch)
        block[:, : sl.stop - sl.start] = np.degrees(q[:, [sl.start + k for k in s.permutation]])
        cols.append(block)
    data = np.concatenate(cols, axis=1)
    lines += ["MOTION", f"Frames: {T}", f"Frame Time: {frame_time:.6f}"]
    lines += [" ".join(f"{v:.6f}" for v in row) for row in data]
    return "\n".join(lines) + "\n"


def write_bvh(path: str | Path, skeleton: Skeleton, joint_positions: np.ndarray, root_position: np.ndarray,
              root_orientation: np.ndarray, frame_time: float) -> Path:  # fmt: skip
    """Write a BVH file atomically (temporary file in the same folder, then rename)."""
    path = Path(path)
    text = bvh_text(skeleton, joint_positions, root_position, root_orientation, frame_time)
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".bvh", dir=path.parent)
    try:
        with os.fdopen(handle, "w") as stream:
            stream.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def read_bvh(path: str | Path) -> dict:
    """Parse a BVH file: ``{"joints": [(name, parent, offset (3,), channels)], "frames": (T, C),
    "frame_time": s}``. Enough for round-trip tests; not a general BVH reader."""
    tokens = Path(path).read_text().split()
    i = 0
    joints: list[tuple[str, int, np.ndarray, list[str]]] = []
    stack: list[int] = []
    if tokens[i] != "HIERARCHY":
        raise ValueError("not a BVH file: no HIERARCHY")
    i += 1
    while tokens[i] != "MOTION":
        tok = tokens[i]
        if tok in ("ROOT", "JOINT"):
            joints.append((tokens[i + 1], stack[-1] if stack else -1, np.zeros(3), []))
            i += 2
        elif tok == "End":
            joints.append(("End Site", stack[-1], np.zeros(3), []))
            i += 2
        elif tok == "{":
            stack.append(len(joints) - 1)
            i += 1
        elif tok == "}":
            stack.pop()
            i += 1
        elif tok == "OFFSET":
            joints[stack[-1]][2][:] = [float(v) for v in tokens[i + 1 : i + 4]]
            i += 4
        elif tok == "CHANNELS":
            n = int(tokens[i + 1])
            joints[stack[-1]][3].extend(tokens[i + 2 : i + 2 + n])
            i += 2 + n
        else:
            raise ValueError(f"unexpected BVH token {tok!r}")
    frames = int(tokens[i + 2])
    frame_time = float(tokens[i + 5])
    values = np.array(tokens[i + 6 :], dtype=float)
    n_channels = sum(len(j[3]) for j in joints)
    if values.size != frames * n_channels:
        raise ValueError(f"BVH has {values.size} values, expected {frames} x {n_channels}")
    return {"joints": joints, "frames": values.reshape(frames, n_channels), "frame_time": frame_time}
