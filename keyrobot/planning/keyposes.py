"""Key-poses and the pose builder: contacts + pelvis placement + trunk lean -> full character pose.

The builder evaluates many candidate placements at once (vectorised posture solve and
centre of mass), which is how the planner searches the pelvis shift and the trunk lean that
satisfy balance and reach without an optimiser.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from keyrobot.character.ik import LimbSolution, leg_ik_pose
from keyrobot.character.rotations import rot_zy
from keyrobot.character.skeleton import Skeleton
from keyrobot.errors import PlanningError
from keyrobot.planning.balance import balance_target, margin, margin_bound
from keyrobot.planning.contacts import Contact
from keyrobot.planning.posture import (
    ArmGoal,
    LegGoal,
    PostureGoal,
    hip_offsets,
    root_rotation,
    solve_posture,
)
from keyrobot.planning.rules import ankle_from_ball, max_pelvis_height, pelvis_height
from keyrobot.planning.scenario import PlannerSettings
from keyrobot.planning.support import support_polygon

MAX_LEAN = 1.6
"""Largest trunk lean [rad] the planner uses (pelvis tilt + spine + chest)."""
SEATED_LIMIT_EXCESS = 0.05
"""[rad] a robot joint past its range by more than this in a seated key-pose fails the plan: the seated
chair variations with 0.05-0.19 rad all missed the seat by 11-25 mm in the retargeting, those below passed."""

TILT_SHARE = 0.4
"""Share of the trunk lean taken by the pelvis's forward tilt (the rest by spine and chest); a body
without a spine (a robot's rigid torso) takes all of it in the pelvis (:func:`tilt_share`)."""

REACH_TOL = 1e-4
LIMIT_TOL = 0.02
"""[rad] a robot body's joint may pass its range (already the config's limit minus its margin) by this
much in a key-pose: the retargeting IK holds the exact range."""
PREFERRED_LIMIT_TOL = 0.005
"""[rad] the searches prefer candidates whose joints pass their range by at most this (``within_limits``); the
least excess otherwise. A seated OP3 plan 0.016 rad past its ankle roll range left the IK 3.5 mm short of the
seat point, and the thighs hovered 2 mm above a seat planned to carry 0.43 of the weight."""
LIMITED_DOFS = ("hip_flex", "hip_abd", "hip_rot", "knee", "ank_inv", "elbow")
"""Joints whose ranges a robot body's key-poses keep (the ankle's flexion has its own heel-lift rule)."""
BALL_PITCH_MAX = 1.2
"""[rad] the largest heel lift of a foot standing on its ball (pedal, rung)."""
RIGID_HEEL_LIFT_MAX = 0.8
"""[rad] the largest heel lift the ankle rule gives a rigid robot sole pivoting on its front edge (it has no
toes to bend, so a human's tip-toe limit, ``tiptoe_max``, does not bound it). Capped at 0.6, the trailing
foot of a seeded op3/box_step_up variation stayed up to 0.39 rad past its dorsiflexion range for more than
2.4 s of the plan and the robot fell back off it; with 0.8 it passes with robust 6/6 and every shipped plan
is unchanged; 1.0 left that variation 4/6 robust. Raising ``tiptoe_max`` itself to 0.8 changed every plan
(it also sets the pelvis heights) and 8 of 20 variations passed."""
ANKLE_SLACK = 0.05
"""[rad] planted feet keep their dorsiflexion this far inside the joint limit (heel lift otherwise)."""


@dataclass
class Swing:
    """A foot in the air: ankle (3,) [m], foot rotation (3,3), planar = knee plane from the foot heading."""

    ankle: np.ndarray
    R_foot: np.ndarray
    planar: bool = True


@dataclass
class KeyPose:
    """One key-pose: a full character pose, its contacts and time.

    contacts: effectors touching at this key-pose; support: the effectors whose polygon the
    centre of mass must be over (quasi-static principle); lifts: heel lift [rad] per foot in
    contact; swing: the foot in the air (transit) or None; hand_air: a hand in the air (3,).
    """

    name: str
    transition: int
    effector: str | None
    target: str | None
    contacts: dict[str, Contact]
    support: tuple[str, ...]
    quasi_static: bool
    root: np.ndarray
    yaw: float
    lean: float
    lifts: dict[str, float]
    q: np.ndarray
    R_root: np.ndarray
    com: np.ndarray
    margin: float
    swing: dict[str, Swing] = field(default_factory=dict)
    hand_air: dict[str, np.ndarray] = field(default_factory=dict)
    time: float = 0.0
    curve: np.ndarray | None = None
    s_ext: float = 0.5

    @property
    def height(self) -> float:
        """Pelvis root height [m]."""
        return float(self.root[2])


@dataclass
class Evaluation:
    """N evaluated candidates: roots (N,3), leans (N,), q (N,J), R_root, com (N,3), margin (N,), excess (N,)."""

    roots: np.ndarray
    leans: np.ndarray
    q: np.ndarray
    R_root: np.ndarray
    com: np.ndarray
    margin: np.ndarray
    excess: np.ndarray
    limb_excess: dict[str, np.ndarray]
    lifts: dict[str, np.ndarray]
    arm_strain: dict[str, np.ndarray]
    limit_excess: np.ndarray | None = None
    """(N,) [rad] the largest excursion of a bound joint past its range (0: inside), for a robot's body;
    None for a human, whose ranges the planner does not enforce."""

    def within_limits(self, tolerance: float = 0.0) -> np.ndarray:
        """(N,) True where every bound joint is inside its range plus PREFERRED_LIMIT_TOL (all True for a human)."""
        if self.limit_excess is None:
            return np.ones(len(self.margin), bool)
        return self.limit_excess <= PREFERRED_LIMIT_TOL + tolerance


def tilt_share(skeleton: Skeleton) -> float:
    """Share of the trunk lean the pelvis tilt takes: TILT_SHARE, or 1 when spine and chest are fixed."""
    rigid = skeleton.fixed[skeleton.joint_index("spine_flex")] and skeleton.fixed[skeleton.joint_index("chest_flex")]
    return 1.0 if rigid else TILT_SHARE


class PoseBuilder:
    """Builds key-poses of one skeleton with one set of planner settings."""

    def __init__(self, skeleton: Skeleton, settings: PlannerSettings) -> None:
        self.skeleton = skeleton
        self.s = settings
        self.tilt_share = tilt_share(skeleton)
        d = skeleton.dims
        body_reach = skeleton.body.leg_reach if skeleton.body is not None else None
        self.reach = min(settings.leg_reach, body_reach or settings.leg_reach) * d.leg
        self._lift_grid = np.linspace(0.0, settings.tiptoe_max, 25)
        self._seat_local = skeleton.effector_point("pelvis")[1]
        bound = skeleton.body is not None and skeleton.body.robot is not None
        self._limited = np.array(
            [i for i, n in enumerate(skeleton.joint_names)
             if bound and n.split("_", 1)[-1] in LIMITED_DOFS and not skeleton.fixed[i]], dtype=int,
        )  # fmt: skip
        self._hulls: dict = {}
        self._ankles: dict = {}
        self._fixed_ankles: dict = {}
        self._level_offsets: dict = {}

    # -------------------------------------------------------------- geometry helpers
    def ankle(self, c: Contact, lift: float | np.ndarray) -> np.ndarray:
        """Ankle position of a planted foot with heel lift ``lift`` [rad]."""
        d = self.skeleton.dims
        assert c.ball is not None  # a planted foot has its ball point
        return ankle_from_ball(c.ball, c.yaw, lift, d.ball_front, d.ankle_height)

    def seat_root(self, c: Contact, lean: np.ndarray | float = 0.0) -> np.ndarray:
        """Pelvis root (..., 3) that puts the buttock seat point on the seat contact for a trunk lean."""
        R = rot_zy(c.yaw, self.tilt_share * np.asarray(lean, float))
        return c.point - R @ self._seat_local

    def foot_limit(self, c: Contact, root_xy: np.ndarray, yaw: float, mode: str) -> np.ndarray:
        """Appendix A's y_F [m] for candidate root positions (N,2): ``heel`` (flat) or ``toe``
        (tip-toe allowed: the larger of the flat and the full tip-toe value)."""
        off = self._level_hip_offset(c.effector[0], yaw)
        y = max_pelvis_height(root_xy, off, self._fixed_ankle(c, 0.0), self.reach)
        if mode == "toe":
            y = np.maximum(y, max_pelvis_height(root_xy, off, self._fixed_ankle(c, self.s.tiptoe_max), self.reach))
        return y

    def _level_hip_offset(self, side: str, yaw: float) -> np.ndarray:
        """(3,) hip centre relative to an untilted pelvis root facing ``yaw`` (cached: few headings recur)."""
        key = (side, float(yaw))
        if key not in self._level_offsets:
            self._level_offsets[key] = hip_offsets(self.skeleton, root_rotation(np.array([yaw]), np.zeros(1)))[side][0]
        return self._level_offsets[key]

    def _fixed_ankle(self, c: Contact, lift: float) -> np.ndarray:
        """:meth:`ankle` for one heel lift, cached per contact (the Appendix A limits ask for it many times)."""
        key = (id(c), float(lift))
        if key not in self._fixed_ankles:
            self._fixed_ankles[key] = (c, self.ankle(c, lift))  # the contact keeps its id alive
        return self._fixed_ankles[key][1]

    def appendix_a(self, root_xy: np.ndarray, yaw: float, y_prev: float, y_goal: float,
                   feet: dict[str, tuple[Contact, str]]) -> np.ndarray:  # fmt: skip
        """Pelvis height (N,) = min(max(y_prev, y_goal), y_F over ``feet`` {effector: (contact, mode)})."""
        limits = [self.foot_limit(c, root_xy, yaw, mode) for c, mode in feet.values()]
        return pelvis_height(y_prev, y_goal, limits) * np.ones(len(root_xy))

    def hull(
        self, contacts: dict[str, Contact], support: tuple[str, ...], lifts: dict[str, float]
    ) -> np.ndarray:
        """Support polygon of the ``support`` effectors (cached: the planner asks for few distinct ones)."""
        used = [e for e in support if e in contacts]
        key = tuple((e, id(contacts[e]), lifts.get(e, 0.0) < 1e-3) for e in used)
        if key not in self._hulls:
            hull = support_polygon([contacts[e] for e in used], self.skeleton, lifts)
            self._hulls[key] = (hull, [contacts[e] for e in used])  # the contacts keep their ids alive
        return self._hulls[key][0]

    def _grid_ankles(self, c: Contact) -> np.ndarray:
        """Ankle positions (L, 3) of a planted foot over the heel-lift grid (cached per contact)."""
        key = id(c)
        if key not in self._ankles:
            self._ankles[key] = (c, self.ankle(c, self._lift_grid))
        return self._ankles[key][1]

    def _planted_leg(self, c: Contact, lift: np.ndarray) -> LegGoal:
        """Goal of a leg whose foot stands on contact ``c`` with heel lifts ``lift`` (N,) [rad]: the foot
        rotation and, from the same rotation, its ankle (what :meth:`ankle` gives)."""
        return self._planted_feet([c], lift[None])[0]

    def _planted_feet(self, feet: list[Contact], lift: np.ndarray) -> list[LegGoal]:
        """:meth:`_planted_leg` of F feet at once: contacts ``feet``, heel lifts ``lift`` (F, N) [rad]."""
        d = self.skeleton.dims
        yaws = np.array([[c.yaw] for c in feet])
        balls = np.array([c.ball for c in feet], float)[:, None, :]  # a planted foot has its ball point
        R_foot = rot_zy(yaws, lift)
        ankle = balls - R_foot @ np.array([d.ball_front, 0.0, -d.ankle_height])
        return [LegGoal(ankle[k], R_foot[k], -lift[k], np.zeros(lift.shape[1], bool)) for k in range(len(feet))]

    def _root_frames(self, roots: np.ndarray, yaw: float, leans: np.ndarray, contacts: dict[str, Contact]):
        """(roots, yaws, tilts, pelvis rotations, hip offsets) of N candidates: a seated pelvis rolls about its
        seat point, the pelvis tilt takes its share of the lean."""
        yaws = np.full(len(roots), yaw)
        if "pelvis" in contacts:  # seated: the pelvis rolls about the seat point
            roots = self.seat_root(contacts["pelvis"], leans)
        tilt = self.tilt_share * leans
        R_root = root_rotation(yaws, tilt)
        return roots, yaws, tilt, R_root, hip_offsets(self.skeleton, R_root)

    def _reach_lifts(self, feet: list[Contact], hips: np.ndarray) -> np.ndarray:
        """(F, N) [rad] the least heel lift of each foot planted on ``feet`` that brings its ankle within reach of
        its hips (F, N, 3) (0 for a sole kept flat); the ankle rule of :meth:`evaluate` may raise it further."""
        lifts = np.zeros(hips.shape[:2])
        bent = [k for k, c in enumerate(feet) if not c.flat]
        if not bent:
            return lifts
        ank = np.stack([self._grid_ankles(feet[k]) for k in bent])  # (B, L, 3)
        diff = hips[bent][:, :, None, :] - ank[:, None]
        dist = np.sqrt(np.einsum("bnlk,bnlk->bnl", diff, diff))
        ok = dist <= self.reach * (1 + 1e-9)
        grid = self._lift_grid
        first = np.where(ok.any(2), np.argmax(ok, 2), len(grid) - 1)
        lifted = first > 0
        if not lifted.any():  # every flat foot reaches (the usual case): no lift to refine
            return lifts
        lift = grid[first]
        # refine linearly between grid points so the lift is the smallest reaching one
        prev = np.maximum(first - 1, 0)
        feet_rows, candidates = np.arange(len(bent))[:, None], np.arange(hips.shape[1])
        d0, d1 = dist[feet_rows, candidates, prev], dist[feet_rows, candidates, first]
        frac = np.minimum(np.maximum((d0 - self.reach) / np.maximum(d0 - d1, 1e-12), 0.0), 1.0)
        lifts[bent] = np.where(lifted, grid[prev] + frac * (lift - grid[prev]), 0.0)
        return lifts

    def planted_lifts(self, roots: np.ndarray, yaw: float, leans: np.ndarray, contacts: dict[str, Contact],
                      support: tuple[str, ...]) -> dict[str, np.ndarray]:  # fmt: skip
        """Per planted foot, the heel lifts (N,) [rad] :meth:`evaluate` gives these candidates: a search can drop
        the candidates that cannot keep a sole flat before paying for their whole posture."""
        roots, _, _, R_root, offs = self._root_frames(roots, yaw, leans, contacts)
        return self._planted_legs(roots, R_root, offs, contacts, support)[0]

    def _planted_legs(self, roots: np.ndarray, R_root: np.ndarray, offs: dict[str, np.ndarray],
                      contacts: dict[str, Contact], support: tuple[str, ...],
                      solve_every: bool = False) -> tuple[dict, dict]:  # fmt: skip
        """Heel lifts (N,) and leg goals of the planted feet of N candidates: the least lift that reaches,
        then the ankle rule below. ``solve_every``: every planted leg's goal carries its IK solution (both
        legs in one IK call, which the posture solve then reuses), not only the ones the ankle rule needs."""
        skeleton = self.skeleton
        planted = [f"{side}_foot" for side in "lr" if f"{side}_foot" in contacts]
        if not planted:
            return {}, {}
        feet = [contacts[eff] for eff in planted]
        hips = np.stack([roots + offs[eff[0]] for eff in planted])  # (F, N, 3)
        reach_lifts = self._reach_lifts(feet, hips)
        lifts: dict[str, np.ndarray] = dict(zip(planted, reach_lifts, strict=True))
        legs: dict[str, LegGoal] = dict(zip(planted, self._planted_feet(feet, reach_lifts), strict=True))
        # Our rule: a planted foot whose ankle would dorsiflex past its limit lifts its heel (about the
        # ball) by the excess, the way a person rises on the toes rather than over-bend the ankle, when
        # that does not shrink the polygon the balance relies on: the foot is not in ``support``, the
        # pelvis is seated, or the foot already stands on its ball (rung, pedal).
        ruled = [side for side in "lr" if f"{side}_foot" in lifts and not contacts[f"{side}_foot"].flat
                 and (f"{side}_foot" not in support or "pelvis" in support
                      or contacts[f"{side}_foot"].ref.endswith("_toe"))]  # fmt: skip
        solved = [side for side in "lr" if f"{side}_foot" in lifts] if solve_every else ruled
        if not solved:
            return lifts, legs
        N = len(roots)
        goals = [legs[f"{side}_foot"] for side in solved]  # both feet through one IK call
        both = leg_ik_pose(np.concatenate([R_root] * len(solved)),
                           np.concatenate([hips[planted.index(f"{s}_foot")] for s in solved]),
                           np.concatenate([lg.ankle for lg in goals]), np.concatenate([lg.R_foot for lg in goals]),
                           skeleton.dims.thigh, skeleton.dims.shank, skeleton.hip_sequence)  # fmt: skip
        for k, side in enumerate(solved):
            eff = f"{side}_foot"
            rows = slice(k * N, (k + 1) * N)
            legs[eff].solution = LimbSolution(both.angles[rows], both.excess[rows])
            if side not in ruled:
                continue
            col = skeleton.joint_index(f"{side}_ank_flex")
            deficit = np.maximum(skeleton.lower[col] + ANKLE_SLACK - both.angles[rows, 4], 0.0)
            if np.any(deficit > 1e-4):
                c = contacts[eff]
                # On a pedal or a rung (ball contact) the foot may pitch further than a tip-toe.
                if c.ref.endswith("_toe"):
                    cap = max(self.s.tiptoe_max, BALL_PITCH_MAX)
                elif skeleton.rigid_feet:
                    cap = max(self.s.tiptoe_max, RIGID_HEEL_LIFT_MAX)
                else:
                    cap = self.s.tiptoe_max
                lifts[eff] = np.minimum(lifts[eff] + deficit, cap)
                legs[eff] = self._planted_leg(c, lifts[eff])
        return lifts, legs

    # -------------------------------------------------------------- evaluation
    def evaluate(self, roots: np.ndarray, yaw: float, leans: np.ndarray, contacts: dict[str, Contact],
                 support: tuple[str, ...], swing: dict[str, Swing] | None = None,
                 hand_air: dict[str, np.ndarray] | None = None,
                 lifts: dict[str, np.ndarray] | None = None) -> Evaluation:  # fmt: skip
        """Solve N candidate poses (roots (N,3), leans (N,)) with these contacts. ``lifts``: the planted feet's
        heel lifts (N,) from :meth:`planted_lifts` when the caller has them (for rows it picked from a larger
        set of candidates, whose first row it keeps: the support polygon is that of the first row's lifts)."""
        skeleton = self.skeleton
        swing = swing or {}
        hand_air = hand_air or {}
        N = len(roots)
        roots, yaws, tilt, R_root, offs = self._root_frames(roots, yaw, leans, contacts)
        goal = PostureGoal(roots, yaws, tilt, (1 - self.tilt_share) * leans, R_root=R_root, hip_offsets=offs)
        if lifts is None:
            lifts, planted = self._planted_legs(roots, R_root, offs, contacts, support, solve_every=True)
        else:
            feet = [contacts[eff] for eff in lifts]
            planted = dict(zip(lifts, self._planted_feet(feet, np.stack(list(lifts.values()))), strict=True)) if feet else {}
        for side in "lr":
            eff = f"{side}_foot"
            if eff in contacts:
                goal.legs[side] = planted[eff]
            elif eff in swing:
                sw = swing[eff]
                goal.legs[side] = LegGoal(np.broadcast_to(sw.ankle, (N, 3)), np.broadcast_to(sw.R_foot, (N, 3, 3)),
                                          np.zeros(N), np.full(N, sw.planar))  # fmt: skip
            else:
                goal.legs[side] = LegGoal(np.full((N, 3), np.nan), np.broadcast_to(np.eye(3), (N, 3, 3)), np.zeros(N),
                                          np.zeros(N, bool))  # fmt: skip
        for side in "lr":
            eff = f"{side}_hand"
            palm = contacts[eff].point if eff in contacts else hand_air.get(eff)
            if palm is not None:
                goal.arms[side] = ArmGoal(np.broadcast_to(palm, (N, 3)))
        res = solve_posture(skeleton, goal)
        com = res.com
        lift_now = {e: float(v[0]) for e, v in lifts.items()}
        hull = self.hull(contacts, support, lift_now)
        m = margin(hull, com[:, :2]) if len(hull) else np.full(N, -np.inf)
        limit_excess = None
        if len(self._limited):
            limit_excess = np.maximum(self._joint_excess(res.q).max(axis=1), 0.0)
        return Evaluation(
            roots, leans, res.q, res.R_root, com, m, res.excess, res.limb_excess, lifts, res.arm_strain,
            limit_excess,
        )

    def keypose(self, ev: Evaluation, i: int, name: str, transition: int, effector: str | None,
                target: str | None, contacts: dict[str, Contact], support: tuple[str, ...], yaw: float,
                swing: dict[str, Swing] | None = None, hand_air: dict[str, np.ndarray] | None = None,
                quasi_static: bool = True) -> KeyPose:  # fmt: skip
        """Candidate ``i`` of an evaluation as a :class:`KeyPose`."""
        return KeyPose(
            name, transition, effector, target, dict(contacts), tuple(support), quasi_static,
            ev.roots[i].copy(), yaw, float(ev.leans[i]), {e: float(v[i]) for e, v in ev.lifts.items()},
            ev.q[i].copy(), ev.R_root[i].copy(), ev.com[i].copy(), float(ev.margin[i]),
            dict(swing or {}), dict(hand_air or {}),
        )  # fmt: skip

    # -------------------------------------------------------------- searches
    def check_reach(self, ev: Evaluation, i: int, contacts: dict[str, Contact], what: str) -> None:
        """PlanningError naming the contact whose limb cannot reach its target in candidate ``i`` (for a
        robot's body also: whose joint would leave its range), with the shortfall."""
        for limb, exc in ev.limb_excess.items():
            if exc[i] > 1e-3:
                side, part = limb.split("_")
                eff = f"{side}_{'foot' if part == 'leg' else 'hand'}"
                c = contacts.get(eff)
                where = f"{c.where}.target " if c else ""
                tname = f"'{c.target}'" if c else "its target"
                raise PlanningError(
                    f"{eff}: {c.target if c else 'its target'} {1e3 * exc[i]:.0f} mm beyond reach at the {what} "
                    f"key-pose ({where}{tname} is out of reach of {eff}); move the target or the other contacts closer"
                )
        if ev.limit_excess is not None and not ev.within_limits()[i]:
            message = self._hinge_shortfall(ev.q[i], contacts, what)
            if message is None and "pelvis" in contacts and ev.limit_excess[i] > SEATED_LIMIT_EXCESS:
                message = self._seated_joint_shortfall(ev.q[i], contacts, what)
            if message is not None:
                raise PlanningError(message)
        message = self._flat_ankle_shortfall(ev.q[i], contacts, what)
        if message is not None:
            raise PlanningError(message)

    def _flat_ankle_shortfall(self, q: np.ndarray, contacts: dict[str, Contact], what: str) -> str | None:
        """For a robot's body: one line naming a foot kept flat on a pedal or a rung (``Contact.flat``) whose
        ankle would leave its flexion range there, with the excess; None when every such ankle is in range.

        Such a sole cannot lift its heel to spare the ankle (it would roll off the bar), so the retargeting
        could only miss the contact or shift the seat (op3/bicycle_mount's rear pedal once asked for
        l_ank_flex -1.00 rad against a range ending at -0.69: the saddle then missed by 50 mm)."""
        skeleton = self.skeleton
        if skeleton.body is None or skeleton.body.robot is None:
            return None
        worst: tuple[float, str] | None = None
        for eff, c in contacts.items():
            if not (c.kind == "foot" and c.flat):
                continue
            j = skeleton.joint_index(f"{eff[0]}_ank_flex")
            excess = max(float(skeleton.lower[j] - q[j]), float(q[j] - skeleton.upper[j]))
            if excess <= LIMIT_TOL:
                continue
            line = (f"{eff}: {c.target} needs {skeleton.joint_names[j]} = {q[j]:.2f} rad at the {what} key-pose, past its "
                    f"range [{skeleton.lower[j]:.2f}, {skeleton.upper[j]:.2f}] rad by {excess:.2f} rad (a flat sole on a bar cannot "
                    f"lift its heel); move the target or the seat")  # fmt: skip
            if worst is None or excess > worst[0]:
                worst = (excess, line)
        return None if worst is None else worst[1]

    def _hinge_shortfall(self, q: np.ndarray, contacts: dict[str, Contact], what: str) -> str | None:
        """For a robot's body: one line naming the contact whose limb's hinge (elbow, knee) would leave its
        range to reach it (the target is too close or too far for the limb), with the shortfall; None when
        no contact limb's hinge is past its range (other joints are the retargeting's to keep)."""
        skeleton, d = self.skeleton, self.skeleton.dims
        hinges = {"elbow": ("hand", d.upper_arm, d.forearm + d.palm), "knee": ("foot", d.thigh, d.shank)}
        worst: tuple[float, str] | None = None
        for j in self._limited:
            name = skeleton.joint_names[j]
            kind = hinges.get(name[2:])
            if kind is None or f"{name[0]}_{kind[0]}" not in contacts:
                continue
            bound = skeleton.lower[j] if q[j] < skeleton.lower[j] else skeleton.upper[j]
            if abs(q[j] - bound) <= LIMIT_TOL or skeleton.lower[j] <= q[j] <= skeleton.upper[j]:
                continue
            _, a, b = kind

            def span(angle: float, a: float = a, b: float = b) -> float:
                return float(np.sqrt(a * a + b * b + 2 * a * b * np.cos(angle)))

            gap = span(abs(q[j])) - span(abs(bound))
            eff = f"{name[0]}_{kind[0]}"
            line = (f"{eff}: {contacts[eff].target} {1e3 * abs(gap):.0f} mm {'too close' if gap < 0 else 'beyond reach'} "
                    f"at the {what} key-pose ({name} would pass its range [{skeleton.lower[j]:.2f}, {skeleton.upper[j]:.2f}] rad "
                    f"by {abs(q[j] - bound):.2f} rad); move the target or the other contacts")  # fmt: skip
            if worst is None or abs(gap) > worst[0]:
                worst = (abs(gap), line)
        return None if worst is None else worst[1]

    def _joint_excess(self, q: np.ndarray) -> np.ndarray:
        """(..., L) [rad] how far each range-kept joint (``_limited``) of configurations q (..., J) is past its
        range (negative inside)."""
        skeleton, limited = self.skeleton, self._limited
        return np.maximum(skeleton.lower[limited] - q[..., limited], q[..., limited] - skeleton.upper[limited])

    def _seated_joint_shortfall(self, q: np.ndarray, contacts: dict[str, Contact], what: str) -> str:
        """One line naming the joint of a robot's body furthest past its range in a seated key-pose: with the
        pelvis held on its seat and the feet on theirs, no lean keeps it in range, and the retargeting could
        only slide the pelvis off its seat point (op3/chair_sit with the chair moved: 11-25 mm misses)."""
        skeleton = self.skeleton
        over = self._joint_excess(q)
        j = int(np.asarray(self._limited)[int(np.argmax(over))])
        held = ", ".join(f"{e} on {c.target}" for e, c in contacts.items())
        return (f"pelvis: {contacts['pelvis'].target} cannot be held at the {what} key-pose: {skeleton.joint_names[j]} would "
                f"need {q[j]:.2f} rad, {float(over.max()):.2f} rad past its range [{skeleton.lower[j]:.2f}, "
                f"{skeleton.upper[j]:.2f}] rad, with {held}; move the feet or the seat point")  # fmt: skip

    def fit_lean(self, root: np.ndarray, yaw: float, lean0: float, contacts, support, need_balance: bool,
                 swing=None, hand_air=None) -> tuple[Evaluation, int]:  # fmt: skip
        """Smallest trunk lean >= lean0 (pelvis fixed at ``root``) that reaches every hand target and,
        when ``need_balance``, keeps the CoM ``balance_margin`` inside the support polygon."""
        leans = (
            np.concatenate([[lean0], np.linspace(lean0, MAX_LEAN, 14)[1:]])
            if lean0 < MAX_LEAN
            else np.array([lean0])
        )
        ev = self.evaluate(np.tile(root, (len(leans), 1)), yaw, leans, contacts, support, swing, hand_air)
        reach_ok, arms_ok, ok = self._lean_ok(ev, need_balance)
        if ok.any():
            return ev, int(np.argmax(ok))
        if arms_ok.any():
            score = np.where(arms_ok, ev.margin, -np.inf)
            return ev, int(np.argmax(score))
        if ev.limit_excess is not None and reach_ok.any():
            # no lean keeps every joint of the robot's body in range: the least excess, balanced where one is
            # (an upright seated OP3 with its feet moved apart needed l_ank_inv 0.11 rad past its range and had
            # its CoM 7 mm behind its seat patch; leaning forward cut the excess to 0.04 rad with a 18 mm margin)
            excess = np.where(reach_ok, ev.limit_excess, np.inf)
            balanced = reach_ok & (ev.margin >= self.s.balance_margin) if need_balance else reach_ok
            if balanced.any():
                excess = np.where(balanced, excess, np.inf)
            return ev, int(np.argmin(excess))
        total = sum(v for k, v in ev.limb_excess.items() if k.endswith("arm"))
        return ev, int(np.argmin(total))

    def _lean_ok(self, ev: Evaluation, need_balance: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(N,) masks of :meth:`fit_lean`'s tests: every hand within reach; and every bound joint in range; and,
        when ``need_balance``, the CoM ``balance_margin`` inside the support polygon."""
        reach_ok = np.ones(len(ev.leans), bool)
        for strain in ev.arm_strain.values():
            reach_ok &= strain <= REACH_TOL
        arms_ok = reach_ok & ev.within_limits()
        return reach_ok, arms_ok, arms_ok & (ev.margin >= self.s.balance_margin if need_balance else True)

    def _flat_ok(self, ev: Evaluation, flat: list[str]) -> np.ndarray:
        """(N,) True where every foot kept flat on a bar (``flat``: effectors) has its ankle flexion in range."""
        skeleton = self.skeleton
        cols = [skeleton.joint_index(f"{e[0]}_ank_flex") for e in flat]
        q = ev.q[:, cols]
        return np.all((q >= skeleton.lower[cols] - LIMIT_TOL) & (q <= skeleton.upper[cols] + LIMIT_TOL), axis=1)

    def _cannot_balance(self, contacts: dict[str, Contact], support: tuple[str, ...]) -> bool:
        """True when no candidate with these contacts can have its CoM ``balance_margin`` inside the support
        polygon, whatever its posture: every supporting foot keeps its sole flat (no heel lift changes the
        polygon :meth:`evaluate` builds) and that polygon is too narrow for the margin anywhere."""
        if any(e in contacts and contacts[e].kind == "foot" and not contacts[e].flat for e in support):
            return False
        bound = margin_bound(self.hull(contacts, support, {}))
        return bound * (1 + 1e-9) + 1e-12 < self.s.balance_margin

    def _flat_ankle_placement(self, ev: Evaluation, ok: np.ndarray, flat: list[str], xy0: np.ndarray, yaw: float,
                              lean: float, contacts, support, height_fn, swing, hand_air) -> tuple[Evaluation, int] | None:  # fmt: skip
        """A balanced placement whose flat-soled feet (on a rung or a pedal, ``flat``) keep their ankles in range:
        the least shift along the balance line if one does, else the least shift from ``xy0`` (1, 2) toward
        the point over those feet's ankles (bringing the hips over a higher foot straightens its shank). None
        when neither finds one (the caller keeps its choice; check_reach then names the ankle)."""
        good = ok & self._flat_ok(ev, flat)
        if good.any():
            return ev, int(np.argmax(good))
        if self._cannot_balance(contacts, support):
            return None
        over = np.mean([self.ankle(contacts[e], 0.0)[:2] for e in flat], axis=0)
        ts = np.linspace(0.0, 1.5, 16)
        xy = xy0 + ts[:, None] * (over - xy0[0])
        z = height_fn(xy)
        finite = np.isfinite(z)
        ev2 = self.evaluate(np.column_stack([xy, np.where(finite, z, 0.0)]), yaw, np.full(len(ts), lean), contacts,
                            support, swing, hand_air)  # fmt: skip
        good = finite & (ev2.margin >= self.s.balance_margin) & (ev2.excess <= 1e-3) & ev2.within_limits()
        for strain in ev2.arm_strain.values():
            good &= strain <= REACH_TOL
        good &= self._flat_ok(ev2, flat)
        return (ev2, int(np.argmax(good))) if good.any() else None

    def place_pelvis(self, xy0: np.ndarray, yaw: float, lean: float, contacts, support, height_fn,
                     swing=None, hand_air=None) -> tuple[Evaluation, int]:  # fmt: skip
        """Shift the free pelvis horizontally from ``xy0`` until the CoM is ``balance_margin`` inside the
        support polygon; ``height_fn(xy (N,2)) -> (N,)`` gives the pelvis height (Appendix A)."""
        xy0 = np.asarray(xy0, float)[None]
        z0 = height_fn(xy0)
        root0 = np.array([*xy0[0], z0[0] if np.isfinite(z0[0]) else 0.0])
        hands = any(e in contacts for e in ("l_hand", "r_hand")) or bool(hand_air)
        if hands:  # the lean that reaches the hand targets comfortably, at the starting placement
            ev, j = self.fit_lean(root0, yaw, lean, contacts, support, False, swing, hand_air)
            lean = float(ev.leans[j])
        else:
            ev, j = self.evaluate(root0[None], yaw, np.array([lean]), contacts, support, swing, hand_air), 0
        flat = [e for e, c in contacts.items() if c.kind == "foot" and c.flat] if self._limited.size else []
        if ev.margin[j] >= self.s.balance_margin and np.isfinite(z0[0]) and (not flat or self._flat_ok(ev, flat)[j]):
            return ev, j
        hull = self.hull(contacts, support, {e: float(v[j]) for e, v in ev.lifts.items()})
        if len(hull) == 0:
            return ev, j
        goal = balance_target(hull, ev.com[j, :2], self.s.balance_margin + 0.005)
        delta = (goal - ev.com[j, :2]) / 0.85
        ts = np.linspace(0.0, 1.6, 17)
        xy = xy0 + ts[:, None] * delta
        z = height_fn(xy)
        finite = np.isfinite(z)
        ev = self.evaluate(np.column_stack([xy, np.where(finite, z, 0.0)]), yaw, np.full(len(ts), lean), contacts,
                           support, swing, hand_air)  # fmt: skip
        ok = finite & (ev.margin >= self.s.balance_margin) & (ev.excess <= 1e-3) & ev.within_limits()
        relaxed = ok.copy()
        for strain in ev.arm_strain.values():
            ok &= strain <= REACH_TOL
        if flat:
            found = self._flat_ankle_placement(ev, ok, flat, xy0, yaw, lean, contacts, support, height_fn, swing,
                                               hand_air)  # fmt: skip
            if found is not None:
                return found
        if ok.any():
            return ev, int(np.argmax(ok))
        if relaxed.any():
            return ev, int(np.argmax(relaxed))
        score = np.where(finite & (ev.excess <= 1e-3), ev.margin, -np.inf)
        if not np.isfinite(score).any():
            score = np.where(finite, -ev.excess, -np.inf)
            if not np.isfinite(score).any():
                raise PlanningError(
                    "the pelvis cannot reach every foot contact at once; the feet are too far apart"
                )
        return ev, int(np.argmax(score))
