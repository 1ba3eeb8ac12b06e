"""Locate the data that ships inside the package (robot configs, scenarios, MJCF).

Data is found through the installed package, never through the current
directory, so a plain ``pip install .`` works as well as an editable install.
"""

from __future__ import annotations

from pathlib import Path

from keyrobot.errors import InputError

PACKAGE_DIR = Path(__file__).resolve().parent
CONFIGS_DIR = PACKAGE_DIR / "configs"
SIM_DIR = PACKAGE_DIR / "sim"
ROBOTS_DIR = CONFIGS_DIR / "robots"
SCENARIOS_DIR = CONFIGS_DIR / "scenarios"


def _shipped(directory: Path) -> list[str]:
    """Shipped names: file stems, and ``folder/stem`` for the files one folder down (``op3/chair_sit``)."""
    return sorted(p.relative_to(directory).with_suffix("").as_posix() for p in directory.glob("**/*.toml"))


def _resolve(spec: str | Path, directory: Path, what: str) -> Path:
    """Resolve a path, or a bare name of a shipped file, to an existing TOML file."""
    path = Path(spec)
    if path.is_file():
        return path
    shipped = directory / (path.as_posix() if path.suffix == ".toml" else f"{path.as_posix()}.toml")
    if not path.is_absolute() and ".." not in path.parts and shipped.is_file():
        return shipped  # a shipped name, possibly in a folder: "op3/chair_sit"
    # A path that names a shipped file (e.g. "configs/robots/op3.toml" run from
    # elsewhere) or a bare name ("op3") resolves to the packaged copy.
    tail = directory.relative_to(PACKAGE_DIR).parts  # ("configs", "robots")
    names_shipped_file = len(path.parts) == 1 or tuple(path.parts[-1 - len(tail) : -1]) == tail
    candidate = directory / (path.name if path.suffix == ".toml" else f"{path.name}.toml")
    if names_shipped_file and candidate.is_file():
        return candidate
    names = ", ".join(_shipped(directory)) or "none"
    raise InputError(
        f"{what} '{spec}' not found: give a path to a .toml file or one of the shipped names ({names})"
    )


def robot_config_path(spec: str | Path = "op3") -> Path:
    """Path of a robot configuration given as a file path or a shipped name like ``op3``."""
    return _resolve(spec, ROBOTS_DIR, "robot config")


def scenario_path(spec: str | Path) -> Path:
    """Path of a scenario given as a file path or a shipped name like ``chair_sit``."""
    return _resolve(spec, SCENARIOS_DIR, "scenario")


def shipped_scenarios() -> list[str]:
    """Names of the scenarios that ship with the package."""
    return _shipped(SCENARIOS_DIR)
