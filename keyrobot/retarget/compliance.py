"""Pre-compensation of the position servos' sag under load.

A proportional position servo (MuJoCo ``position`` actuator, gain ``kp`` [N m/rad]) carrying a torque
``tau`` settles ``tau / kp`` away from its goal: the OP3's servos (kp 21.1 N m/rad) give 0.047 rad per
N m. Planned poses are therefore commanded as ``q_cmd = q_plan + tau / kp``, with ``tau`` the joint
torques that hold the planned pose quasi-statically on its supports.

Per frame: generalized gravity ``g(q)`` (``qfrc_bias`` at zero velocity); the floating base is balanced
by point forces ``f`` at the corners of the supporting effectors' patches (sole, seat strip; a hand
without a patch at its site), the least-norm solution of ``J_base^T f = g_base`` with the horizontal
components penalised (friction is not what holds a robot up); the joint torques are
``tau = g_joints - J_joints^T f``. Corner forces put each support's share and centre of pressure
where the geometry puts them (a 6D wrench per sole, tried first, loaded a seated robot's feet with a
third of its weight and pushed it 33 mm back along the seat in chair_sit). Frames without a support keep ``tau = 0``. The torques are smoothed in
time (a Hann window) so the commanded correction has no step where the support set changes (a
touchdown, a lift-off). The real OP3 has the same compliance, so the correction belongs in the
commanded trajectory, not only in the simulation.
"""

from __future__ import annotations

import mujoco
import numpy as np

from keyrobot.retarget.balance import patch_points

_UP = np.array([0.0, 0.0, 1.0])


def actuator_gains(model: mujoco.MjModel, joint_dof: np.ndarray) -> np.ndarray:
    """(J,) position gain [N m/rad] of the actuator driving each joint dof; 0 when none does."""
    kp = np.zeros(len(joint_dof))
    dof_index = {int(d): j for j, d in enumerate(joint_dof)}
    for a in range(model.nu):
        if model.actuator_trntype[a] != mujoco.mjtTrn.mjTRN_JOINT:
            continue
        dof = int(model.jnt_dofadr[model.actuator_trnid[a, 0]])
        if dof in dof_index:
            kp[dof_index[dof]] = float(model.actuator_gainprm[a, 0])
    return kp


TANGENTIAL_PENALTY = 10.0  # weight of a contact force's horizontal components against its vertical one


def _smoothstep(x: np.ndarray) -> np.ndarray:
    return MIN_SHARE + (1 - MIN_SHARE) * x * x * (3 - 2 * x)


def support_shares(supporting: np.ndarray, times: np.ndarray, unload: float, load: float = 0.0) -> np.ndarray:
    """(T, E) share in (0, 1] of the load an effector may take: it falls smoothly to MIN_SHARE over the
    ``unload`` [s] before each lift-off (not at the motion's end) and rises from MIN_SHARE over the ``load``
    [s] after each touchdown (not at the motion's start), each over at most half the stance; 1 elsewhere.

    Our rules. The least-norm split of the weight over two feet loads a foot about to lift off until its
    last frame, so the commanded (sag-compensated) pose presses it down and the load leaves it in one
    step at lift-off: on op3/box_step_up the trailing toe carried 10 N (a third of the weight) to the
    frame it rose, and slid 5-9 mm. The IK has the CoM over the remaining supports by then (the
    look-ahead), so they can take the load; a lower share moves it there before the foot rises.
    The same split gives a foot that has just landed its share at once, while the CoM is still over the
    other foot: its leg's command moved the landing sole 3.5 mm forward and 2 mm inward of the plan on
    op3/box_step_up, and at friction 0.50-0.59 the sole slid 5.6-6.5 mm on the box top once it carried load.
    Loading it over ``load`` keeps its command on the plan until the weight comes."""
    share = np.ones(supporting.shape, float)
    T = supporting.shape[0]
    for e in range(supporting.shape[1]):
        edges = np.diff(np.concatenate([[0], supporting[:, e].astype(np.int8), [0]]))
        for first, stop in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True):
            span = float(times[stop - 1] - times[first])  # one stance: frames first .. stop - 1
            rows = slice(first, stop)
            if unload > 0 and stop < T:  # it lifts off (not the motion's end)
                left = times[stop - 1] - times[rows]
                # at most over the stretch's second half: a short stance keeps its share of the load at first
                x = np.clip(left / min(unload, 0.5 * span) if span > 0 else 1.0, 0.0, 1.0)
                share[rows, e] = np.minimum(share[rows, e], _smoothstep(x))
            if load > 0 and first > 0:  # it lands (not the motion's start)
                since = times[rows] - times[first]
                x = np.clip(since / min(load, 0.5 * span) if span > 0 else 1.0, 0.0, 1.0)
                share[rows, e] = np.minimum(share[rows, e], _smoothstep(x))
    return share


