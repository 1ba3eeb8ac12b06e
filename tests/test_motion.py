"""The motion file: exact round trip and every rejection path."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

from keyrobot.errors import MotionFormatError
from keyrobot.motion import Motion, load_motion, save_motion, sha256_file


def _rewrite(path: Path, **changes: np.ndarray) -> None:
    """Rewrite fields of a saved motion file in place, bypassing validation."""
    with np.load(path, allow_pickle=False) as archive:
        contents = {name: archive[name] for name in archive.files}
    contents.update(changes)
    for name in [k for k, v in changes.items() if v is None]:
        del contents[name]
    np.savez(path, **contents)


def test_round_trip_is_exact(tmp_path: Path, motion: Motion) -> None:
    path = save_motion(motion, tmp_path / "m.npz")
    loaded = load_motion(path)
    for name in ("times", "joint_positions", "root_position", "root_orientation", "contact_targets"):
        np.testing.assert_array_equal(getattr(loaded, name), getattr(motion, name))
    assert loaded.joint_names == motion.joint_names
    assert loaded.contact_names == motion.contact_names
    assert loaded.target_names == motion.target_names
    assert loaded.provenance == motion.provenance
    assert loaded.metadata == motion.metadata
    assert loaded.kind == "character" and loaded.fps == 100.0
    assert loaded.in_contact("l_foot").all() and not loaded.in_contact("r_foot").any()
    assert loaded.contact_target_of("l_foot")[0] == "ground"


def test_saving_twice_gives_the_same_arrays(tmp_path: Path, motion: Motion) -> None:
    first = load_motion(save_motion(motion, tmp_path / "a.npz"))
    second = load_motion(save_motion(first, tmp_path / "b.npz"))
    np.testing.assert_array_equal(first.joint_positions, second.joint_positions)


def test_wrong_kind_requested(tmp_path: Path, motion: Motion) -> None:
    path = save_motion(motion, tmp_path / "m.npz")
    with pytest.raises(
        MotionFormatError, match="field 'kind' is 'character', this command needs a robot motion"
    ):
        load_motion(path, kind="robot")


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"schema_version": np.asarray(2)}, "field 'schema_version': is 2, this keyrobot reads 1"),
        ({"kind": np.asarray("alien")}, "field 'kind': is 'alien', allowed: character, robot"),
        ({"fps": np.asarray(0.0)}, "field 'fps': is 0.0, must be a finite number > 0"),
        ({"times": np.array([0.0, 0.01, 0.01, 0.03, 0.04])}, "field 'times': must be strictly increasing"),
        ({"times": np.array([0.0, 0.01, np.nan, 0.03, 0.04])}, "field 'times': has a non-finite value"),
        (
            {"joint_positions": np.zeros((5, 2))},
            r"field 'joint_positions': has shape \(5, 2\), expected \(5, 3\)",
        ),
        ({"root_position": np.full((5, 3), np.inf)}, "field 'root_position': has a non-finite value"),
        (
            {"root_orientation": np.tile([1.0, 1.0, 0, 0], (5, 1))},
            "field 'root_orientation': frame 0 is not a unit",
        ),
        (
            {"contact_targets": np.full((5, 2), 3, np.int32)},
            "field 'contact_targets': values must lie in -1..0",
        ),
        ({"joint_names": np.array(["a", "a", "b"])}, "field 'joint_names': must be unique"),
        ({"metadata": np.asarray("[1, 2]")}, "field 'metadata': must be a JSON object"),
        ({"times": np.array(["a", "b", "c", "d", "e"])}, "field 'times': must be numeric"),
        ({"fps": None}, "missing field"),
        ({"surprise": np.asarray(1)}, "unknown field"),
    ],
)
def test_rejections_name_the_field(tmp_path: Path, motion: Motion, changes: dict, message: str) -> None:
    path = save_motion(motion, tmp_path / "m.npz")
    _rewrite(path, **changes)
    with pytest.raises(MotionFormatError, match=message) as caught:
        load_motion(path)
    assert str(path) in str(caught.value)


def test_never_unpickles(tmp_path: Path, motion: Motion) -> None:
    path = save_motion(motion, tmp_path / "m.npz")
    _rewrite(path, joint_names=np.array([{"evil": 1}, 2, 3], dtype=object))
    with pytest.raises(MotionFormatError, match="not a readable motion"):
        load_motion(path)


def test_corrupt_and_missing_files(tmp_path: Path) -> None:
    corrupt = tmp_path / "corrupt.npz"
    corrupt.write_bytes(b"not a zip at all")
    with pytest.raises(MotionFormatError, match="not a readable motion .npz"):
        load_motion(corrupt)
    with pytest.raises(MotionFormatError, match="no such motion file"):
        load_motion(tmp_path / "absent.npz")


def test_constructor_validates() -> None:
    with pytest.raises(MotionFormatError, match="root_orientation"):
        Motion(
            kind="robot",
            fps=50.0,
            joint_names=("a",),
            times=[0.0],
            joint_positions=[[0.0]],
            root_position=[[0, 0, 0]],
            root_orientation=[[0.5, 0, 0, 0]],
        )


def test_failed_save_leaves_no_file(tmp_path: Path, motion: Motion) -> None:
    motion.metadata = {"bad": float("nan")}
    with pytest.raises(ValueError):
        save_motion(motion, tmp_path / "m.npz")
    assert list(tmp_path.iterdir()) == []


def test_archive_holds_only_plain_arrays(tmp_path: Path, motion: Motion) -> None:
    path = save_motion(motion, tmp_path / "m.npz")
    with zipfile.ZipFile(path) as archive:
        names = sorted(archive.namelist())
    assert "provenance.npy" in names and "metadata.npy" in names
    with np.load(path, allow_pickle=False) as archive:
        assert json.loads(str(archive["provenance"])) == motion.provenance


def test_sha256_changes_with_content(tmp_path: Path, make_motion) -> None:
    a = save_motion(make_motion(), tmp_path / "a.npz")
    b = save_motion(make_motion(frames=6), tmp_path / "b.npz")
    assert len(sha256_file(a)) == 64 and sha256_file(a) != sha256_file(b)


def _unknown_compression(data: bytes) -> bytes:
    """The archive with every member claiming compression method 99 (zipfile: NotImplementedError)."""
    import struct

    out = bytearray(data)
    for signature, offset in ((b"PK\x03\x04", 8), (b"PK\x01\x02", 10)):
        at = out.find(signature)
        while at >= 0:
            out[at + offset : at + offset + 2] = struct.pack("<H", 99)
            at = out.find(signature, at + 4)
    return bytes(out)


@pytest.mark.parametrize(
    ("damage", "reason"),
    [
        (_unknown_compression, "NotImplementedError"),
        (lambda data: data[: len(data) // 2], "BadZipFile"),
        (lambda data: b"PK\x03\x04" + data[4:100], "BadZipFile"),
    ],
    ids=["unknown compression", "truncated", "no directory"],
)
def test_a_damaged_archive_is_a_motion_format_error(tmp_path: Path, motion: Motion, damage, reason) -> None:
    path = save_motion(motion, tmp_path / "m.npz")
    path.write_bytes(damage(path.read_bytes()))
    with pytest.raises(MotionFormatError, match=f"not a readable motion .npz file \\({reason}"):
        load_motion(path)


def test_an_archive_that_inflates_too_far_is_refused_before_inflating(tmp_path, motion, monkeypatch) -> None:
    import keyrobot.motion

    path = save_motion(motion, tmp_path / "m.npz")
    monkeypatch.setattr(keyrobot.motion, "MAX_ARCHIVE_BYTES", 1000)
    with pytest.raises(MotionFormatError, match="inflates to .* MiB, more than"):
        load_motion(path)
