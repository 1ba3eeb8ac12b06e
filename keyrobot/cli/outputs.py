"""Output paths: every one is checked before a command starts its work, and files are written together.

A command that fails half-way must not leave half of its outputs behind: :func:`check_outputs`
refuses (``InputError``, exit 2) a file whose folder does not exist or does not accept a new file,
or a path that is a folder, before anything runs; :class:`StagedOutputs` writes each file to a
temporary name beside its target and renames them all only once every one was written.
"""

from __future__ import annotations

import argparse
import os
import tempfile
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path

from keyrobot.errors import InputError


def _probe(folder: Path) -> str | None:
    """Why a new file cannot be created in ``folder`` (None when it can): tried, not guessed, so a
    read-only file system or /proc answers truthfully even for root."""
    try:
        handle, name = tempfile.mkstemp(prefix=".keyrobot-probe.", dir=folder)
    except OSError as error:
        return error.strerror or str(error)
    os.close(handle)
    os.unlink(name)
    return None


def check_file(option: str, path: str | Path | None) -> None:
    """``InputError`` unless a file can be written at ``path`` (its folder must exist)."""
    if path is None:
        return
    path = Path(path)
    if path.is_dir():
        raise InputError(f"{option} {path}: is a folder; give a file name")
    folder = path.parent
    if not folder.is_dir():
        what = "is not a folder" if folder.exists() else "does not exist"
        raise InputError(f"{option} {path}: folder {folder} {what}; create it first or choose another path")
    reason = _probe(folder)
    if reason is not None:
        raise InputError(f"{option} {path}: cannot write in folder {folder} ({reason})")


def check_folder(option: str, path: str | Path | None) -> None:
    """``InputError`` unless ``path`` is a folder that accepts files, or can be created as one."""
    if path is None:
        return
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise InputError(f"{option} {path}: is a file; give a folder")
    existing = path
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir():
        raise InputError(f"{option} {path}: {existing} is not a folder")
    reason = _probe(existing)
    if reason is not None:
        raise InputError(f"{option} {path}: cannot write in folder {existing} ({reason})")


def _beside(motion: str | Path, suffix: str) -> Path:
    motion = Path(motion)
    return motion.with_name(f"{motion.stem}{suffix}")


def _files(*names: str) -> Callable[[argparse.Namespace], None]:
    """A check of the file options ``names`` (argparse dests; the option is ``--`` + name)."""

    def check(args: argparse.Namespace) -> None:
        for name in names:
            check_file(f"--{name}", getattr(args, name, None))

    return check


def _simulate(args: argparse.Namespace) -> None:
    if getattr(args, "report", None) is not None:
        check_file("--report", args.report)
    else:
        for motion in args.motions:
            check_file("report (beside the motion)", _beside(motion, ".report.json"))
    check_folder("--plots", getattr(args, "plots", None))
    check_file("--video", getattr(args, "video", None))


def _play(args: argparse.Namespace) -> None:
    log = getattr(args, "log", None)
    check_file(
        "--log" if log is not None else "log (beside the motion)", log or _beside(args.motion, ".playlog.npz")
    )
    if getattr(args, "simulate_first", False):
        report = getattr(args, "report", None)
        check_file("--report", report or _beside(args.motion, ".report.json"))


def _demo(args: argparse.Namespace) -> None:
    check_folder("--out", getattr(args, "out", None))


_CHECKS: dict[str, Callable[[argparse.Namespace], None]] = {
    "synth": _files("output", "bvh", "plot"),
    "retarget": _files("output", "plot", "json"),
    "simulate": _simulate,
    "play": _play,
    "demo": _demo,
}


def check_outputs(args: argparse.Namespace) -> None:
    """Check every output path of the parsed command ``args`` before its work starts."""
    check = _CHECKS.get(getattr(args, "command", ""))
    if check is not None:
        check(args)


class StagedOutputs:
    """Temporary files beside their targets, renamed over them together by :meth:`commit`."""

    def __init__(self) -> None:
        self._pending: list[tuple[Path, Path]] = []

    def temporary(self, target: str | Path) -> Path:
        """A fresh temporary path in ``target``'s folder with the same suffix (write the file there)."""
        target = Path(target)
        handle, name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=target.suffix, dir=target.parent)
        os.close(handle)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(name, 0o666 & ~umask)
        self._pending.append((Path(name), target))
        return Path(name)

    def commit(self) -> list[Path]:
        """Rename every temporary file over its target; returns the targets."""
        done = []
        for temporary, target in self._pending:
            os.replace(temporary, target)
            done.append(target)
        self._pending = []
        return done

    def discard(self) -> None:
        """Remove the temporary files not committed."""
        for temporary, _ in self._pending:
            temporary.unlink(missing_ok=True)
        self._pending = []


@contextmanager
def staged() -> Iterator[StagedOutputs]:
    """A :class:`StagedOutputs` whose uncommitted files are removed however the block ends."""
    outputs = StagedOutputs()
    try:
        yield outputs
    finally:
        outputs.discard()


def created_folders(path: Path) -> Iterable[Path]:
    """The folders of ``path`` that do not exist yet, outermost first (what a failed run must remove)."""
    missing = []
    while not path.exists():
        missing.append(path)
        path = path.parent
    return list(reversed(missing))
