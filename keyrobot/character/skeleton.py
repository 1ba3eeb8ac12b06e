"""The human skeleton: segments, scalar hinge DOFs, vectorised forward kinematics.

Frames. At the neutral pose (every DOF zero, root orientation identity) every segment
frame is parallel to the world: x forward, y to the character's left, z up; the
character stands upright, arms hanging at the sides, feet flat, facing +x.

DOFs. Every DOF is one scalar angle [rad]: a right-hand rotation about the x, y or z
axis of the joint frame. A joint with several DOFs composes them intrinsically in the
documented order (``order``), e.g. the hip ``"yxz"``: ``R = R_y(flex) R_x(abd) R_z(rot)``.
The BVH writer declares exactly that channel order, so a value in the motion file in
radians is the BVH channel in degrees (after the z-up to y-up axis renaming, which
preserves signs). Signs follow the axes, not anatomy; see docs/method.md for the
table. In short: ``*_flex`` of spine, chest, neck positive = bending forward;
``l_hip_flex`` and ``*_sho_flex`` negative = flexion (limb forward); ``*_knee`` positive
= flexion; ``*_elbow`` negative = flexion; ``*_ank_flex`` positive = plantar flexion
(toes down); ``*_toe`` negative = toes bent up.

Segments (18) and their joints (joint name -> DOFs, order)::

    pelvis      root, 6 DOF (root_position, root_orientation)
    abdomen     spine       spine_flex(y) spine_lat(x) spine_rot(z)      "yxz"
    thorax      chest       chest_flex chest_lat chest_rot               "yxz"
    head        neck        neck_flex neck_lat neck_rot                  "yxz"
    l_upperarm  l_shoulder  l_sho_flex(y) l_sho_abd(x) l_sho_rot(z)      "yxz"
    l_forearm   l_elbow     l_elbow(y)                                   "y"
    l_hand      l_wrist     l_wri_dev(y) l_wri_flex(x)                   "yx"
    l_thigh     l_hip       l_hip_flex(y) l_hip_abd(x) l_hip_rot(z)      "yxz"
    l_shank     l_knee      l_knee(y)                                    "y"
    l_foot      l_ankle     l_ank_flex(y) l_ank_inv(x)                   "yx"
    l_toes      l_toe       l_toe(y)                                     "y"
    (r_* likewise)

The root (``root_position``) is the midpoint of the two hip joint centres.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any, NamedTuple

import numpy as np

from keyrobot.character.anthropometry import (
    BODY_MASS_INDEX,
    DEFAULT_HEIGHT,
    dimensions,
)
from keyrobot.character.body import MODEL, CharacterBody, body_from_metadata
from keyrobot.character.rotations import quat_to_matrix
from keyrobot.character.segments import Segment, build_segments, joint_limit
from keyrobot.errors import InputError

__all__ = ["CONTACT_EFFECTORS", "EFFECTOR_NAMES", "Frame", "Segment", "SegmentTransforms", "Skeleton"]

EFFECTOR_NAMES: tuple[str, ...] = (
    "l_foot", "r_foot", "l_hand", "r_hand", "pelvis", "head",
    "l_heel", "l_toe", "r_heel", "r_toe", "l_hip", "r_hip", "l_shoulder", "r_shoulder",
    "l_knee", "r_knee", "l_toe_tip", "r_toe_tip",
)  # fmt: skip
"""Every effector name ``effector_frames`` knows (docs/method.md describes each point)."""

CONTACT_EFFECTORS: tuple[str, ...] = ("l_foot", "r_foot", "l_hand", "r_hand", "pelvis", "l_knee", "r_knee")
"""Effectors that may make contact (docs/interfaces.md)."""

_HEIGHT_RANGE = (1.0, 2.5)


def _body_segments(body: CharacterBody) -> tuple[Segment, ...]:
    """The segment table of ``body.dims`` with the body's own segment masses and centres of mass."""
    segments = build_segments(body.dims)
    names = {s.name for s in segments}
    missing = sorted(names - set(body.segment_masses)) + sorted(names - set(body.segment_coms))
    if missing:
        raise InputError(f"character body lacks the mass or centre of mass of segments: {', '.join(missing)}")
    total = body.mass
    return tuple(
        replace(s, mass_fraction=body.segment_masses[s.name] / total, com=np.asarray(body.segment_coms[s.name], float),
                sequence=body.hip_sequence if s.name.endswith("_thigh") else s.sequence)
        for s in segments
    )  # fmt: skip


