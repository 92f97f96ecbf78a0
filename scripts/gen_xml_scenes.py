#!/usr/bin/env python3
"""Writes the 2006-format XML scenes of crates/octopus-sim/scenes/2006/.

They are scene files in the format of the 2006 program (its config.xsd), as its users keep
them: a set of target scenes whose arm starts at different angles, and the food scene of the
2006 ``settings.xml``. The arm, masses and constants are those of the built-in scenes
(crates/octopus-sim/scenes/*.toml, themselves the 2006 files): ``reach-m50.xml`` is the
``target`` arm turned by -50 degrees about its base centre, and so on from -50 to +50 in
steps of 10, with the target of target-example.xml. ``settings.xml`` is the built-in ``food``
written back as XML.

Run from the repository root: ``python3 scripts/gen_xml_scenes.py``. The output is
deterministic; a test checks that every file loads and validates.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
SCENES = REPO / "crates" / "octopus-sim" / "scenes"
OUT = SCENES / "2006"

# Scene constant names and their 2006 elements, in the order of the 2006 files.
CONSTANTS = [
    ("friction_tangential", "frictionTangential"),
    ("friction_perpendicular", "frictionPerpendicular"),
    ("pressure", "pressure"),
    ("gravity", "gravity"),
    ("surface_level", "surfaceLevel"),
    ("muscle_active", "muscleActive"),
    ("muscle_passive", "musclePassive"),
    ("muscle_min_length", "muscleNormalizedMinLength"),
    ("muscle_damping", "muscleDamping"),
    ("repulsion_constant", "repulsionConstant"),
    ("repulsion_power", "repulsionPower"),
    ("repulsion_threshold", "repulsionThreshold"),
]


def num(x: float) -> str:
    """A number as the 2006 files write it: plain, without a needless fraction."""
    if x == int(x) and abs(x) < 1e15:
        return str(int(x))
    return repr(x)


def duple(p) -> str:
    return f"{num(p[0])} {num(p[1])}"


def constants_xml(c: dict) -> str:
    lines = [f"    <{xml}>{num(c[name])}</{xml}>" for name, xml in CONSTANTS]
    # Read but never used by the 2006 program; the files always carried it.
    lines.insert(5, "    <buoyancy>0.08</buoyancy>")
    return "<constants>\n" + "\n".join(lines) + "\n</constants>"


def arm_xml(pairs) -> str:
    out = ["<arm>"]
    for p in pairs:
        out.append("  <nodePair>")
        for side in ("upper", "lower"):
            n = p[side]
            v = n.get("velocity", [0.0, 0.0])
            out.append(
                f"    <{side} velocity='{duple(v)}' position='{duple(n['position'])}' "
                f"mass='{num(n['mass'])}' />"
            )
        out.append("  </nodePair>")
    out.append("</arm>")
    return "\n".join(out)


def rotated(pairs, degrees: float):
    """The arm turned rigidly by ``degrees`` about the centre of its base pair."""
    base = pairs[0]
    cx = 0.5 * (base["upper"]["position"][0] + base["lower"]["position"][0])
    cy = 0.5 * (base["upper"]["position"][1] + base["lower"]["position"][1])
    a = math.radians(degrees)
    c, s = math.cos(a), math.sin(a)

    def turn(p):
        x, y = p[0] - cx, p[1] - cy
        return [round(cx + c * x - s * y, 4), round(cy + s * x + c * y, 4)]

    return [
        {side: {"mass": p[side]["mass"], "position": turn(p[side]["position"])} for side in ("upper", "lower")}
        for p in pairs
    ]


def document(comment: str, constants: str, task: str, arm: str) -> str:
    return (
        '<?xml version="1.0" encoding="UTF-8"?>\n\n'
        f"<!-- {comment} -->\n"
        "<config>\n\n"
        f"{constants}\n\n"
        "<environment>\n\n"
        f"{task}\n\n"
        f"{arm}\n\n"
        "</environment>\n"
        "</config>\n"
    )


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    target = tomllib.loads((SCENES / "target.toml").read_text())
    t = target["task"]
    goal = t["objective"]["target"]
    task = (
        f'<targetTask timeLimit="{t["time_limit"]}" stepReward="{num(t["step_reward"])}">\n'
        f'    <target position="{duple(goal["position"])}" reward="{num(goal["reward"])}" />\n'
        "</targetTask>"
    )
    for degrees in range(-50, 51, 10):
        tag = ("m" if degrees < 0 else "p") + f"{abs(degrees):02d}"
        text = document(
            f"target-example.xml with the arm turned by {degrees} degrees about its base centre "
            "(scripts/gen_xml_scenes.py)",
            constants_xml(target["constants"]),
            task,
            arm_xml(rotated(target["arm"]["pairs"], degrees)),
        )
        (OUT / f"reach-{tag}.xml").write_text(text)

    food = tomllib.loads((SCENES / "food.toml").read_text())
    f = food["task"]
    m = f["mouth"]
    x, y = m["center"][0] - m["radii"][0], m["center"][1] - m["radii"][1]
    lines = [
        f'<foodTask timeLimit="{f["time_limit"]}" stepReward="{num(f["step_reward"])}">',
        f'    <mouth x="{num(x)}" y="{num(y)}" width="{num(2 * m["radii"][0])}" '
        f'height="{num(2 * m["radii"][1])}" />',
    ]
    for piece in f["food"]:
        lines.append(
            f'    <food velocity="{duple(piece.get("velocity", [0.0, 0.0]))}" '
            f'position="{duple(piece["position"])}" mass="{num(piece["mass"])}" '
            f'reward="{num(piece["reward"])}" />'
        )
    lines.append("</foodTask>")
    text = document(
        "the food scene of the 2006 settings.xml (scripts/gen_xml_scenes.py)",
        constants_xml(food["constants"]),
        "\n".join(lines),
        arm_xml(food["arm"]["pairs"]),
    )
    (OUT / "settings.xml").write_text(text)


if __name__ == "__main__":
    main()
