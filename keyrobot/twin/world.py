"""The twin's physics: the robot's MJCF in the dry-run's scene, stepped at 2 ms locked to the wall clock.

Each servo is a joint with a position actuator. Per joint the world keeps what the servo's firmware
asked (torque, goal, profile limits, gains) and runs the servo's profile generator (the ideal
servo's, vectorised) into the actuator's setpoint; torque off zeroes the actuator's gains, so only
gravity, contacts and the joint's own damping and friction act. Until every servo on the bus has
torque on, a harness holds the base where it started (as a person holds a robot until its servos
take it); after that it is never held again.

Time: step ``k`` takes the state from ``k dt`` to ``(k+1) dt`` after the start and is due when the
wall clock reaches ``(k+1) dt``: the state is never ahead of the wall clock. When the world falls
behind, it catches up at most ``MAX_CATCH_UP`` steps per call and counts the late steps.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Sequence
from typing import Any

import mujoco
import numpy as np

from keyrobot.dynamixel.joints import ServoJoint
from keyrobot.safety.scene import Scene
from keyrobot.twin.gains import actuator_gains

MAX_CATCH_UP = 25  # steps per call (50 ms of physics): bounds the work inside one bus packet
WARN_BEHIND_S = 0.02  # report when the physics is this far behind the wall clock
RECORD_FPS = 30.0
_BIG = 1e9  # stands in for an absent profile limit [rad/s, rad/s^2]


class TwinWorld:
    """MuJoCo model and data of the twin, the per-joint drive state and the real-time bookkeeping.

    ``joints`` are the robot config's joints (validated), in config order; index ``j`` everywhere.
    """

    def __init__(
        self, scene: Scene, qpos0: np.ndarray, joints: Sequence[ServoJoint], *, timestep: float = 0.002,
        now: float | None = None, record: bool = True,
    ) -> None:  # fmt: skip
        m = self.model = scene.model
        m.opt.timestep = timestep
        m.opt.disableflags |= int(
            mujoco.mjtDisableBit.mjDSBL_SENSOR
        )  # the dry-run's sensors: not needed here
        self.scene = scene
        self.data = mujoco.MjData(m)
        self.data.qpos[:] = qpos0
        self.dt = float(timestep)
        self.joints = tuple(joints)
        self.qadr = np.asarray(scene.qpos_adr, np.intp)
        self.dadr = np.asarray(scene.dof_adr, np.intp)
        self.act = np.asarray(scene.actuator_ids, np.intp)
        self.kp_mjcf = m.actuator_gainprm[self.act, 0].copy()
        self.kv_mjcf = -m.actuator_biasprm[self.act, 2].copy()
        self.force_mjcf = np.asarray(scene.force_limit, float).copy()
        n = len(self.joints)
        self.sign = np.array([j.sign for j in self.joints], float)
        self.tpr = np.array([j.model.ticks_per_radian for j in self.joints], float)
        self.centre = np.array([j.model.position_centre + j.offset_ticks for j in self.joints], float)
        self.torque_constant = np.array([j.model.torque_constant or np.nan for j in self.joints], float)
        self.torque = np.zeros(n, bool)
        self.goal = self.data.qpos[self.qadr].copy()
        self.prof_q = self.goal.copy()
        self.prof_v = np.zeros(n)
        self.vmax = np.full(n, np.inf)
        self.amax = np.full(n, np.inf)
        self.ki_over_kp = np.zeros(n)
        self.integral = np.zeros(n)
        self.snap = 0.5 / self.tpr  # half a tick [rad]
        self.locked = np.zeros(n, bool)
        self.lock_q = np.zeros(n)
        self._any_locked = self._integrating = False
        self._limits()
        self.on_bus = np.zeros(n, bool)
        base = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, scene.base_body)
        jnt = m.body_jntadr[base]
        self.base_q = int(m.jnt_qposadr[jnt])
        self.base_v = int(m.jnt_dofadr[jnt])
        self.held = True
        self.hanging = False  # True: the harness never lets go (see :meth:`hang`)
        self.held_qpos = self.data.qpos[self.base_q : self.base_q + 7].copy()
        self.start_height = float(self.held_qpos[2])
        self.max_tilt = 0.0  # largest torso tilt from upright since the start [rad]
        for j in range(n):  # torque off: no actuator force
            self._apply_gains(j, 0.0, 0.0)
        mujoco.mj_forward(m, self.data)
        # real time
        self.t0 = time.monotonic() if now is None else now
        self.steps = 0
        self.late_steps = 0
        self.max_behind_s = 0.0
        self.busy_s = 0.0
        self.calls_stepping = 0
        self.max_call_steps = 0
        self._warned_at = -math.inf
        self.warnings = 0
        # recording (rendered by the owner afterwards) and a live viewer
        self.record = record
        self.rec_t: list[float] = []
        self.rec_q: list[np.ndarray] = []
        self._next_frame = 0.0
        self.viewer: Any = None
        self._viewer_synced = 0.0
        self._publish()
        self._record()

    # -- commands from the servos -----------------------------------------------------------------
    def set_drive(
        self, j: int, torque_on: bool, goal: float, vmax: float, amax: float, *, p_gain: int, i_gain: int,
        d_gain: int, p_default: int, force_limit: float,
    ) -> None:  # fmt: skip
        """Joint ``j``: torque, goal [rad], profile limits [rad/s, rad/s^2], the raw P/I/D Gain registers (and
        the stock P gain the MJCF's kp stands for), the actuator's force limit [N m]."""
        p, i, d, force = p_gain, i_gain, d_gain, force_limit
        if torque_on and not self.torque[j]:
            self.prof_q[j] = self.data.qpos[self.qadr[j]]
            self.prof_v[j] = 0.0
            self.integral[j] = 0.0
        self.torque[j] = torque_on
        self.goal[j] = goal
        self.vmax[j], self.amax[j] = vmax, amax
        self._limits(j)
        g = actuator_gains(float(self.kp_mjcf[j]), float(self.kv_mjcf[j]), p, i, d, p_default)
        self.ki_over_kp[j] = g.ki / g.kp if g.kp > 0 else 0.0
        self._integrating = bool(self.ki_over_kp.any())
        a = self.act[j]
        self.model.actuator_forcerange[a] = (-force, force)
        if torque_on:
            self._apply_gains(j, g.kp, g.kv)
        else:
            self._apply_gains(j, 0.0, 0.0)
        if (
            self.held
            and not self.hanging
            and torque_on
            and self.on_bus.any()
            and self.torque[self.on_bus].all()
        ):
            self.held = False  # every servo has taken the robot: the harness lets go

    def _limits(self, j: int | None = None) -> None:
        """Finite stand-ins for absent profile limits (of joint ``j``, or all), so the step needs no special cases."""
        if j is None:
            self._vmax = np.minimum(self.vmax, _BIG)
            self._two_amax = 2.0 * np.minimum(self.amax, _BIG)
            self._amax_dt = np.minimum(self.amax, _BIG) * self.dt
            return
        amax = min(float(self.amax[j]), _BIG)
        self._vmax[j] = min(float(self.vmax[j]), _BIG)
        self._two_amax[j] = 2.0 * amax
        self._amax_dt[j] = amax * self.dt

    def _apply_gains(self, j: int, kp: float, kv: float) -> None:
        a = self.act[j]
        self.model.actuator_gainprm[a, 0] = kp
        self.model.actuator_biasprm[a, 1] = -kp
        self.model.actuator_biasprm[a, 2] = -kv

    def hang(self, lift: float) -> None:
        """Hold the base ``lift`` [m] above where it started, for good: the robot hangs free in the harness, as
        a real one must for the driver's motion check (docs/hardware.md), its feet off the floor."""
        self.held_qpos[2] = self.start_height + lift
        self.data.qpos[self.base_q : self.base_q + 7] = self.held_qpos
        self.data.qvel[self.base_v : self.base_v + 6] = 0.0
        self.held = self.hanging = True

    def lock(self, j: int, on: bool) -> None:
        """Block (or free) joint ``j`` where it is (fault injection: a stalled output shaft)."""
        self.locked[j] = on
        self.lock_q[j] = self.data.qpos[self.qadr[j]]
        self._any_locked = bool(self.locked.any())

    # -- stepping --------------------------------------------------------------------------------
    def next_due(self) -> float:
        """Monotonic time [s] at which the next step is due."""
        return self.t0 + (self.steps + 1) * self.dt

    def step_to(self, now: float) -> None:
        """Step until the state reaches the wall clock ``now`` (at most ``MAX_CATCH_UP`` steps)."""
        due = int((now - self.t0) / self.dt) - self.steps
        if due <= 0:
            return
        began = time.perf_counter()
        behind = (due - 1) * self.dt
        if due > 1:
            self.late_steps += due - 1
            self.max_behind_s = max(self.max_behind_s, behind)
        for _ in range(min(due, MAX_CATCH_UP)):
            self._step()
        self.calls_stepping += 1
        self.max_call_steps = max(self.max_call_steps, min(due, MAX_CATCH_UP))
        self._publish()
        self.max_tilt = max(self.max_tilt, self._tilt())
        if self.viewer is not None and now - self._viewer_synced > 1.0 / 60.0:
            self._viewer_synced = now
            self._sync_viewer()
        self.busy_s += time.perf_counter() - began
        if behind >= WARN_BEHIND_S and now - self._warned_at > 1.0:
            self._warned_at = now
            self.warnings += 1
            print(
                f"keyrobot twin: physics {behind * 1e3:.0f} ms behind the wall clock "
                f"({self.late_steps} late steps so far)", file=sys.stderr, flush=True,
            )  # fmt: skip

    def _step(self) -> None:
        d, dt = self.data, self.dt
        q = d.qpos[self.qadr]
        on = self.torque
        # the servos' profile generators (the ideal servo's rule) give the actuators' setpoints
        goal, pq, pv = self.goal, self.prof_q, self.prof_v
        error = goal - pq
        size = np.abs(error)
        brake = np.sqrt(self._two_amax * size)
        desired = np.copysign(np.minimum(np.minimum(self._vmax, brake), size * (1.0 / dt)), error)
        pv += np.minimum(np.maximum(desired - pv, -self._amax_dt), self._amax_dt)
        pq += pv * dt
        done = (np.abs(goal - pq) < self.snap) & (np.abs(pv) * dt < self.snap)
        np.copyto(pq, goal, where=done)
        pv[done] = 0.0
        np.copyto(pq, q, where=~on)
        pv[~on] = 0.0
        if self._integrating:
            self.integral += np.where(on, (pq - q) * dt, 0.0)
            d.ctrl[self.act] = pq + self.ki_over_kp * self.integral
        else:
            d.ctrl[self.act] = pq
        mujoco.mj_step(self.model, d)
        if self.held:
            d.qpos[self.base_q : self.base_q + 7] = self.held_qpos
            d.qvel[self.base_v : self.base_v + 6] = 0.0
        if self._any_locked:
            d.qpos[self.qadr[self.locked]] = self.lock_q[self.locked]
            d.qvel[self.dadr[self.locked]] = 0.0
        self.steps += 1
        if self.record and not self.held and self.steps * dt >= self._next_frame:
            self._record()  # from the moment the servos have the robot (the harness scene before is still)

    def _record(self) -> None:
        self._next_frame = max(self._next_frame, self.steps * self.dt) + 1.0 / RECORD_FPS
        self.rec_t.append(self.steps * self.dt)
        self.rec_q.append(self.data.qpos.copy())

    def _publish(self) -> None:
        """Per joint, in servo units, as plain lists (the servos read them one by one)."""
        d = self.data
        q = d.qpos[self.qadr]
        self.ticks = (self.centre + self.sign * q * self.tpr).tolist()
        self.ticks_per_s = (self.sign * d.qvel[self.dadr] * self.tpr).tolist()
        tau = d.actuator_force[self.act]
        kt = np.where(np.isfinite(self.torque_constant), self.torque_constant, self.force_mjcf)
        self.current = (self.sign * tau / kt).tolist()

    # -- observation -----------------------------------------------------------------------------
    def _tilt(self) -> float:
        """Torso tilt from upright [rad]: the angle between the base's z axis and the world's."""
        w, x, y, z = self.data.qpos[self.base_q + 3 : self.base_q + 7]
        z_axis_z = (w * w - x * x - y * y + z * z) / (w * w + x * x + y * y + z * z)
        return float(np.arccos(min(1.0, max(-1.0, z_axis_z))))

    def pose(self) -> dict[str, float | bool]:
        """Base height [m], its drop from the start [m], torso tilt from upright now and at worst so far [rad],
        harness on."""
        return {
            "time_s": self.steps * self.dt,
            "height_m": float(self.data.qpos[self.base_q + 2]),
            "drop_m": float(self.start_height - self.data.qpos[self.base_q + 2]),
            "tilt_rad": self._tilt(),
            "max_tilt_rad": self.max_tilt,
            "held": self.held,
        }

    def stats(self, now: float | None = None) -> dict[str, float | int]:
        """Real-time figures: steps, late steps, how far behind at worst [s], physics CPU [s]."""
        now = time.monotonic() if now is None else now
        return {
            "steps": self.steps,
            "timestep_s": self.dt,
            "sim_time_s": self.steps * self.dt,
            "wall_time_s": now - self.t0,
            "lag_s": now - self.t0 - self.steps * self.dt,
            "late_steps": self.late_steps,
            "max_behind_s": self.max_behind_s,
            "physics_cpu_s": self.busy_s,
            "calls_stepping": self.calls_stepping,
            "max_steps_per_call": self.max_call_steps,
            "warnings": self.warnings,
        }

    def reset_stats(self) -> None:
        """Start the real-time counters afresh."""
        self.late_steps = 0
        self.max_behind_s = self.busy_s = 0.0
        self.calls_stepping = self.max_call_steps = 0

    # -- viewer ----------------------------------------------------------------------------------
    def open_viewer(self) -> None:
        """Open MuJoCo's passive viewer on the live data (needs a display)."""
        import mujoco.viewer

        self.viewer = mujoco.viewer.launch_passive(self.model, self.data)

    def _sync_viewer(self) -> None:
        try:
            if self.viewer.is_running():
                self.viewer.sync()
            else:
                self.viewer = None
        except Exception:  # a closed window must not stop the bus
            self.viewer = None

    def close(self) -> None:
        """Close the viewer."""
        if self.viewer is not None:
            try:
                self.viewer.close()
            finally:
                self.viewer = None