class SegmentTransforms(NamedTuple):
    """World transforms of every segment frame.

    positions: (T, S, 3) [m]; rotations: (T, S, 3, 3) segment-to-world.
    """

    names: tuple[str, ...]
    positions: np.ndarray
    rotations: np.ndarray


class Frame(NamedTuple):
    """A point with an orientation over time: position (T, 3) [m], rotation (T, 3, 3)."""

    position: np.ndarray
    rotation: np.ndarray


class Skeleton:
    """A human skeleton of given standing height; see the module docstring for frames and DOFs.

    Build with :meth:`from_height`. Attributes: ``height`` [m], ``mass`` [kg], ``dims``
    (:class:`Dimensions`), ``segments``, ``segment_names``, ``joint_names`` (the J scalar
    DOFs, in the motion file's column order), ``lower``/``upper`` (J,) joint limits [rad].
    """

    def __init__(
        self, height: float = DEFAULT_HEIGHT, mass: float | None = None, body: CharacterBody | None = None
    ) -> None:
        self.body = body
        if body is None:
            height = float(height)
            if not (_HEIGHT_RANGE[0] <= height <= _HEIGHT_RANGE[1]) or not np.isfinite(height):
                raise InputError(
                    f"character height {height} m is outside the allowed range "
                    f"[{_HEIGHT_RANGE[0]}, {_HEIGHT_RANGE[1]}] m"
                )
            self.height = height
            self.mass = float(mass) if mass is not None else BODY_MASS_INDEX * height**2
            self.dims = dimensions(height)
            self.segments = build_segments(self.dims)
        else:
            self.height = float(body.dims.height)
            self.mass = body.mass
            self.dims = body.dims
            self.segments = _body_segments(body)
        self.segment_names = tuple(s.name for s in self.segments)
        self.joint_names = tuple(dof for s in self.segments for dof in s.dofs)
        self._seg_index = {n: i for i, n in enumerate(self.segment_names)}
        self._joint_index = {n: i for i, n in enumerate(self.joint_names)}
        self._dof_slices: list[tuple[int, int]] = []
        k = 0
        for s in self.segments:
            self._dof_slices.append((k, k + len(s.dofs)))
            k += len(s.dofs)
        overrides = body.limits if body is not None else {}
        fixed = set(body.fixed) if body is not None else set()
        unknown = sorted((set(overrides) | fixed) - set(self.joint_names))
        if unknown:
            raise InputError(f"character body names unknown DOFs: {', '.join(unknown)}")
        limits = np.array([(0.0, 0.0) if n in fixed else overrides.get(n, joint_limit(n)) for n in self.joint_names])
        self.lower, self.upper = limits[:, 0], limits[:, 1]
        self.fixed = np.array([n in fixed for n in self.joint_names])
        """(J,) bool: DOFs the body lacks (a robot's spine, wrists, toes), held at zero."""
        self._mass_fractions = np.array([s.mass_fraction for s in self.segments])
        self._coms = np.array([s.com for s in self.segments])
        self._effectors = self._effector_table()
        self._prepare_tables()

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_height(cls, height: float = DEFAULT_HEIGHT) -> Skeleton:
        """Skeleton of standing height ``height`` [m] (1.0-2.5) with default proportions."""
        return cls(height)

    @classmethod
    def from_body(cls, body: CharacterBody) -> Skeleton:
        """Skeleton of a given body (a robot's proportions, masses and joint ranges)."""
        return cls(body=body)

    @classmethod
    def from_metadata(cls, character: dict[str, Any]) -> Skeleton:
        """Rebuild from a motion file's ``metadata["character"]`` (``{"height": h}``, plus ``body`` for a
        character planned on a robot's body)."""
        if not isinstance(character, dict) or "height" not in character:
            raise InputError("metadata 'character' must be a table with a 'height' [m]")
        if character.get("body") is not None:
            return cls(body=body_from_metadata(character["body"]))
        return cls(float(character["height"]))

    def fixed_in_robot(self, dof: str) -> bool:
        """True when the body this character models has no joint for ``dof`` although the character
        keeps it free for planning (a robot's shoulder axial rotation)."""
        return self.body is not None and dof in self.body.planning_only

    @property
    def rigid_feet(self) -> bool:
        """True when the toes are fixed (a robot's rigid sole): such a foot rests on a bar or a pedal with
        its sole centre, not on the ball of the foot."""
        return bool(self.fixed[self.joint_index("l_toe")] and self.fixed[self.joint_index("r_toe")])

    @property
    def robot(self) -> str | None:
        """Name of the robot whose body this character is, None for a human."""
        return None if self.body is None else self.body.robot

    def to_metadata(self) -> dict[str, Any]:
        """The ``metadata["character"]`` dict that rebuilds this skeleton."""
        out: dict[str, Any] = {"height": self.height, "mass": self.mass, "model": MODEL}
        if self.body is not None:
            out["body"] = self.body.to_metadata()
            out["robot"] = self.body.robot
        return out

    # ------------------------------------------------------------------ lookup
    def joint_index(self, name: str) -> int:
        """Column of DOF ``name`` in joint arrays."""
        try:
            return self._joint_index[name]
        except KeyError:
            raise InputError(f"unknown joint '{name}'; joints: {', '.join(self.joint_names)}") from None

    def segment_index(self, name: str) -> int:
        """Index of segment ``name``."""
        try:
            return self._seg_index[name]
        except KeyError:
            raise InputError(f"unknown segment '{name}'; segments: {', '.join(self.segment_names)}") from None

    def dof_slice(self, segment: str) -> slice:
        """Columns of the DOFs of the joint that moves ``segment``."""
        a, b = self._dof_slices[self.segment_index(segment)]
        return slice(a, b)

    @property
    def mass_fractions(self) -> np.ndarray:
        """(S,) segment mass fractions (de Leva), summing to 1."""
        return self._mass_fractions.copy()

    @property
    def com_offsets(self) -> np.ndarray:
        """(S, 3) [m] each segment's centre of mass in its own frame."""
        return self._coms.copy()

    @property
    def hip_sequence(self) -> str:
        """The hip's rotation axes from the pelvis outward (the thighs' composition order)."""
        return self.segments[self._seg_index["l_thigh"]].composition

    def neutral(self, frames: int = 1) -> np.ndarray:
        """Joint positions of the neutral pose, (frames, J) zeros."""
        return np.zeros((frames, len(self.joint_names)))

    # ------------------------------------------------------------------ kinematics
    def _prepare_tables(self) -> None:
        """Index tables that let FK run as a few batched numpy operations: every DOF's elementary rotation
        written into one table, each joint's rotation the product of its DOFs', and the tree walked level by
        level as 3x4 transforms times 4x4 joint transforms (rotation and offset in one product).

        The table's rows are in *slot order*: the joints grouped by DOF count, and within a group of joints with
        n DOFs, n blocks (every joint's first DOF in composition order, then every second, ...), so that each
        group's rotations are products of slices."""
        depth = [0] * len(self.segments)
        for i, seg in enumerate(self.segments):
            depth[i] = 0 if seg.parent < 0 else depth[seg.parent] + 1
        by_level = sorted(range(len(self.segments)), key=lambda i: depth[i])
        row = {seg: r for r, seg in enumerate(by_level)}
        slots: list[int] = []  # the DOF column of each slot
        self._groups = []  # (first slot, joints in the group, DOFs per joint, their segments, their level rows)
        for n in (3, 2, 1):
            segs = [i for i, seg in enumerate(self.segments) if len(seg.dofs) == n]
            if not segs:
                continue
            self._groups.append((len(slots), len(segs), n, np.array(segs), np.array([row[i] - 1 for i in segs])))
            for k in range(n):
                slots += [self._dof_slices[i][0] + self.segments[i].permutation[k] for i in segs]
        axes = ["xyz".index(a) for seg in self.segments for a in seg.order]
        # Elementary rotation of each slot (flattened 3x3): 1 on its axis, cos(q) at two entries, -sin/+sin at two.
        self._rot_const = np.zeros((len(slots), 9))
        cos_entries, sin_entries = [], []
        for k, dof in enumerate(slots):
            axis = axes[dof]
            i, j = [(1, 2), (2, 0), (0, 1)][axis]
            self._rot_const[k, 4 * axis] = 1.0
            cos_entries += [9 * k + 4 * i, 9 * k + 4 * j]
            sin_entries += [9 * k + 3 * i + j, 9 * k + 3 * j + i]
        self._rot_const = self._rot_const.reshape(-1)
        self._cos_entries, self._sin_entries = np.array(cos_entries), np.array(sin_entries)
        self._entry_dofs = np.repeat(np.array(slots, int), 2)
        self._sin_signs = np.tile([-1.0, 1.0], len(slots))
        # Tree levels: every segment of a level has its parent in an earlier level. The FK keeps the segments
        # in level order (each level one slice), with the parents' rows in that order.
        self._segment_rows = np.array([row[i] for i in range(len(self.segments))], int)
        self._levels = []
        for level in range(1, max(depth) + 1):
            rows = [r for r, seg in enumerate(by_level) if depth[seg] == level]
            parents = np.array([row[self.segments[by_level[r]].parent] for r in rows], int)
            self._levels.append((slice(rows[0], rows[-1] + 1), parents))
        # 4x4 joint transforms of the non-root segments in level order: offset column and bottom row fixed
        self._joint_template = np.zeros((len(self.segments) - 1, 4, 4))
        self._joint_template[:, :3, 3] = [self.segments[i].offset for i in by_level[1:]]
        self._joint_template[:, 3, 3] = 1.0

    def _joint_rotations(self, q: np.ndarray):
        """Per group of joints with the same DOF count: (segments, level rows, rotations (T, n, 3, 3)) of q (T, J)."""
        T = q.shape[0]
        E = np.empty((T, self._rot_const.size))
        E[:] = self._rot_const
        E[:, self._cos_entries] = np.cos(q)[:, self._entry_dofs]
        E[:, self._sin_entries] = np.sin(q)[:, self._entry_dofs] * self._sin_signs
        E = E.reshape(T, -1, 3, 3)
        out = []
        for first, count, n, segs, rows in self._groups:
            R = E[:, first : first + count]
            for k in range(1, n):
                R = R @ E[:, first + k * count : first + (k + 1) * count]
            out.append((segs, rows, R))
        return out

    def local_rotations(self, joint_positions: np.ndarray) -> np.ndarray:
        """Joint rotations in their parent frames: (T, J) [rad] -> (T, S, 3, 3) (root = identity)."""
        q = np.asarray(joint_positions, dtype=float)
        out = np.empty((q.shape[0], len(self.segments), 3, 3))
        out[:, 0] = np.eye(3)
        for segs, _, R in self._joint_rotations(q):
            out[:, segs] = R
        return out

    def _check(self, joint_positions, root_position, root_orientation):
        q, p = joint_positions, root_position
        if not (isinstance(q, np.ndarray) and q.ndim == 2 and q.dtype == float):  # (the planner's own arrays)
            q = np.atleast_2d(np.asarray(q, dtype=float))
        if not (isinstance(p, np.ndarray) and p.ndim == 2 and p.dtype == float):
            p = np.atleast_2d(np.asarray(p, dtype=float))
        r = np.asarray(root_orientation, dtype=float)
        R = r.reshape(-1, 3, 3) if r.shape[-2:] == (3, 3) else quat_to_matrix(np.atleast_2d(r))
        if q.shape[1] != len(self.joint_names):
            raise InputError(
                f"joint_positions has {q.shape[1]} columns, the skeleton has {len(self.joint_names)}"
            )
        if not (q.shape[0] == p.shape[0] == R.shape[0]) or p.shape[1] != 3:
            raise InputError(
                f"frame counts differ: joint_positions {q.shape}, root_position {p.shape}, root_orientation {r.shape}"
            )
        return q, p, R

    def forward_kinematics(
        self, joint_positions: np.ndarray, root_position: np.ndarray, root_orientation: np.ndarray
    ) -> SegmentTransforms:
        """World transform of every segment frame, vectorised over frames.

        joint_positions: (T, J) [rad]; root_position: (T, 3) [m]; root_orientation: (T, 4)
        w-first (or (T, 3, 3) matrices). Returns positions (T, S, 3), rotations (T, S, 3, 3).
        """
        q, p, R_root = self._check(joint_positions, root_position, root_orientation)
        T = q.shape[0]
        joints = np.empty((T, *self._joint_template.shape))
        joints[:] = self._joint_template
        for _, rows, R in self._joint_rotations(q):
            joints[:, rows, :3, :3] = R
        frames = np.empty((T, len(self.segments), 3, 4))  # [rotation | position], segments in level order
        frames[:, 0, :, :3], frames[:, 0, :, 3] = R_root, p
        for rows, parents in self._levels:
            np.matmul(frames[:, parents], joints[:, rows.start - 1 : rows.stop - 1], out=frames[:, rows])
        frames = frames[:, self._segment_rows]
        return SegmentTransforms(self.segment_names, frames[..., 3], frames[..., :3])

    def _effector_table(self) -> dict[str, tuple[int, np.ndarray]]:
        d = self.dims
        table: dict[str, tuple[int, np.ndarray]] = {}
        for side in "lr":
            foot = self._seg_index[f"{side}_foot"]
            table[f"{side}_foot"] = (foot, np.array([0.5 * (d.ball_front - d.heel_back), 0, -d.ankle_height]))
            table[f"{side}_heel"] = (foot, np.array([-d.heel_back, 0, -d.ankle_height]))
            table[f"{side}_toe"] = (foot, np.array([d.ball_front, 0, -d.ankle_height]))
            table[f"{side}_toe_tip"] = (self._seg_index[f"{side}_toes"], np.array([d.toe_length, 0, 0.0]))
            table[f"{side}_hand"] = (self._seg_index[f"{side}_hand"], np.array([0, 0, -d.palm]))
            table[f"{side}_hip"] = (self._seg_index[f"{side}_thigh"], np.zeros(3))
            table[f"{side}_knee"] = (self._seg_index[f"{side}_shank"], np.zeros(3))
            table[f"{side}_shoulder"] = (self._seg_index[f"{side}_upperarm"], np.zeros(3))
        table["pelvis"] = (0, np.array([-d.seat_back, 0, -d.seat_down]))
        table["head"] = (self._seg_index["head"], np.array([0.01 * d.height, 0, 0.5 * d.head]))
        return table

    def effector_point(self, name: str) -> tuple[str, np.ndarray]:
        """(segment name, point (3,) [m] in that segment's frame) of effector ``name``."""
        if name not in self._effectors:
            raise InputError(f"unknown effector '{name}'; effectors: {', '.join(EFFECTOR_NAMES)}")
        si, pt = self._effectors[name]
        return self.segment_names[si], pt.copy()

    def effector_frames(
        self,
        joint_positions: np.ndarray,
        root_position: np.ndarray,
        root_orientation: np.ndarray,
        names: tuple[str, ...] | list[str] | None = None,
        transforms: SegmentTransforms | None = None,
    ) -> dict[str, Frame]:
        """World position (T, 3) [m] and rotation (T, 3, 3) of effectors (default: all of EFFECTOR_NAMES).

        The rotation is that of the effector's segment (for a foot: x along the foot, z the
        sole's outward normal flipped, i.e. up when flat). Pass ``transforms`` from
        :meth:`forward_kinematics` to skip recomputing it.
        """
        if transforms is None:
            transforms = self.forward_kinematics(joint_positions, root_position, root_orientation)
        out: dict[str, Frame] = {}
        for name in names if names is not None else EFFECTOR_NAMES:
            if name not in self._effectors:
                raise InputError(f"unknown effector '{name}'; effectors: {', '.join(EFFECTOR_NAMES)}")
            si, pt = self._effectors[name]
            R = transforms.rotations[:, si]
            out[name] = Frame(transforms.positions[:, si] + R @ pt, R)
        return out

    def center_of_mass(
        self,
        joint_positions: np.ndarray,
        root_position: np.ndarray,
        root_orientation: np.ndarray,
        transforms: SegmentTransforms | None = None,
    ) -> np.ndarray:
        """Whole-body centre of mass (T, 3) [m] from the de Leva segment masses."""
        if transforms is None:
            transforms = self.forward_kinematics(joint_positions, root_position, root_orientation)
        seg_com = transforms.positions + np.einsum("tsij,sj->tsi", transforms.rotations, self._coms)
        return np.einsum("tsi,s->ti", seg_com, self._mass_fractions) / self._mass_fractions.sum()
