"""RGB frames of the arm, drawn on the client from observations with numpy.

The server's own renderer (``octopus render``, crate ``octopus-render``) draws recordings; this
module draws live frames for Gymnasium's ``render_mode="rgb_array"`` (``RecordVideo``,
``HumanRendering``) in the same style and colours: water below the surface, air above, the
mouth, food and targets, the base, and the arm as its compartments, filled and edged in the
activation colour map (magma, pale = relaxed, dark = contracted) of the last action.

Everything needed is in the observation (base angle, every node, every food piece) except the
scene's fixed geometry (base circle, surface level, mouth, targets), which
:func:`octopus_arm.scenes.geometry` gives for built-in, generated and inline scenes.  Shapes
are filled with a vectorised point-in-polygon test on a twice-as-large canvas, then averaged
down (anti-aliasing): about a millisecond a frame.
"""

from __future__ import annotations

from typing import Any, Dict, Optional, Sequence, Tuple

import numpy as np

from . import scenes

__all__ = ["Renderer", "activation_colour"]

# The colours of crates/octopus-render/src/colormap.rs.
MAGMA = np.array(
    [
        (0xFC, 0xFD, 0xBF),
        (0xFE, 0xCF, 0x92),
        (0xFE, 0x9F, 0x6D),
        (0xF7, 0x70, 0x5C),
        (0xDE, 0x49, 0x68),
        (0xB7, 0x37, 0x79),
        (0x8C, 0x29, 0x81),
        (0x64, 0x1A, 0x80),
        (0x3B, 0x0F, 0x70),
    ],
    dtype=np.float64,
)
AIR = (0xF7, 0xF9, 0xFC)
WATER = (0xD9, 0xEA, 0xF5)
SURFACE = (0x3A, 0x7C, 0xA5)
OUTLINE = (0x3D, 0x23, 0x2C)
FOOD = (0x2F, 0x9E, 0x44)
MOUTH = (0xE0, 0x9F, 0x1F)
TARGET = (0xD6, 0x27, 0x28)
MUTED = (0x6B, 0x6F, 0x7A)


def activation_colour(a: float) -> Tuple[float, float, float]:
    """The magma colour of activation ``a`` (clamped to [0, 1]), as octopus-render."""
    t = float(np.clip(a, 0.0, 1.0)) if np.isfinite(a) else 0.0
    x = t * (len(MAGMA) - 1)
    i = min(int(x), len(MAGMA) - 2)
    f = x - i
    c = MAGMA[i] + (MAGMA[i + 1] - MAGMA[i]) * f
    return (float(c[0]), float(c[1]), float(c[2]))


def _mix(colour: Sequence[float], background: Sequence[float], alpha: float) -> Tuple[float, ...]:
    return tuple(alpha * c + (1 - alpha) * b for c, b in zip(colour, background))