MIN_SHARE = 1e-3


def holding_torques(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    qpos: np.ndarray,
    joint_dof: np.ndarray,
    supports: list[tuple[int, tuple[float, ...]]],
    supporting: np.ndarray,
    shares: np.ndarray | None = None,
    bearing: tuple[bool, ...] | None = None,
) -> np.ndarray:
    """(T, J) joint torques [N m] that hold each frame of ``qpos`` (T, nq) still on its supports.

    ``supports``: (site id, support patch half sizes (x, y) or ()) per effector; ``supporting`` (T, E)
    bool. A patch bears on its four corners, an effector without one on its site: 3D point forces, the
    least-norm set (horizontal components weighted ``TANGENTIAL_PENALTY``, an effector's forces weighted
    by 1 / its ``shares`` (T, E), default 1) that balances the base. A patch marked in ``bearing`` (E,)
    (a foot) bears only on the corners that touch the floor when its heel is up (``balance.patch_points``),
    as in the IK's balance and the equilibrium test: a lifted heel given a share of the weight commanded
    the toe-pivoting foot of a seeded op3/box_step_up variation 5.5 mm forward of its stance, and it slid
    7.3 mm."""
    T = qpos.shape[0]
    tau = np.zeros((T, len(joint_dof)))
    jac = np.zeros((3, model.nv))
    scale = np.array([TANGENTIAL_PENALTY, TANGENTIAL_PENALTY, 1.0])
    for t in range(T):
        active = np.flatnonzero(supporting[t])
        if not len(active):
            continue
        data.qpos[:] = qpos[t]
        data.qvel[:] = 0.0
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        mujoco.mj_rne(model, data, 0, data.qfrc_bias)
        gravity = data.qfrc_bias.copy()
        rows = []
        for e in active:
            site, patch = supports[e]
            p, R = data.site_xpos[site], data.site_xmat[site].reshape(3, 3)
            if patch and bearing is not None and bearing[e]:
                points = patch_points(p[None], R[None], np.asarray(patch[:2]), _UP[None], bearing=True)[0]
            elif patch:
                hx, hy = patch[0], patch[1]
                points = p + np.array([[hx, hy, 0.0], [-hx, hy, 0.0], [-hx, -hy, 0.0], [hx, -hy, 0.0]]) @ R.T
            else:
                points = p[None]
            body = int(model.site_bodyid[site])
            weight = 1.0 if shares is None else float(np.sqrt(shares[t, e]))
            for point in points:
                mujoco.mj_jac(model, data, jac, None, point, body)
                rows.append(jac * weight / scale[:, None])
        J = np.vstack(rows)  # (3n, nv), rows of the scaled forces f' = scale * f
        f = np.linalg.lstsq(J[:, :6].T, gravity[:6], rcond=None)[0]
        tau[t] = (gravity - J.T @ f)[joint_dof]
    return tau


def smooth(values: np.ndarray, times: np.ndarray, window: float) -> np.ndarray:
    """Hann-window moving average of ``values`` (T, J) over ``window`` [s] (full width), edges held."""
    if window <= 0 or len(times) < 3:
        return values
    dt = float(np.median(np.diff(times)))
    half = round(0.5 * window / dt)
    if half < 1:
        return values
    w = np.hanning(2 * half + 3)[1:-1]
    w /= w.sum()
    padded = np.pad(values, ((half, half), (0, 0)), mode="edge")
    return np.stack([np.convolve(padded[:, j], w, mode="valid") for j in range(values.shape[1])], axis=1)


def compensate_sag(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    times: np.ndarray,
    qpos: np.ndarray,
    joint_qpos: np.ndarray,
    joint_dof: np.ndarray,
    supports: list[tuple[int, tuple[float, ...]]],
    supporting: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    window: float,
    unload: float = 0.0,
    load: float = 0.0,
    bearing: tuple[bool, ...] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Commanded joints (T, J) for the planned path ``qpos`` (T, nq) and the holding torques (T, J) [N m];
    a support is unloaded over the ``unload`` [s] before its lift-off and loaded over the ``load`` [s]
    after its touchdown (:func:`support_shares`); ``bearing`` as in :func:`holding_torques`.

    The command is clipped into ``[lower, upper]`` (the limits minus the margin), never beyond the plan."""
    shares = support_shares(supporting, times, unload, load)
    tau = holding_torques(model, data, qpos, joint_dof, supports, supporting, shares, bearing)
    tau = smooth(tau, times, window)
    kp = actuator_gains(model, joint_dof)
    correction = np.divide(tau, kp, out=np.zeros_like(tau), where=kp > 0)
    q_plan = qpos[:, joint_qpos]
    q_cmd = np.clip(q_plan + correction, np.minimum(lower, q_plan), np.maximum(upper, q_plan))
    return q_cmd, tau
