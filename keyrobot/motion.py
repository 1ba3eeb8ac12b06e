"""The motion file shared by every stage: one ``.npz`` format for character and robot motions.

A motion is a sampled trajectory: joint positions (rad), the root pose (m, unit
quaternion w-first) and, per frame, which effector touches which target.
Provenance and stage metadata travel as JSON strings inside the archive, so a
file is self-describing and is never unpickled. ``load_motion`` rejects anything
that does not follow the schema, with a message naming the file and the field.
"""

from __future__ import annotations

import io
import json
import os
import tempfile
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, BinaryIO, Literal

import numpy as np

from keyrobot.errors import MotionFormatError
from keyrobot.hashing import sha256_file  # re-exported: stages import it from here

SCHEMA_VERSION = 1
KINDS = ("character", "robot")
MotionKind = Literal["character", "robot"]

_ARRAY_FIELDS = ("times", "joint_positions", "root_position", "root_orientation", "contact_targets")
_NAME_FIELDS = ("joint_names", "contact_names", "target_names")
_JSON_FIELDS = ("provenance", "metadata")
_SCALAR_FIELDS = ("schema_version", "kind", "fps")
_ALL_FIELDS = frozenset(_ARRAY_FIELDS + _NAME_FIELDS + _JSON_FIELDS + _SCALAR_FIELDS)
_QUAT_NORM_TOLERANCE = 1e-6


@dataclass
class Motion:
    """A sampled motion. Shapes: T frames, J joints, C contact effectors.

    Attributes:
        kind: ``"character"`` (from synth) or ``"robot"`` (from retarget).
        fps: nominal frame rate [Hz].
        joint_names: J unique joint names, in the column order of ``joint_positions``.
        times: (T,) strictly increasing sample times [s].
        joint_positions: (T, J) joint angles [rad].
        root_position: (T, 3) root origin in the world, z up [m].
        root_orientation: (T, 4) root orientation, unit quaternion (w, x, y, z).
        contact_names: C effector names (``l_foot``, ``pelvis``, ...).
        target_names: K contact target names (``ground``, ``chair.seat``, ...).
        contact_targets: (T, C) index into ``target_names``; -1 means not in contact.
        provenance: JSON-serialisable record of where the motion came from.
        metadata: JSON-serialisable stage data (scene, key-poses, character, robot, ...).
    """

    kind: MotionKind
    fps: float
    joint_names: tuple[str, ...]
    times: np.ndarray
    joint_positions: np.ndarray
    root_position: np.ndarray
    root_orientation: np.ndarray
    contact_names: tuple[str, ...] = ()
    target_names: tuple[str, ...] = ()
    contact_targets: np.ndarray = None  # type: ignore[assignment]  # None: no contacts, filled in __post_init__
    provenance: dict[str, Any] = field(default_factory=dict)
    metadata: dict[str, Any] = field(default_factory=dict)
    schema_version: int = SCHEMA_VERSION

    def __post_init__(self) -> None:
        self.joint_names = tuple(self.joint_names)
        self.contact_names = tuple(self.contact_names)
        self.target_names = tuple(self.target_names)
        self.times = np.asarray(self.times, dtype=np.float64)
        self.joint_positions = np.asarray(self.joint_positions, dtype=np.float64)
        self.root_position = np.asarray(self.root_position, dtype=np.float64)
        self.root_orientation = np.asarray(self.root_orientation, dtype=np.float64)
        if self.contact_targets is None:
            self.contact_targets = np.full((self.times.shape[0], len(self.contact_names)), -1, np.int32)
        self.contact_targets = np.asarray(self.contact_targets, dtype=np.int32)
        validate_motion(self)

    @property
    def num_frames(self) -> int:
        """Number of frames T."""
        return int(self.times.shape[0])

    @property
    def duration(self) -> float:
        """Time from the first to the last frame [s]."""
        return float(self.times[-1] - self.times[0])

    def in_contact(self, effector: str) -> np.ndarray:
        """(T,) bool: frames where ``effector`` touches any target."""
        return self.contact_targets[:, self._contact_index(effector)] >= 0

    def contact_target_of(self, effector: str) -> list[str | None]:
        """Per frame, the target name ``effector`` touches, or None."""
        column = self.contact_targets[:, self._contact_index(effector)]
        return [self.target_names[i] if i >= 0 else None for i in column]

    def joint_index(self, name: str) -> int:
        """Column of joint ``name`` in ``joint_positions``."""
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise MotionFormatError(
                f"joint '{name}' not in the motion; it has: {', '.join(self.joint_names)}"
            ) from None

    def _contact_index(self, effector: str) -> int:
        try:
            return self.contact_names.index(effector)
        except ValueError:
            raise MotionFormatError(
                f"effector '{effector}' not in the motion; it has: {', '.join(self.contact_names) or 'none'}"
            ) from None


