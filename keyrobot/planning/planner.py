"""The key-pose planner: initial pose -> (preparation, transit, touchdown) per contact change -> goal.

Rules (docs/method.md gives each one's origin and parameter):
* each contact changes at most once per transition (the scenario loader enforces it);
* order: new contacts that only add support first; when standing up the pelvis first, when
  sitting down the pelvis last; among the other releases, greedily the one whose removal
  leaves the centre of mass deepest inside the remaining support polygon (it unloads the body
  least); ties keep the scenario order;
* preparation: the weight is shifted over the contacts that stay (pelvis shift, or trunk
  lean when the pelvis is seated); the swing foot may go on tip-toe (Appendix A);
* touchdown: the effector on its new target, the pelvis moved goal-directedly by the
  fraction of the transition done, then balanced over the staying contacts;
* transit: the swing foot at the extreme point of the Appendix B Bezier (the same curve,
  with the shoulder in place of the hip, for a hand), the pelvis halfway between
  preparation and touchdown, balanced over the staying contacts; pelvis height by
  Appendix A (support feet only).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from keyrobot.character.rotations import rot_y, slerp_matrix
from keyrobot.character.skeleton import Skeleton
from keyrobot.errors import PlanningError
from keyrobot.planning.balance import margin
from keyrobot.planning.contacts import Contact, check_feet_apart, resolve
from keyrobot.planning.keyposes import KeyPose, PoseBuilder, Swing
from keyrobot.planning.rules import (
    beta_for_step,
    bezier,
    bezier_control,
    bezier_extreme,
    swing_ratio,
    swing_tangents,
)
from keyrobot.planning.scenario import PoseSpec, Scenario
from keyrobot.planning.support import support_polygon
from keyrobot.scene import Scene

FEET = ("l_foot", "r_foot")
HANDS = ("l_hand", "r_hand")
NEUTRAL_TOLERANCE = np.radians(45.0)
"""Largest gap [rad] between the neutral-ankle swing foot and its Slerp rotation at transit."""
SHIFT_LIFT = 0.1
"""[rad] a preparation that lifts the swing foot's heel more than this gets a weight-shift key-pose first."""
SHIFT_HEIGHTS = np.linspace(-0.15, 0.15, 13)
"""Pelvis heights [x leg length] around the straight line to the preparation that the weight shift tries."""
SHIFT_LEANS = np.linspace(0.0, 0.8, 5)
SHIFT_FIRST = 5  # the shift search tries the 5 fractions nearest the start first, then the other 35 at once
"""Trunk leans [rad] beyond the straight line's that the weight shift tries (the torso's mass ahead of hips
that a flat trailing foot's ankle keeps back)."""
PITCH_COVER = 0.3
"""[rad] how far a swinging foot's pitch may stray mid-air from the slerp of its key rotations."""
STAND_RATIO = 0.995
"""Nominal standing pelvis height as a fraction of the straight-leg height (knees barely bent)."""


@dataclass(frozen=True)
class Change:
    """One contact change of a transition: old or new may be None (release / engage)."""

    effector: str
    old: Contact | None
    new: Contact | None


def _wrap(a: float) -> float:
    return float(np.angle(np.exp(1j * a)))


