"""Scenes defined by the client, and the fixed geometry of every scene (for drawing).

``reach`` is the learning demo (``OctopusArmReach-v0``, docs/LEARNING.md): an arm of
:data:`REACH_COMPARTMENTS` compartments lying straight along +x (base at the origin), and a
sequence of five targets above its base half, each higher and closer to the base than the
last, along the path that a sustained contraction swings the arm through. A target pays its
reward when it lies inside a compartment, and the last one ends the episode. Random
activations keep the arm near its rest shape: they touch the first, lowest target now and then
and never the last (a return of about -1.6 out of 200 steps), while the contraction reaches
all five in about twelve steps (about +14.9).

:func:`geometry` tells :mod:`octopus_arm.render` what the observation does not carry: the
base circle, the water surface, the mouth and the targets.  For the built-in scenes it uses
:data:`BUILTIN_GEOMETRY`, which ``tests/test_render.py`` checks against the scene files of
``crates/octopus-sim/scenes``; for ``arm-N`` it follows the simulation's arm generator; for
an inline scene it reads the scene object.
"""

from __future__ import annotations

import copy
import math
from typing import Any, Dict, List, Mapping, Optional, Tuple

__all__ = [
    "REACH",
    "REACH_COMPARTMENTS",
    "REACH_TIME_LIMIT",
    "SCENES",
    "BUILTIN_GEOMETRY",
    "geometry",
    "resolve",
    "reach_scene",
]

#: Compartments of the reach arm.
REACH_COMPARTMENTS = 8
#: Actions per reach episode.
REACH_TIME_LIMIT = 200


def _straight_arm(compartments: int, mass: Tuple[float, float] = (1.0, 0.7)) -> Dict[str, Any]:
    pairs = []
    for j in range(compartments + 1):
        s = j / compartments
        m = mass[0] + s * (mass[1] - mass[0])
        pairs.append(
            {
                "upper": {"mass": m, "position": [float(j), 1.0], "velocity": [0.0, 0.0]},
                "lower": {"mass": m, "position": [float(j), 0.0], "velocity": [0.0, 0.0]},
            }
        )
    return {"pairs": pairs}


#: The targets of ``reach`` (for the default arm) and what each pays.
REACH_TARGETS = [(2.9, 1.35), (2.8, 1.6), (2.65, 1.85), (2.45, 2.05), (2.3, 2.3)]
REACH_REWARDS = (1.0, 1.0, 1.0, 2.0, 10.0)


def reach_scene(
    compartments: int = REACH_COMPARTMENTS,
    time_limit: int = REACH_TIME_LIMIT,
    targets: Optional[List[Tuple[float, float]]] = None,
    rewards: Tuple[float, ...] = REACH_REWARDS,
) -> Dict[str, Any]:
    """The ``reach`` scene as an inline scene object (protocol section 4.2); ``targets``
    default to :data:`REACH_TARGETS` (chosen for the default 8-compartment arm)."""
    if targets is None:
        targets = list(REACH_TARGETS)
    if len(rewards) != len(targets):
        raise ValueError(f"{len(targets)} targets need {len(targets)} rewards, got {len(rewards)}")
    return {
        "name": "reach",
        "task": {
            "kind": "target",
            "time_limit": int(time_limit),
            "step_reward": -0.01,
            "objective": {
                "sequence": [
                    {"target": {"position": [float(x), float(y)], "reward": float(r)}}
                    for (x, y), r in zip(targets, rewards)
                ]
            },
        },
        "arm": _straight_arm(compartments),
    }


#: The default ``reach`` scene.
REACH: Dict[str, Any] = reach_scene()

#: Scene names the client resolves to inline scene objects.
SCENES: Dict[str, Dict[str, Any]] = {"reach": REACH}


def resolve(scene: Any) -> Any:
    """``scene`` as ``make`` takes it: a name of :data:`SCENES` becomes its scene object
    (a copy); anything else is passed through."""
    if isinstance(scene, str) and scene in SCENES:
        return copy.deepcopy(SCENES[scene])
    return scene