class Canvas:
    """A float RGB image with a scene-to-pixel mapping (equal scales, y up)."""

    def __init__(self, width: int, height: int, bounds: Tuple[float, float, float, float], ss: int) -> None:
        self.ss = ss
        self.w, self.h = width * ss, height * ss
        x0, x1, y0, y1 = bounds
        self.scale = min(self.w / (x1 - x0), self.h / (y1 - y0))
        self.left = (self.w - self.scale * (x1 - x0)) / 2 - x0 * self.scale
        self.top = (self.h - self.scale * (y1 - y0)) / 2 + y1 * self.scale
        self.img = np.empty((self.h, self.w, 3), dtype=np.float64)

    def px(self, p: np.ndarray) -> np.ndarray:
        """Pixel coordinates (x right, y down) of scene points ``p`` (..., 2)."""
        p = np.asarray(p, dtype=np.float64)
        return np.stack([self.left + p[..., 0] * self.scale, self.top - p[..., 1] * self.scale], axis=-1)

    def polygon(self, pts: np.ndarray, colour: Sequence[float]) -> None:
        """Fills the polygon of pixel points ``pts`` (even-odd rule)."""
        x0 = max(int(np.floor(pts[:, 0].min())), 0)
        x1 = min(int(np.ceil(pts[:, 0].max())) + 1, self.w)
        y0 = max(int(np.floor(pts[:, 1].min())), 0)
        y1 = min(int(np.ceil(pts[:, 1].max())) + 1, self.h)
        if x0 >= x1 or y0 >= y1:
            return
        xs = np.arange(x0, x1) + 0.5
        ys = (np.arange(y0, y1) + 0.5)[:, None]
        inside = np.zeros((y1 - y0, x1 - x0), dtype=bool)
        for (ax, ay), (bx, by) in zip(pts, np.roll(pts, -1, axis=0)):
            if ay == by:
                continue
            crosses = (ay > ys) != (by > ys)
            xcross = ax + (ys - ay) * (bx - ax) / (by - ay)
            inside ^= crosses & (xs < xcross)
        self.img[y0:y1, x0:x1][inside] = colour

    def segment(self, a: np.ndarray, b: np.ndarray, width: float, colour: Sequence[float]) -> None:
        """A thick line from pixel ``a`` to ``b`` with round ends."""
        d = b - a
        n = float(np.hypot(*d))
        half = width * self.ss / 2
        if n > 1e-9:
            off = np.array([-d[1], d[0]]) / n * half
            self.polygon(np.array([a + off, b + off, b - off, a - off]), colour)
        self.disc(a, half, colour)
        self.disc(b, half, colour)

    def path(self, pts: np.ndarray, width: float, colour: Sequence[float]) -> None:
        for a, b in zip(pts[:-1], pts[1:]):
            self.segment(a, b, width, colour)

    def disc(self, c: np.ndarray, r: float, colour: Sequence[float], ring: float = 0.0) -> None:
        """A filled disc of pixel radius ``r`` (a ring of that width when ``ring``)."""
        x0, x1 = max(int(c[0] - r - 1), 0), min(int(c[0] + r + 2), self.w)
        y0, y1 = max(int(c[1] - r - 1), 0), min(int(c[1] + r + 2), self.h)
        if x0 >= x1 or y0 >= y1:
            return
        xs = np.arange(x0, x1) + 0.5 - c[0]
        ys = (np.arange(y0, y1) + 0.5)[:, None] - c[1]
        d2 = xs * xs + ys * ys
        mask = d2 <= r * r
        if ring:
            inner = max(r - ring * self.ss, 0.0)
            mask &= d2 >= inner * inner
        self.img[y0:y1, x0:x1][mask] = colour

    def ellipse(self, c: np.ndarray, rx: float, ry: float, colour: Sequence[float], ring: float = 0.0) -> None:
        x0, x1 = max(int(c[0] - rx - 1), 0), min(int(c[0] + rx + 2), self.w)
        y0, y1 = max(int(c[1] - ry - 1), 0), min(int(c[1] + ry + 2), self.h)
        if x0 >= x1 or y0 >= y1:
            return
        xs = (np.arange(x0, x1) + 0.5 - c[0]) / rx
        ys = ((np.arange(y0, y1) + 0.5)[:, None] - c[1]) / ry
        d2 = xs * xs + ys * ys
        mask = d2 <= 1.0
        if ring:
            t = ring * self.ss / max(min(rx, ry), 1e-9)
            mask &= d2 >= (1 - t) ** 2
        self.img[y0:y1, x0:x1][mask] = colour

    def image(self) -> np.ndarray:
        """The frame as ``uint8`` (height, width, 3), averaged down from the canvas."""
        s = self.ss
        h, w = self.h // s, self.w // s
        small = self.img[: h * s, : w * s].reshape(h, s, w, s, 3).mean(axis=(1, 3))
        return np.clip(small + 0.5, 0, 255).astype(np.uint8)