class Planner:
    """Plans the key-poses of a scenario for one skeleton."""

    def __init__(self, scenario: Scenario, skeleton: Skeleton) -> None:
        self.scenario = scenario
        self.skeleton = skeleton
        self.builder = PoseBuilder(skeleton, scenario.settings)
        self.scene: Scene = scenario.scene
        self._fk_cache: dict = {}

    # ---------------------------------------------------------------- helpers
    def stance(self, pose: PoseSpec) -> dict[str, Contact]:
        """Resolve a pose's contacts."""
        return {c.effector: resolve(c, self.scene, self.skeleton, pose.facing) for c in pose.contacts}

    def _feet(self, contacts: dict[str, Contact], mode: str = "heel") -> dict[str, tuple[Contact, str]]:
        return {e: (c, mode) for e, c in contacts.items() if e in FEET}

    def static_pose(self, contacts: dict[str, Contact], facing: float, name: str, transition: int) -> KeyPose:
        """Initial or goal pose: every contact supports; the pelvis seated or standing over the feet."""
        builder, support = self.builder, tuple(contacts)
        check_feet_apart(contacts, self.skeleton, name)
        if "pelvis" in contacts:
            seat = contacts["pelvis"]
            # the least forward lean that keeps the CoM balance_margin inside the feet and the seat patch (a
            # robot sitting upright can have its CoM behind its thighs' patch and tip back)
            ev, i = builder.fit_lean(builder.seat_root(seat), seat.yaw, 0.0, contacts, support, need_balance=True)
            builder.check_reach(ev, i, contacts, name)
            return builder.keypose(ev, i, name, transition, None, None, contacts, support, seat.yaw)
        feet = self._feet(contacts)
        if not feet:
            raise PlanningError(f"the {name} pose needs a foot or the pelvis in contact (planner limitation)")
        xy0 = np.mean([builder.ankle(c, 0.0)[:2] for c, _ in feet.values()], axis=0)
        sole = max(float(builder.ankle(c, 0.0)[2]) - self.skeleton.dims.ankle_height for c, _ in feet.values())
        nominal = sole + STAND_RATIO * self.skeleton.dims.standing_root_height

        def height(xy):
            return builder.appendix_a(xy, facing, nominal, nominal, feet)

        z0 = height(xy0[None])[0]
        if not np.isfinite(z0):
            raise PlanningError(f"the {name} pose: the feet are too far apart for the legs")
        ev, i = builder.place_pelvis(xy0, facing, 0.0, contacts, support, height)
        builder.check_reach(ev, i, contacts, name)
        return builder.keypose(ev, i, name, transition, None, None, contacts, support, facing)

    def rank(self, changes: list[Change], current: KeyPose) -> list[Change]:
        """The remaining changes of a transition, most preferred first (module docstring)."""
        stance = current.contacts

        def unload(ch: Change) -> float:
            hull = self.builder.hull(stance, tuple(e for e in stance if e != ch.effector), {})
            return float(margin(hull, current.com[:2])) if len(hull) else -np.inf

        first = [ch for ch in changes if ch.effector == "pelvis" and ch.old is not None]
        adds = [ch for ch in changes if ch.old is None and ch.effector != "pelvis"]
        releases = sorted((ch for ch in changes if ch.old is not None and ch.effector != "pelvis"),
                          key=unload, reverse=True)  # fmt: skip
        last = [ch for ch in changes if ch.effector == "pelvis" and ch.old is None]
        return first + adds + releases + last

    # ---------------------------------------------------------------- one change
    def _fk(self, kp: KeyPose):
        """Segment transforms of a key-pose (cached; the key-pose object is kept with them)."""
        hit = self._fk_cache.get(id(kp))
        if hit is None:
            hit = (kp, self.skeleton.forward_kinematics(kp.q[None], kp.root[None], kp.R_root[None]))
            self._fk_cache[id(kp)] = hit
        return hit[1]

    def _point(self, kp: KeyPose, effector: str) -> np.ndarray:
        fr = self.skeleton.effector_frames(kp.q[None], kp.root[None], kp.R_root[None], names=[effector],
                                     transforms=self._fk(kp))  # fmt: skip
        return fr[effector].position[0]

    def _curve(self, kp_a: KeyPose, kp_b: KeyPose, effector: str) -> tuple[np.ndarray, float]:
        """Appendix B Bezier (ankle for a foot, palm for a hand) with obstacle-clearing tangent growth."""
        s = self.scenario.settings
        side = effector[0]
        seg, base_seg = ("foot", "thigh") if effector in FEET else ("hand", "upperarm")
        tf_a, tf_b = self._fk(kp_a), self._fk(kp_b)
        si = self.skeleton.segment_index(f"{side}_{seg}")
        bi = self.skeleton.segment_index(f"{side}_{base_seg}")
        pa, pb = tf_a.positions[0, si], tf_b.positions[0, si]
        Ra, Rb = tf_a.rotations[0, si], tf_b.rotations[0, si]
        base_a, base_b = tf_a.positions[0, bi], tf_b.positions[0, bi]
        if seg == "hand":
            pa, pb = self._point(kp_a, effector), self._point(kp_b, effector)
        alpha = s.alpha
        beta = beta_for_step(float(np.linalg.norm(pa - pb)), s.beta_gain, s.beta_min, s.beta_max)
        local = self._check_points(seg)
        d = self.skeleton.dims
        ss = np.linspace(0.1, 0.97, 30)
        R = slerp_matrix(Ra, Rb, ss)
        if seg == "foot":
            local = self._pitch_cover(local, ss)
        # the parts of the checked points that do not depend on the curve
        around = np.einsum("nij,nkj->nki", R, local) if local.ndim == 3 else np.einsum("nij,kj->nki", R, local)
        toe = None
        if seg == "foot":  # the toes stay roughly level: the toe tip ahead of the ball, horizontally
            fwd = R[:, :, 0] * np.array([1.0, 1.0, 0.0])
            fwd /= np.maximum(np.linalg.norm(fwd, axis=1, keepdims=True), 1e-9)
            toe = (R @ np.array([d.ball_front, 0.0, -d.ankle_height]), d.toe_length * fwd)

        def checked(P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            """The curve's points (n, 3) and the points (n, k, 3) that must clear the obstacles."""
            pts = bezier(P, ss)
            world = pts[:, None, :] + around
            if toe is not None:
                world = np.concatenate([world, ((pts + toe[0]) + toe[1])[:, None, :]], axis=1)
            return pts, world

        def tangents(lift: float, shrink: float) -> np.ndarray:
            v0, v1 = swing_tangents(pa, base_a, pb, base_b, alpha * shrink, beta * shrink)
            # Obstacle extension (ours): raise both inner control points straight up.
            up = np.array([0.0, 0.0, max(0.05, float(np.linalg.norm(v0)))])
            return bezier_control(pa, pb, v0 + lift * up, v1 + lift * up)

        lift, shrink = 0.0, 1.0
        for _ in range(12):
            P = tangents(lift, shrink)
            pts, world = checked(P)
            if seg == "hand":  # keep the palm within reach of the (linearly moving) shoulder
                sh = (1 - ss)[:, None] * base_a + ss[:, None] * base_b
                reach = 0.97 * (d.upper_arm + d.forearm + d.palm)
                if float(np.max(np.linalg.norm(pts - sh, axis=1))) > reach and shrink > 0.05:
                    shrink *= 0.6
                    continue
            if float(np.max(self.scene.penetration(world, include_ground=False))) <= 0.002:
                break
            lift += 0.25
        return P, bezier_extreme(P)

    @staticmethod
    def _pitch_cover(local: np.ndarray, ss: np.ndarray) -> np.ndarray:
        """Check points (N, 3k, 3) of a swinging foot pitched by 0 and +/- PITCH_COVER [rad] about its
        ankle, the amplitude tapering to zero at both ends of the swing (sin(pi s)): mid-air the foot's
        pitch may stray from the slerp between its key rotations, but at lift-off and touchdown it is
        the key-pose's own (the interpolation slerps the rotation in after 15 % of the swing and
        completes it 30 % before touchdown). A constant +/-0.3 rad let the pitched-down toe (or heel)
        of a foot landing on a box top reach into the top, so the obstacle lift grew to its cap: the
        OP3's foot rose 0.19 m to step onto a 0.04 m box."""
        amp = PITCH_COVER * np.sin(np.pi * np.clip(ss, 0.0, 1.0))
        variants = [np.einsum("nij,kj->nki", rot_y(sign * amp), local) for sign in (-1.0, 0.0, 1.0)]
        return np.concatenate(variants, axis=1)

    def _check_points(self, seg: str) -> np.ndarray:
        """Points (k,3) of the segment frame that must clear obstacles while swinging."""
        d = self.skeleton.dims
        if seg == "foot":
            z = -d.ankle_height
            return np.array([[-d.heel_back, 0, z], [d.ball_front, 0, z], [0.0, 0, z]])
        return np.array([[0.0, 0.0, 0.0]])

    def change(self, cur: KeyPose, start: KeyPose, ch: Change, goal: KeyPose, progress: float,
               k: int) -> list[KeyPose]:  # fmt: skip
        """Preparation, transit and touchdown key-poses of one contact change."""
        builder, e = self.builder, ch.effector
        before = dict(cur.contacts)
        stays = {n: c for n, c in before.items() if n != e}
        support = tuple(stays)
        after = dict(stays)
        if ch.new is not None:
            after[e] = ch.new
        target = ch.new.target if ch.new else None
        y_goal = goal.height
        yaw0 = cur.yaw
        yaw_td = ch.new.yaw if (e == "pelvis" and ch.new) else yaw0 + _wrap(goal.yaw - start.yaw) * progress
        if "pelvis" in stays:
            yaw_td = stays["pelvis"].yaw
        lean_goal = start.lean + (goal.lean - start.lean) * progress

        # Preparation ---------------------------------------------------------------
        prep_support = support if e in before else tuple(before)
        if "pelvis" in before:  # seated (moving a limb, or releasing the seat itself)
            ev, i = builder.fit_lean(cur.root, yaw0, cur.lean, before, prep_support, need_balance=True)
        else:
            feet = self._feet(stays)
            if e in FEET and e in before:  # the swing foot may rise on its toes (not a flat sole on a bar)
                feet[e] = (before[e], "heel" if before[e].flat else "toe")

            def h_prep(xy, feet=feet):
                return builder.appendix_a(xy, yaw0, cur.height, y_goal, feet)

            lean = cur.lean if e != "pelvis" else max(cur.lean, 0.5 * lean_goal + 0.15)
            ev, i = builder.place_pelvis(cur.root[:2], yaw0, lean, before, prep_support, h_prep)
        builder.check_reach(ev, i, before, "preparation")
        prep = builder.keypose(ev, i, "preparation", k, e, target, before, prep_support, yaw0)
        shift = self._weight_shift(cur, prep, e, k, target)

        # Touchdown -----------------------------------------------------------------
        td_support = support
        if e == "pelvis" and ch.new is not None:
            # Sitting down: the buttocks touch the seat with the weight still over the staying contacts
            # (controlled sitting, the mirror of the seat-off lean); when no lean achieves that, the
            # seat takes the load at touchdown and the polygon includes it.
            ev, i = builder.fit_lean(builder.seat_root(ch.new), yaw_td, max(lean_goal, 0.3 * prep.lean), after, td_support,
                               need_balance=True)  # fmt: skip
            if ev.margin[i] < self.scenario.settings.balance_margin:
                td_support = tuple(after)
                ev, i = builder.fit_lean(builder.seat_root(ch.new), yaw_td, max(lean_goal, 0.3 * prep.lean), after,
                                   td_support, need_balance=False)  # fmt: skip
        elif "pelvis" in stays:
            ev, i = builder.fit_lean(cur.root, yaw_td, min(prep.lean, max(lean_goal, 0.0)), after, td_support,
                               need_balance=True)  # fmt: skip
        else:
            feet = self._feet(stays)
            if e in FEET and ch.new is not None:
                feet[e] = (ch.new, "heel" if ch.new.flat else "toe")
            y_ref = prep.height

            def h_td(xy, feet=feet, y_ref=y_ref):
                return builder.appendix_a(xy, yaw_td, y_ref, y_goal, feet)

            xy0 = start.root[:2] + progress * (goal.root[:2] - start.root[:2])
            ev, i = builder.place_pelvis(xy0, yaw_td, lean_goal, after, td_support, h_td)
        builder.check_reach(ev, i, after, "touchdown")
        td = builder.keypose(ev, i, "touchdown", k, e, target, after, td_support, yaw_td)

        # Transit -------------------------------------------------------------------
        swing: dict[str, Swing] = {}
        hand_air: dict[str, np.ndarray] = {}
        curve = None
        if e in FEET or e in HANDS:
            curve, s_ext = self._curve(prep, td, e)
            point = bezier(curve, s_ext)
            if e in FEET:
                side = e[0]
                si = self.skeleton.segment_index(f"{side}_foot")
                Ra = self._fk(prep).rotations[0, si]
                Rb = self._fk(td).rotations[0, si]
                t_sw = swing_ratio(curve, s_ext)
                swing[e] = Swing(point, slerp_matrix(Ra, Rb, t_sw), planar=True)
            else:
                hand_air[e] = point
        yaw_tr = yaw0 + 0.5 * _wrap(yaw_td - yaw0)
        lean_tr = 0.5 * (prep.lean + td.lean)
        if e == "pelvis":
            root = 0.5 * (prep.root + td.root)
            ev, i = builder.fit_lean(root, yaw_tr, lean_tr, stays, support, need_balance=True)
        elif "pelvis" in stays:
            ev, i = builder.fit_lean(cur.root, yaw_tr, min(prep.lean, td.lean), stays, support, need_balance=True,
                               swing=swing, hand_air=hand_air)  # fmt: skip
        else:
            feet = self._feet(stays)

            def h_tr(xy, feet=feet):
                return builder.appendix_a(xy, yaw_tr, prep.height, y_goal, feet)

            xy0 = 0.5 * (prep.root[:2] + td.root[:2])
            ev, i = builder.place_pelvis(xy0, yaw_tr, lean_tr, stays, support, h_tr, swing, hand_air)
        if e in FEET:
            # Appendix B: ankle and toe neutral. Our guard: when that leaves the foot more than
            # NEUTRAL_TOLERANCE away from the Slerp rotation (a steep shank, e.g. toward a high
            # pedal), solve the leg to the Slerp rotation instead.
            si = self.skeleton.segment_index(f"{e[0]}_foot")
            R_now = self.skeleton.forward_kinematics(
                ev.q[i : i + 1], ev.roots[i : i + 1], ev.R_root[i : i + 1]
            ).rotations[0, si]
            R_sw = swing[e].R_foot
            angle = np.arccos(np.clip((np.trace(R_now.T @ R_sw) - 1) / 2, -1.0, 1.0))
            if angle > NEUTRAL_TOLERANCE:
                swing[e] = Swing(swing[e].ankle, R_sw, planar=False)
                ev = builder.evaluate(
                    ev.roots[i : i + 1], yaw_tr, ev.leans[i : i + 1], stays, support, swing, hand_air
                )
                i = 0
        transit = builder.keypose(ev, i, "transit", k, e, target, stays, support, yaw_tr, swing, hand_air)
        if e in FEET:  # a foot in the air never needs its ankle beyond the joint limits
            for dof in ("ank_flex", "ank_inv"):
                j = self.skeleton.joint_index(f"{e[0]}_{dof}")
                transit.q[j] = float(np.clip(transit.q[j], self.skeleton.lower[j], self.skeleton.upper[j]))
        transit.curve = curve
        if curve is not None:
            transit.s_ext = float(bezier_extreme(curve))
        return [prep, transit, td] if shift is None else [shift, prep, transit, td]

    def _weight_shift(self, cur: KeyPose, prep: KeyPose, e: str, k: int, target: str | None) -> KeyPose | None:
        """A key-pose before a foot's preparation that rises on its toes: the CoM brought over the
        polygon of the other contacts and that foot's ball (its support once the heel is up), with every
        sole still flat; None when not needed (no heel lift, or the CoM is already there) or not found.

        Our rule. Without it the heel lift and the CoM shift are interpolated together from the
        previous key-pose, so the heel rises while the CoM is still behind the ball: a real robot then
        tips back about its heel instead (the OP3 stepping onto a box fell backwards once its trailing
        heel began to rise with the CoM 44 mm behind that foot's ball)."""
        lift = prep.lifts.get(e, 0.0)
        if e not in FEET or "pelvis" in cur.contacts or lift < SHIFT_LIFT:
            return None
        builder, need = self.builder, self.scenario.settings.balance_margin
        contacts, support = dict(cur.contacts), tuple(cur.contacts)
        lifts = {**{n: 0.0 for n in contacts}, e: lift}
        toe_hull = support_polygon([contacts[n] for n in support], self.skeleton, lifts)
        if len(toe_hull) < 3 or margin(toe_hull, cur.com[:2]) >= need:
            return None
        # candidates: along the line to the preparation's pelvis (lean likewise), each at heights around the
        # line's, capped by the flat feet's reach (Appendix A)
        feet = self._feet(contacts)
        ankles = [self.skeleton.joint_index(f"{n[0]}_ank_flex") for n in feet]
        fallback = None  # the first chunk with an acceptable candidate, for when none keeps its ankles in range
        # the fractions along the line in two chunks, nearest first: the search stops at the first chunk with
        # a candidate whose flat soles' ankles are in range (the same answer as searching the whole grid of 2600
        # candidates at once; usually the first chunk's 325 hold one)
        line = np.linspace(0.0, 1.0, 41)[1:]
        for fractions in (line[:SHIFT_FIRST], line[SHIFT_FIRST:]):
            grid = np.stack(np.meshgrid(fractions, SHIFT_HEIGHTS, SHIFT_LEANS, indexing="ij"))
            ts, dz, dlean = (g.ravel() for g in grid)
            dz = dz * self.skeleton.dims.leg
            roots = cur.root + ts[:, None] * (prep.root - cur.root)
            y_f = np.min([builder.foot_limit(c, roots[:, :2], cur.yaw, "heel") for c, _ in feet.values()], axis=0)
            reach = np.isfinite(y_f) & (roots[:, 2] + dz <= np.where(np.isfinite(y_f), y_f, -np.inf) + 1e-9)
            roots[:, 2] += dz
            leans = cur.lean + ts * (prep.lean - cur.lean) + dlean
            # only a candidate that reaches with every sole flat can be acceptable: the others are not solved.
            # The first candidate is solved all the same: evaluate builds the support polygon from its lifts.
            lifts = builder.planted_lifts(roots, cur.yaw, leans, contacts, support)
            keep = reach & np.all([lifts[n] <= 1e-3 for n in feet], axis=0)
            if not keep.any():
                continue
            keep[0] = True
            roots, leans, ts, dz, dlean, reach = (v[keep] for v in (roots, leans, ts, dz, dlean, reach))
            ev = builder.evaluate(roots, cur.yaw, leans, contacts, support, lifts={n: v[keep] for n, v in lifts.items()})
            flat = np.all([ev.lifts[n] <= 1e-3 for n in feet], axis=0)
            ok = (reach & flat & (ev.excess <= 1e-3) & ev.within_limits()
                  & (margin(toe_hull, ev.com[:, :2]) >= need) & (ev.margin >= need))  # fmt: skip
            # a flat sole's ankle within its dorsiflexion range (a robot's ankle servo stops there; a pose past
            # it is one the robot cannot take with the sole flat), where any candidate allows it
            in_range = np.all([ev.q[:, j] >= self.skeleton.lower[j] for j in ankles], axis=0)
            if (ok & in_range).any():
                return self._shift_pose(ev, ok & in_range, ts, dz, dlean, k, e, target, contacts, support, cur.yaw)
            if fallback is None and ok.any():
                fallback = (ev, ok, ts, dz, dlean)
        if fallback is None:
            return None
        return self._shift_pose(*fallback, k, e, target, contacts, support, cur.yaw)

    def _shift_pose(self, ev, ok, ts, dz, dlean, k, e, target, contacts, support, yaw) -> KeyPose:
        """The ``shift`` key-pose: the nearest acceptable fraction along the line, then the least extra lean
        and height change there."""
        first = ts == ts[int(np.argmax(ok))]
        i = int(np.argmin(np.where(ok & first, dlean + np.abs(dz), np.inf)))
        return self.builder.keypose(ev, i, "shift", k, e, target, contacts, support, yaw)

    # ---------------------------------------------------------------- whole scenario
    def plan(self) -> list[KeyPose]:
        """Every key-pose of the scenario, in order (times not yet assigned)."""
        stance = self.stance(self.scenario.initial)
        kps = [self.static_pose(stance, self.scenario.initial.facing, "initial", 0)]
        for k, spec in enumerate(self.scenario.goals):
            goal_stance = self.stance(spec)
            goal = self.static_pose(goal_stance, spec.facing, "goal", k)
            changes = []
            for e in list(stance) + [e for e in goal_stance if e not in stance]:
                old, new = stance.get(e), goal_stance.get(e)
                if old is None or new is None or not old.same_as(new):
                    changes.append(Change(e, old, new))
            start = kps[-1]
            remaining = list(changes)
            while remaining:
                # The preferred change that can be planned (a later one may need this one first).
                errors: list[PlanningError] = []
                progress = (len(changes) - len(remaining) + 1) / len(changes)
                for ch in self.rank(remaining, kps[-1]):
                    try:
                        poses = self.change(kps[-1], start, ch, goal, progress, k)
                        break
                    except PlanningError as error:
                        errors.append(error)
                else:
                    raise errors[0]
                kps.extend(poses)
                remaining.remove(ch)
            kps.append(goal)
            stance = goal_stance
        return kps