def _fail(source: str, field_name: str, problem: str) -> MotionFormatError:
    return MotionFormatError(f"{source}: field '{field_name}': {problem}")


def validate_motion(motion: Motion, source: str = "motion") -> None:
    """Raise ``MotionFormatError`` unless every field follows the schema."""
    if motion.schema_version != SCHEMA_VERSION:
        raise _fail(
            source, "schema_version", f"is {motion.schema_version}, this keyrobot reads {SCHEMA_VERSION}"
        )
    if motion.kind not in KINDS:
        raise _fail(source, "kind", f"is '{motion.kind}', allowed: {', '.join(KINDS)}")
    if not (np.isfinite(motion.fps) and motion.fps > 0):
        raise _fail(source, "fps", f"is {motion.fps}, must be a finite number > 0")
    for name in _NAME_FIELDS:
        names = getattr(motion, name)
        if len(set(names)) != len(names) or any(not isinstance(n, str) or not n for n in names):
            raise _fail(source, name, "must be unique, non-empty strings")
    num_frames = motion.times.shape[0] if motion.times.ndim == 1 else -1
    if num_frames < 1:
        raise _fail(source, "times", f"must have shape (T,) with T >= 1, got {motion.times.shape}")
    expected = {
        "joint_positions": (num_frames, len(motion.joint_names)),
        "root_position": (num_frames, 3),
        "root_orientation": (num_frames, 4),
        "contact_targets": (num_frames, len(motion.contact_names)),
    }
    for name, shape in expected.items():
        actual = getattr(motion, name).shape
        if actual != shape:
            raise _fail(source, name, f"has shape {actual}, expected {shape} (T frames, from 'times')")
    for name in ("times", "joint_positions", "root_position", "root_orientation"):
        values = getattr(motion, name)
        if not np.all(np.isfinite(values)):
            bad = np.argwhere(~np.isfinite(values))[0]
            raise _fail(source, name, f"has a non-finite value at index {tuple(int(i) for i in bad)}")
    if num_frames > 1 and np.any(np.diff(motion.times) <= 0):
        frame = int(np.argmax(np.diff(motion.times) <= 0)) + 1
        raise _fail(
            source, "times", f"must be strictly increasing; frame {frame} is not after frame {frame - 1}"
        )
    norms = np.linalg.norm(motion.root_orientation, axis=1)
    if np.any(np.abs(norms - 1.0) > _QUAT_NORM_TOLERANCE):
        frame = int(np.argmax(np.abs(norms - 1.0)))
        raise _fail(
            source, "root_orientation", f"frame {frame} is not a unit quaternion (norm {norms[frame]:.6f})"
        )
    targets = motion.contact_targets
    if targets.size and (targets.min() < -1 or targets.max() >= len(motion.target_names)):
        raise _fail(
            source,
            "contact_targets",
            f"values must lie in -1..{len(motion.target_names) - 1} (index into target_names)",
        )
    for name in _JSON_FIELDS:
        if not isinstance(getattr(motion, name), dict):
            raise _fail(source, name, "must be a JSON object (dict)")


def new_provenance(inputs: Mapping[str, str | Path] | None = None, **extra: Any) -> dict[str, Any]:
    """A provenance record: tool version, UTC time, SHA-256 of each input file, and ``extra``."""
    from keyrobot import __version__

    record: dict[str, Any] = {
        "tool_version": __version__,
        "created": datetime.now(UTC).isoformat(timespec="seconds"),
        "inputs": {str(p): sha256_file(p) for p in (inputs or {}).values()},
    }
    record.update(extra)
    return record


def save_motion(motion: Motion, path: str | Path) -> Path:
    """Validate and write ``motion`` to ``path`` (.npz) atomically; returns the path.

    The file is written to a temporary name in the same folder and renamed, so
    a failure never leaves a half-written motion behind.
    """
    validate_motion(motion)
    path = Path(path)
    arrays: dict[str, Any] = {
        "schema_version": np.asarray(motion.schema_version, dtype=np.int64),
        "kind": np.asarray(motion.kind),
        "fps": np.asarray(motion.fps, dtype=np.float64),
    }
    for name in _ARRAY_FIELDS:
        arrays[name] = getattr(motion, name)
    for name in _NAME_FIELDS:
        arrays[name] = np.asarray(getattr(motion, name), dtype=np.str_).reshape(-1)
    for name in _JSON_FIELDS:
        arrays[name] = np.asarray(json.dumps(getattr(motion, name), sort_keys=True, allow_nan=False))
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".npz", dir=path.parent)
    try:
        with os.fdopen(handle, "wb") as stream:
            np.savez_compressed(stream, **arrays)
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
    return path