#: Fixed geometry of the built-in scenes (``crates/octopus-sim/scenes/*.toml``).
BUILTIN_GEOMETRY: Dict[str, Dict[str, Any]] = {
    "food": {
        "base_pair": ((0.0, 1.0), (0.0, 0.0)),
        "tip": (12.0, 0.5),
        "surface": 5.0,
        "mouth": {"center": (6.0, 4.5), "radii": (1.0, 1.0)},
        "targets": [],
    },
    "target": {
        "base_pair": ((0.08, 1.0), (0.0, 0.0)),
        "tip": (10.01, -0.26),
        "surface": 5.0,
        "mouth": None,
        "targets": [(9.0, -1.0)],
    },
}
BUILTIN_GEOMETRY["legacy-food"] = BUILTIN_GEOMETRY["food"]
BUILTIN_GEOMETRY["legacy-target"] = BUILTIN_GEOMETRY["target"]

_DEFAULT_SURFACE = 5.0


def _targets_of(objective: Mapping[str, Any]) -> List[Tuple[float, float]]:
    if "target" in objective:
        x, y = objective["target"]["position"]
        return [(float(x), float(y))]
    out: List[Tuple[float, float]] = []
    for child in objective.get("sequence", objective.get("choice", [])):
        out.extend(_targets_of(child))
    return out


def _raw_geometry(scene: Any, compartments: int) -> Dict[str, Any]:
    if isinstance(scene, str) and scene in BUILTIN_GEOMETRY:
        return dict(BUILTIN_GEOMETRY[scene])
    if isinstance(scene, str) and scene.startswith("arm-") and scene[4:].isdigit():
        n = int(scene[4:])
        # ArmGenerator::with_compartments: length n, width 1, base pair at x = 0.
        return {
            "base_pair": ((0.0, 1.0), (0.0, 0.0)),
            "tip": (float(n), 0.5),
            "surface": _DEFAULT_SURFACE,
            "mouth": None,
            "targets": [(2.0 / 3.0 * n, -0.25 * n)],
        }
    if isinstance(scene, Mapping):
        pairs = scene["arm"]["pairs"]
        task = scene.get("task", {})
        constants = scene.get("constants") or {}
        mouth = task.get("mouth")
        tip = [0.5 * (a + b) for a, b in zip(pairs[-1]["upper"]["position"], pairs[-1]["lower"]["position"])]
        return {
            "base_pair": (tuple(pairs[0]["upper"]["position"]), tuple(pairs[0]["lower"]["position"])),
            "tip": tuple(tip),
            "surface": float(constants.get("surface_level", _DEFAULT_SURFACE)),
            "mouth": None if mouth is None else {"center": tuple(mouth["center"]), "radii": tuple(mouth["radii"])},
            "targets": _targets_of(task["objective"]) if task.get("kind") == "target" else [],
        }
    # Unknown: a straight arm of unit compartments from the origin, no decorations.
    return {
        "base_pair": ((0.0, 1.0), (0.0, 0.0)),
        "tip": (float(compartments), 0.5),
        "surface": None,
        "mouth": None,
        "targets": [],
    }


def geometry(scene: Any, compartments: int) -> Dict[str, Any]:
    """Base circle, surface, mouth, targets and view bounds of ``scene`` (a name or a scene
    object) for :class:`octopus_arm.render.Renderer`."""
    g = _raw_geometry(resolve(scene), compartments)
    (ux, uy), (lx, ly) = g.pop("base_pair")
    centre = (0.5 * (ux + lx), 0.5 * (uy + ly))
    radius = 0.5 * math.hypot(ux - lx, uy - ly)
    tx, ty = g.pop("tip")
    length = max(math.hypot(tx - centre[0], ty - centre[1]), 1.0)
    # The arm can point anywhere around its base; it mostly works to the right and up.
    x0, x1 = centre[0] - 0.55 * length - 1.0, centre[0] + length + 1.0
    y0, y1 = centre[1] - 0.75 * length - 1.0, centre[1] + 0.75 * length + 1.0
    for x, y in g["targets"] + ([g["mouth"]["center"]] if g["mouth"] else []):
        x0, x1, y0, y1 = min(x0, x - 1.5), max(x1, x + 1.5), min(y0, y - 1.5), max(y1, y + 1.5)
    if g["surface"] is not None:
        y1 = max(y1, g["surface"] + 1.0)
    g.update(base_center=centre, base_radius=radius, bounds=(x0, x1, y0, y1))
    return g
