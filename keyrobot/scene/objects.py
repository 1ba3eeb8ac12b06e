"""The parametric objects: ground, chair, box/platform, bicycle on a stand, ladder.

Local frames: origin on the floor, +x is the object's "front" (a sitter on the chair or a
rider on the bicycle faces +x; a climber faces the ladder along +x; the box has no
front). Target names are listed per class in ``TARGETS`` docstrings; the full name is
``<object name>.<target>``.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from keyrobot.errors import InputError
from keyrobot.scene.base import Geom, Param, SceneObject, Target, box, capsule_between, cylinder

_UP = np.array([0.0, 0.0, 1.0])
_Y = np.array([0.0, 1.0, 0.0])


class Ground(SceneObject):
    """The floor plane z = 0 (no geoms: the simulator owns its floor). Target: ``ground``."""

    kind = "ground"
    PARAMS: ClassVar[dict[str, Param]] = {}

    def _local_geoms(self) -> list[Geom]:
        return []

    def _local_targets(self) -> list[Target]:
        return []

    def targets(self) -> dict[str, Target]:
        """The single target ``ground`` (the plane; a contact gives its own x, y)."""
        return {"ground": Target("ground", np.zeros(3), _UP.copy())}


class Chair(SceneObject):
    """A chair whose seat top centre is above the origin. Targets: ``seat`` (seat top centre),
    ``backrest`` (front face centre), ``armrest_left``/``armrest_right`` when ``armrests`` = 1."""

    kind = "chair"
    PARAMS: ClassVar[dict[str, Param]] = {
        "seat_height": Param(0.45, 0.06, 0.80),
        "seat_depth": Param(0.42, 0.06, 0.60),
        "seat_width": Param(0.46, 0.08, 0.80),
        "seat_thickness": Param(0.04, 0.004, 0.10),
        "backrest_height": Param(0.40, 0.0, 0.80),
        "armrests": Param(0.0, 0.0, 1.0, "flag", length=False),
        "armrest_height": Param(0.22, 0.03, 0.40),
    }

    @property
    def detail(self) -> float:
        """Size factor of the fixed details (legs, backrest, armrests): the seat height over its default,
        so a small chair has thin legs (1 for the default chair)."""
        return self.params["seat_height"] / self.PARAMS["seat_height"].default

    def _local_geoms(self) -> list[Geom]:
        p, k = self.params, self.detail
        h, dep, w, t = p["seat_height"], p["seat_depth"], p["seat_width"], p["seat_thickness"]
        out = [box("seat", (0, 0, h - t / 2), (dep / 2, w / 2, t / 2))]
        for i, (x, y) in enumerate([(1, 1), (1, -1), (-1, 1), (-1, -1)]):
            out.append(cylinder(f"leg{i}", (x * (dep / 2 - 0.03 * k), y * (w / 2 - 0.03 * k), (h - t) / 2), _UP,
                                0.018 * k, (h - t) / 2))  # fmt: skip
        if p["backrest_height"] > 0:
            bh = p["backrest_height"]
            out.append(box("backrest", (-dep / 2 - 0.015 * k, 0, h + bh / 2), (0.015 * k, w / 2, bh / 2)))
        if p["armrests"] >= 0.5:
            ah = p["armrest_height"]
            for side, y in (("left", 1), ("right", -1)):
                out.append(
                    box(f"armrest_{side}", (0, y * (w / 2 + 0.03 * k), h + ah), (dep / 2, 0.03 * k, 0.02 * k))
                )
        return out

    def _local_targets(self) -> list[Target]:
        p = self.params
        h, dep = p["seat_height"], p["seat_depth"]
        out = [
            Target("seat", np.array([0.0, 0.0, h]), _UP.copy()),
            Target(
                "backrest", np.array([-dep / 2, 0.0, h + 0.5 * p["backrest_height"]]), np.array([1.0, 0, 0])
            ),
        ]
        if p["armrests"] >= 0.5:
            for side, y in (("left", 1), ("right", -1)):
                z = h + p["armrest_height"] + 0.02 * self.detail
                out.append(
                    Target(
                        f"armrest_{side}",
                        np.array([0.0, y * (p["seat_width"] / 2 + 0.03 * self.detail), z]),
                        _UP.copy(),
                    )
                )
        return out


class Box(SceneObject):
    """A box or platform resting on the floor, centred on the origin. Target: ``top`` (top centre)."""

    kind = "box"
    PARAMS: ClassVar[dict[str, Param]] = {
        "height": Param(0.20, 0.02, 1.20),
        "depth": Param(0.40, 0.03, 2.00),
        "width": Param(0.60, 0.03, 2.00),
    }

    def _local_geoms(self) -> list[Geom]:
        p = self.params
        return [box("body", (0, 0, p["height"] / 2), (p["depth"] / 2, p["width"] / 2, p["height"] / 2))]

    def _local_targets(self) -> list[Target]:
        return [Target("top", np.array([0.0, 0.0, self.params["height"]]), _UP.copy())]


class Bicycle(SceneObject):
    """A step-through bicycle held upright on a rear stand; origin on the floor under the
    bottom bracket, front wheel toward +x. Targets: ``saddle`` (saddle top), ``handlebar_left``,
    ``handlebar_right`` (grip centres, bars of radius 0.014 m along y), ``pedal_left``,
    ``pedal_right`` (pedal top centres; the right crank at ``crank_angle`` from forward-horizontal,
    positive = up; the left crank opposite)."""

    kind = "bicycle"
    PARAMS: ClassVar[dict[str, Param]] = {
        "wheel_radius": Param(0.34, 0.05, 0.40),
        "wheelbase": Param(1.05, 0.25, 1.30),
        "bottom_bracket_height": Param(0.30, 0.05, 0.40),
        "bottom_bracket_x": Param(0.0, -0.2, 0.2),
        "saddle_height": Param(0.82, 0.14, 1.10),
        "saddle_setback": Param(0.15, 0.0, 0.35),
        "handlebar_height": Param(0.98, 0.17, 1.30),
        "handlebar_reach": Param(0.55, 0.08, 0.80),
        "handlebar_width": Param(0.56, 0.09, 0.80),
        "crank_length": Param(0.17, 0.03, 0.20),
        "crank_angle": Param(0.0, -3.2, 3.2, "rad", length=False),
        "pedal_offset": Param(0.10, 0.012, 0.20),
        "top_tube_height": Param(0.45, 0.07, 0.85),
    }

    def _validate(self) -> None:
        p = self.params
        if p["saddle_height"] <= p["bottom_bracket_height"] + p["crank_length"]:
            raise InputError(
                f"{self.name}.saddle_height must be above the bottom bracket plus the crank length"
            )

    @property
    def detail(self) -> float:
        """Size factor of the fixed details (tubes, stand, rear axle position): the wheelbase over its
        default, so a small bicycle has thin tubes (1 for the default bicycle)."""
        return self.params["wheelbase"] / self.PARAMS["wheelbase"].default

    def _points(self) -> dict[str, np.ndarray]:
        p, c = self.params, self.detail
        bb = np.array([0.0, 0.0, p["bottom_bracket_height"]])
        rear_x = bb[0] - 0.43 * c
        front_x = rear_x + p["wheelbase"]
        axle_z = p["wheel_radius"] + 0.06 * c  # on the stand, wheels 6 cm off the floor
        return {
            "bb": bb,
            "rear": np.array([rear_x, 0.0, axle_z]),
            "front": np.array([front_x, 0.0, axle_z]),
            "seat": np.array([-p["saddle_setback"], 0.0, p["saddle_height"]]),
            "head": np.array([p["handlebar_reach"] - 0.08 * c, 0.0, p["handlebar_height"] - 0.12 * c]),
            "bar": np.array([p["handlebar_reach"], 0.0, p["handlebar_height"]]),
            "low": np.array([0.2 * c, 0.0, p["top_tube_height"]]),
        }

    def _pedal(self, side: float) -> np.ndarray:
        p = self.params
        a = p["crank_angle"] + (0.0 if side < 0 else np.pi)
        return np.array([p["crank_length"] * np.cos(a), side * p["pedal_offset"],
                         p["bottom_bracket_height"] + p["crank_length"] * np.sin(a)])  # fmt: skip

    def _local_geoms(self) -> list[Geom]:
        p, k, c = self.params, self._points(), self.detail
        r = p["wheel_radius"]
        seat_post_top = k["seat"] - np.array([0, 0, 0.04 * c])
        out = [
            cylinder("wheel_rear", k["rear"], _Y, r, 0.018 * c),
            cylinder("wheel_front", k["front"], _Y, r, 0.018 * c),
            capsule_between("seat_tube", k["bb"], seat_post_top, 0.016 * c),
            capsule_between("down_tube", k["bb"], k["low"], 0.018 * c),
            capsule_between("low_tube", k["low"], k["head"], 0.018 * c),
            capsule_between("fork", k["head"], k["front"], 0.014 * c),
            capsule_between("stem", k["head"], k["bar"], 0.014 * c),
            capsule_between("chain_stay", k["bb"], k["rear"], 0.012 * c),
            capsule_between("seat_stay", seat_post_top - np.array([0, 0, 0.15 * c]), k["rear"], 0.011 * c),
            box("saddle", k["seat"] - c * np.array([0.02, 0, 0.025]), (0.13 * c, 0.075 * c, 0.025 * c)),
            capsule_between("handlebar", k["bar"] + np.array([0, -p["handlebar_width"] / 2, 0]),
                            k["bar"] + np.array([0, p["handlebar_width"] / 2, 0]), 0.014 * c),
            box("stand", (k["rear"][0], 0, 0.03 * c), (0.15 * c, 0.25 * c, 0.03 * c)),
        ]  # fmt: skip
        for side, name in ((-1.0, "right"), (1.0, "left")):
            ped = self._pedal(side)
            arm_end = ped - np.array([0, side * 0.05 * c, 0])
            out.append(
                capsule_between(
                    f"crank_{name}", k["bb"] + np.array([0, side * 0.05 * c, 0]), arm_end, 0.012 * c
                )
            )
            out.append(
                box(f"pedal_{name}", ped - np.array([0, 0, 0.012 * c]), (0.05 * c, 0.05 * c, 0.012 * c))
            )
        return out

    def _local_targets(self) -> list[Target]:
        p, k, c = self.params, self._points(), self.detail
        w = p["handlebar_width"] / 2 - 0.05 * c
        out = [Target("saddle", k["seat"].copy(), _UP.copy())]
        for side, name in ((1.0, "left"), (-1.0, "right")):
            out.append(Target(f"handlebar_{name}", k["bar"] + np.array([0, side * w, 0]), _UP.copy(), "bar",
                              0.014 * c, _Y.copy()))  # fmt: skip
            out.append(Target(f"pedal_{name}", self._pedal(side), _UP.copy(), foot_point="ball"))
        return out


class Ladder(SceneObject):
    """A ladder leaning away from the climber (who stands at -x facing +x); rails at y = +/-width/2
    from the origin, tilted by ``incline`` [rad] from vertical toward +x. Targets ``rung[k]``,
    k = 0 at the bottom: the rung axis centre, a bar of radius ``rung_radius``."""

    kind = "ladder"
    PARAMS: ClassVar[dict[str, Param]] = {
        "rung_count": Param(8, 2, 30, "rungs", length=False),
        "rung_spacing": Param(0.30, 0.04, 0.45),
        "first_rung_height": Param(0.30, 0.03, 0.50),
        "width": Param(0.45, 0.07, 0.80),
        "incline": Param(0.26, 0.0, 0.50, "rad", length=False),
        "rung_radius": Param(0.016, 0.003, 0.04),
        "rail_radius": Param(0.025, 0.003, 0.05),
    }

    def _validate(self) -> None:
        if float(self.params["rung_count"]) != int(self.params["rung_count"]):
            raise InputError(f"{self.name}.rung_count must be an integer")

    def rung_center(self, k: int) -> np.ndarray:
        """Centre (3,) [m] of rung k in the object frame."""
        p = self.params
        z = p["first_rung_height"] + k * p["rung_spacing"]
        return np.array([z * np.tan(p["incline"]), 0.0, z])

    def _local_geoms(self) -> list[Geom]:
        p = self.params
        n = int(p["rung_count"])
        top_z = p["first_rung_height"] + (n - 1) * p["rung_spacing"] + p["rung_spacing"]
        top = np.array([top_z * np.tan(p["incline"]), 0.0, top_z])
        out = []
        for side, name in ((1, "left"), (-1, "right")):
            off = np.array([0, side * p["width"] / 2, 0])
            out.append(capsule_between(f"rail_{name}", off + np.array([0, 0, p["rail_radius"]]), top + off,
                                       p["rail_radius"]))  # fmt: skip
        for k in range(n):
            out.append(cylinder(f"rung{k}", self.rung_center(k), _Y, p["rung_radius"], p["width"] / 2))
        return out

    def _local_targets(self) -> list[Target]:
        r = self.params["rung_radius"]
        return [Target(f"rung[{k}]", self.rung_center(k), _UP.copy(), "bar", r, _Y.copy(), foot_point="ball")
                for k in range(int(self.params["rung_count"]))]  # fmt: skip


KINDS: dict[str, type[SceneObject]] = {c.kind: c for c in (Ground, Chair, Box, Bicycle, Ladder)}
