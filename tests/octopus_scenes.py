"""Scene helpers for the integration tests: small inline scenes and the built-in TOML files."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence

REPO = Path(__file__).resolve().parent.parent
SCENE_DIR = REPO / "crates" / "octopus-sim" / "scenes"


def straight_arm(compartments: int, width: float = 1.0, mass: Sequence[float] = (1.0, 0.7)) -> Dict[str, Any]:
    """A straight arm along +x with unit-length compartments, lower base node at (0, 0)."""
    pairs = []
    for j in range(compartments + 1):
        s = j / compartments
        m = mass[0] + s * (mass[1] - mass[0])
        pairs.append(
            {
                "upper": {"mass": m, "position": [float(j), width]},
                "lower": {"mass": m, "position": [float(j), 0.0]},
            }
        )
    return {"pairs": pairs}


MINI_MOUTH = {"center": [-3.0, -3.0], "radii": [1.0, 1.0]}


def mini_food_scene(
    compartments: int = 3,
    time_limit: int = 50,
    food: Optional[List[List[float]]] = None,
    mouth: Optional[Dict[str, Any]] = None,
    reward: float = 10.0,
    name: str = "mini-food",
) -> Dict[str, Any]:
    """A food scene with a small arm; food defaults to one piece far from the mouth."""
    positions = food if food is not None else [[compartments + 3.0, 3.0]]
    return {
        "name": name,
        "task": {
            "kind": "food",
            "time_limit": time_limit,
            "step_reward": -0.01,
            "mouth": copy.deepcopy(mouth or MINI_MOUTH),
            "food": [{"mass": 1.0, "position": list(p), "reward": reward} for p in positions],
        },
        "arm": straight_arm(compartments),
    }


def mini_target_scene(
    compartments: int = 3,
    time_limit: int = 50,
    target: Sequence[float] = (2.0, -2.0),
    reward: float = 10.0,
    name: str = "mini-target",
) -> Dict[str, Any]:
    """A target scene with a small arm and one target (by default below the arm)."""
    return {
        "name": name,
        "task": {
            "kind": "target",
            "time_limit": time_limit,
            "step_reward": -0.01,
            "objective": {"target": {"position": list(target), "reward": reward}},
        },
        "arm": straight_arm(compartments),
    }


def builtin_scene(name: str) -> Dict[str, Any]:
    """The built-in scene file ``crates/octopus-sim/scenes/<name>.toml`` as a JSON-ready dict."""
    try:
        import tomllib  # Python 3.11+
    except ImportError:  # pragma: no cover
        import pytest

        tomllib = pytest.importorskip("tomli")
    path = SCENE_DIR / f"{name}.toml"
    with open(path, "rb") as f:
        return tomllib.load(f)


def compartment_centroid(observation: Sequence[float], names: Sequence[str], j: int) -> List[float]:
    """Centre of compartment ``j`` (between node pairs ``j`` and ``j + 1``, ``j >= 1``) read from
    an observation by the spec's component names."""
    idx = {n: i for i, n in enumerate(names)}
    xs, ys = [], []
    for side in ("upper", "lower"):
        for k in (j, j + 1):
            xs.append(observation[idx[f"{side}[{k}].x"]])
            ys.append(observation[idx[f"{side}[{k}].y"]])
    return [sum(xs) / 4.0, sum(ys) / 4.0]


def node_positions(observation: Sequence[float], names: Sequence[str]) -> List[List[float]]:
    idx = {n: i for i, n in enumerate(names)}
    out = []
    k = 1
    while f"upper[{k}].x" in idx:
        for side in ("upper", "lower"):
            out.append([observation[idx[f"{side}[{k}].x"]], observation[idx[f"{side}[{k}].y"]]])
        k += 1
    return out