class Renderer:
    """Draws frames of one scene.

    Args:
        geometry: The scene's fixed geometry (:func:`octopus_arm.scenes.geometry`).
        names: The observation's component names (from the spec), which say where
            each node and food piece is.
        width, height: Frame size in pixels.
    """

    def __init__(self, geometry: Dict[str, Any], names: Sequence[str], width: int = 480, height: int = 360) -> None:
        self.geometry = geometry
        self.width, self.height = width, height
        self.compartments = sum(1 for n in names if n.startswith("upper[") and n.endswith(".x"))
        self.food = sum(1 for n in names if n.startswith("food[") and n.endswith(".x"))
        c = self.compartments
        self._upper = 2 + 4 * np.arange(c)
        self._lower = 2 + 4 * (c + np.arange(c))
        self._food = 2 + 4 * (2 * c + np.arange(self.food))
        self.bounds = geometry["bounds"]
        self._window: Any = None

    @classmethod
    def for_env(cls, env: Any) -> "Renderer":
        """A renderer for an :class:`~octopus_arm.gym.OctopusArmEnv` or vector env."""
        names = env.octopus_spec["observation_space"]["names"]
        return cls(scenes.geometry(env._scene, len([n for n in names if n.startswith("upper[") and n.endswith(".x")])), names)

    def nodes(self, obs: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Upper and lower node positions, base pair first, from an observation."""
        g = self.geometry
        theta = float(obs[0])
        u = np.array([np.cos(theta), np.sin(theta)]) * g["base_radius"]
        centre = np.asarray(g["base_center"], dtype=np.float64)
        upper = np.vstack([centre + u, np.stack([obs[self._upper], obs[self._upper + 1]], axis=1)])
        lower = np.vstack([centre - u, np.stack([obs[self._lower], obs[self._lower + 1]], axis=1)])
        return upper, lower

    def draw(self, obs: np.ndarray, action: Optional[np.ndarray] = None, info: Optional[Dict[str, Any]] = None) -> np.ndarray:
        """One frame for observation ``obs``; ``action`` colours the muscles (relaxed when
        ``None``)."""
        obs = np.asarray(obs, dtype=np.float64)
        g = self.geometry
        cv = Canvas(self.width, self.height, self.bounds, ss=2)
        surface = g.get("surface")
        if surface is None:
            cv.img[:] = WATER
        else:
            sy = int(np.clip(cv.px(np.array([0.0, surface]))[1], 0, cv.h))
            cv.img[:sy] = AIR
            cv.img[sy:] = WATER
            cv.img[max(sy - cv.ss, 0) : sy + cv.ss] = SURFACE
        mouth = g.get("mouth")
        if mouth is not None:
            c = cv.px(np.asarray(mouth["center"]))
            rx, ry = mouth["radii"][0] * cv.scale, mouth["radii"][1] * cv.scale
            cv.ellipse(c, rx, ry, _mix(MOUTH, WATER, 0.22))
            cv.ellipse(c, rx, ry, MOUTH, ring=2.0)
        base = cv.px(np.asarray(g["base_center"]))
        cv.disc(base, g["base_radius"] * 1.15 * cv.scale, _mix(MUTED, WATER, 0.35))
        for t in g.get("targets", ()):
            p = cv.px(np.asarray(t))
            r = max(0.2 * cv.scale, 4.0 * cv.ss)
            cv.disc(p, r, _mix(TARGET, WATER, 0.35))
            cv.disc(p, r, TARGET, ring=2.0)
        self._arm(cv, obs, action)
        for k in range(self.food):
            i = self._food[k]
            p = cv.px(obs[i : i + 2])
            r = max(0.2 * cv.scale, 4.0 * cv.ss)
            cv.disc(p, r, FOOD)
            cv.disc(p, r, OUTLINE, ring=1.5)
        return cv.image()

    def _arm(self, cv: Canvas, obs: np.ndarray, action: Optional[np.ndarray]) -> None:
        c = self.compartments
        upper, lower = self.nodes(obs)
        pu, pl = cv.px(upper), cv.px(lower)
        act = np.zeros((c, 3)) if action is None else np.asarray(action, dtype=np.float64).reshape(c, 3)
        for j in range(c):
            quad = np.array([pu[j], pu[j + 1], pl[j + 1], pl[j]])
            cv.polygon(quad, activation_colour(act[j, 1]))
        for j in range(c + 1):
            cv.segment(pu[j], pl[j], 1.0, _mix(OUTLINE, activation_colour(0.0), 0.55))
        cv.path(pu, 7.0, OUTLINE)
        cv.path(pl, 7.0, OUTLINE)
        for j in range(c):
            cv.segment(pu[j], pu[j + 1], 4.0, activation_colour(act[j, 0]))
            cv.segment(pl[j], pl[j + 1], 4.0, activation_colour(act[j, 2]))
        cv.segment(pu[c], pl[c], 3.0, OUTLINE)

    def show(self, frame: np.ndarray) -> None:
        """Shows ``frame`` in a matplotlib window (``render_mode="human"``)."""
        try:
            import matplotlib.pyplot as plt
        except ImportError as exc:  # pragma: no cover - optional dependency
            raise ImportError("render_mode='human' needs matplotlib (pip install matplotlib)") from exc
        if self._window is None:
            plt.ion()
            fig, ax = plt.subplots()
            ax.set_axis_off()
            self._window = (fig, ax.imshow(frame))
        else:
            self._window[1].set_data(frame)
        self._window[0].canvas.draw_idle()
        plt.pause(0.001)

    def close(self) -> None:
        if self._window is not None:
            try:
                import matplotlib.pyplot as plt

                plt.close(self._window[0])
            except Exception:  # pragma: no cover - best effort
                pass
            self._window = None
