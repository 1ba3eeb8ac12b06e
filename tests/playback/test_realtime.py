"""Real-time scheduling (keyrobot.realtime): the playback loop and the emulated bus at SCHED_FIFO when the
system allows it, a warning and normal priority when it does not; the playlog says which."""

from __future__ import annotations

import os

import pytest

from keyrobot import realtime
from keyrobot.dynamixel.bus import DynamixelBus
from keyrobot.dynamixel.emulator import emulated_bus
from keyrobot.playback import PlaybackOptions, play
from keyrobot.playback.telemetry import load_playlog
from keyrobot.robot_config import load_robot_config
from tests.playback.fakes import make_played_files

pytestmark = pytest.mark.skipif(not hasattr(os, "sched_setscheduler"), reason="SCHED_FIFO is Linux-only")


def test_the_block_runs_fifo_when_permitted_and_the_old_policy_comes_back() -> None:
    before = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)
    with realtime.realtime_scheduling(True) as why_not:
        inside = os.sched_getscheduler(0), os.sched_getparam(0).sched_priority
    assert (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority) == before
    if why_not is None:
        assert inside == (os.SCHED_FIFO, realtime.HOST_PRIORITY)
    else:  # not permitted here: nothing changed, and the reason says what is needed
        assert inside == before and ("CAP_SYS_NICE" in why_not or "refused" in why_not)


def test_not_permitted_leaves_the_thread_alone_and_says_what_is_needed(monkeypatch) -> None:
    def refuse(pid: int, policy: int, param: object) -> None:
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    with realtime.realtime_scheduling(True) as why_not:
        assert not realtime.is_realtime()
    assert why_not is not None and "root, CAP_SYS_NICE or an rtprio limit" in why_not
    with realtime.realtime_scheduling(False) as why_not:
        assert why_not == "off"


def test_play_realtime_on_a_realtime_emulated_bus_completes_and_logs_its_priority(tmp_path) -> None:
    motion_path, config_path = make_played_files(tmp_path, duration=0.5)
    config = load_robot_config(config_path)
    messages: list[str] = []
    options = PlaybackOptions(quiet=True, hold_last_s=0.1, realtime=True, install_signal_handlers=False,
                              out=messages.append)  # fmt: skip
    with emulated_bus(config, realtime=True) as emu:
        emulator_policy = os.sched_getscheduler(emu._process.pid)
        result = play(motion_path, config, DynamixelBus(emu.port, config), options)
    assert result.completed, result.detail
    permitted = realtime.enter_realtime()
    realtime.leave_realtime(permitted[1])
    if permitted[0] is None:
        assert emu.realtime_problem is None and emulator_policy == os.SCHED_FIFO
        assert load_playlog(result.log_path)["meta"]["realtime"] is True
        assert not any("--realtime" in m for m in messages)
    else:
        assert emu.realtime_problem and load_playlog(result.log_path)["meta"]["realtime"] is False
        assert any(m.startswith("warning: --realtime: ") for m in messages)


def test_play_realtime_where_it_is_not_permitted_warns_and_still_plays(tmp_path, monkeypatch) -> None:
    motion_path, config_path = make_played_files(tmp_path, duration=0.3)
    config = load_robot_config(config_path)
    monkeypatch.setattr(realtime, "enter_realtime", lambda priority=0: ("not permitted: test", None))
    messages: list[str] = []
    options = PlaybackOptions(quiet=True, hold_last_s=0.1, realtime=True, install_signal_handlers=False,
                              out=messages.append)  # fmt: skip
    with emulated_bus(config) as emu:
        result = play(motion_path, config, DynamixelBus(emu.port, config), options)
    assert result.completed, result.detail
    assert "warning: --realtime: not permitted: test; streaming at normal priority" in messages
    assert load_playlog(result.log_path)["meta"]["realtime"] is False


def test_the_play_command_takes_realtime_for_itself_and_its_fresh_emulated_bus(tmp_path, capsys) -> None:
    from keyrobot.cli import main

    motion_path, config_path = make_played_files(tmp_path, duration=0.3)
    code = main(["play", str(motion_path), "--robot", str(config_path), "--yes", "--quiet", "--realtime",
                 "--log", str(tmp_path / "rt.npz")])  # fmt: skip
    captured = capsys.readouterr()
    assert code == 0, captured.err
    logged = load_playlog(tmp_path / "rt.npz")["meta"]["realtime"]
    assert logged is ("warning: --realtime" not in captured.err)