MAX_ARCHIVE_BYTES = 1 << 30  # uncompressed: an hour of 20 joints at 1 kHz is about 0.6 GB


def _read_archive(path: Path | BinaryIO, source: str) -> dict[str, np.ndarray]:
    """Every array of a ``.npz``, or ``MotionFormatError``: whatever a damaged or foreign archive raises
    (``BadZipFile``, ``NotImplementedError`` for an unknown compression, ``zlib.error``, an encrypted
    member's ``RuntimeError``, a truncated array's ``ValueError``) is a file that is not a motion.
    Sizes are checked before anything is inflated, so a zip bomb is refused, not allocated. ``path`` may
    also be an open binary file (bytes already read, in a ``BytesIO``)."""
    try:
        with zipfile.ZipFile(path) as archive:
            size = sum(member.file_size for member in archive.infolist())
        if not isinstance(path, Path):
            path.seek(0)
        if size > MAX_ARCHIVE_BYTES:
            raise MotionFormatError(
                f"{source}: the archive inflates to {size / 2**20:.0f} MiB, more than the "
                f"{MAX_ARCHIVE_BYTES / 2**20:.0f} MiB a motion file may hold"
            )
        with np.load(path, allow_pickle=False) as archive:
            return {name: archive[name] for name in archive.files}
    except MotionFormatError:
        raise
    except Exception as error:  # any failure to read the archive means the same
        reason = f"{type(error).__name__}: {error}" if str(error) else type(error).__name__
        raise MotionFormatError(f"{source}: not a readable motion .npz file ({reason})") from None


def load_motion(path: str | Path, kind: MotionKind | None = None, *, data: bytes | None = None) -> Motion:
    """Read and validate a motion file; with ``kind``, also require that kind.

    With ``data`` the motion is parsed from those bytes (the file's content read once by the caller,
    e.g. the bytes the playback gate hashed) and ``path`` only names it in messages.
    """
    path = Path(path)
    source = str(path)
    if data is None and not path.is_file():
        raise MotionFormatError(f"{source}: no such motion file")
    contents = _read_archive(io.BytesIO(data) if data is not None else path, source)
    missing = sorted(set(_ALL_FIELDS) - set(contents))
    if missing:
        raise MotionFormatError(
            f"{source}: missing field(s) {', '.join(missing)}: not a keyrobot motion file"
        )
    unknown = sorted(set(contents) - set(_ALL_FIELDS))
    if unknown:
        raise MotionFormatError(f"{source}: unknown field(s) {', '.join(unknown)}")
    try:
        schema_version = int(contents["schema_version"])
        if schema_version != SCHEMA_VERSION:
            raise _fail(
                source, "schema_version", f"is {schema_version}, this keyrobot reads {SCHEMA_VERSION}"
            )
        json_values = {name: json.loads(str(contents[name])) for name in _JSON_FIELDS}
        for name in _ARRAY_FIELDS:
            if not np.issubdtype(contents[name].dtype, np.number):
                raise _fail(source, name, f"must be numeric, got dtype {contents[name].dtype}")
        motion = Motion(
            kind=str(contents["kind"]),  # type: ignore[arg-type]
            fps=float(contents["fps"]),
            joint_names=tuple(str(n) for n in contents["joint_names"]),
            times=contents["times"],
            joint_positions=contents["joint_positions"],
            root_position=contents["root_position"],
            root_orientation=contents["root_orientation"],
            contact_names=tuple(str(n) for n in contents["contact_names"]),
            target_names=tuple(str(n) for n in contents["target_names"]),
            contact_targets=contents["contact_targets"],
            provenance=json_values["provenance"],
            metadata=json_values["metadata"],
            schema_version=schema_version,
        )
    except MotionFormatError as error:
        message = str(error)
        if not message.startswith(source):
            message = message.replace("motion:", f"{source}:", 1)
        raise MotionFormatError(message) from None
    except (TypeError, ValueError) as error:
        raise MotionFormatError(f"{source}: malformed field ({error})") from None
    if kind is not None and motion.kind != kind:
        raise MotionFormatError(
            f"{source}: field 'kind' is '{motion.kind}', this command needs a {kind} motion"
        )
    return motion
