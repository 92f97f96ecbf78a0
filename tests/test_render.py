"""``render_mode="rgb_array"``: frames drawn from the observation look like the arm, the scene
geometry the client assumes matches the scene files, and Gymnasium's RecordVideo writes a file."""

from __future__ import annotations

import math

import pytest

np = pytest.importorskip("numpy")
gymnasium = pytest.importorskip("gymnasium")

import octopus_arm.gym  # noqa: E402,F401  (registers the ids)
from octopus_arm import render, scenes  # noqa: E402
from octopus_arm.gym import OctopusArmEnv  # noqa: E402
from octopus_scenes import builtin_scene  # noqa: E402


@pytest.mark.parametrize("name", ["food", "target"])
def test_builtin_geometry_matches_the_scene_files(name):
    scene = builtin_scene(name)
    table = scenes.BUILTIN_GEOMETRY[name]
    pairs = scene["arm"]["pairs"]
    assert tuple(pairs[0]["upper"]["position"]) == table["base_pair"][0]
    assert tuple(pairs[0]["lower"]["position"]) == table["base_pair"][1]
    tip = [0.5 * (a + b) for a, b in zip(pairs[-1]["upper"]["position"], pairs[-1]["lower"]["position"])]
    assert tip == pytest.approx(table["tip"])
    assert scene["constants"]["surface_level"] == table["surface"]
    mouth = scene["task"].get("mouth")
    assert (mouth and {"center": tuple(mouth["center"]), "radii": tuple(mouth["radii"])}) == (table["mouth"] or None)
    if scene["task"]["kind"] == "target":
        assert table["targets"] == [tuple(scene["task"]["objective"]["target"]["position"])]
    # An inline copy of the scene gives the same geometry as the name.
    inline, named = scenes.geometry(scene, len(pairs) - 1), scenes.geometry(name, len(pairs) - 1)
    assert inline.keys() == named.keys()
    for key in inline:
        if key in ("mouth", "targets"):
            assert inline[key] == named[key], key
        else:
            assert inline[key] == pytest.approx(named[key]), key


def colour_pixels(frame: np.ndarray, colour, tol: int = 40) -> np.ndarray:
    return np.abs(frame.astype(int) - np.array(colour)).sum(axis=2) < tol


def test_rgb_array_frames_draw_the_arm_where_it_is(server):
    env = OctopusArmEnv("food", server.host, server.port, render_mode="rgb_array")
    try:
        obs, _ = env.reset(seed=0)
        frame = env.render()
        assert frame.dtype == np.uint8 and frame.shape == (360, 480, 3)
        r = env._renderer
        # Every node of the arm lies on the dark outline or inside a compartment, which is
        # neither water nor air.
        upper, lower = r.nodes(obs)
        cv = render.Canvas(r.width, r.height, r.bounds, ss=1)
        for p in np.vstack([upper, lower]):
            x, y = cv.px(p)
            patch = frame[int(y) - 2 : int(y) + 3, int(x) - 2 : int(x) + 3]
            assert colour_pixels(patch, render.OUTLINE, 60).any(), f"no outline near node {p}"
        assert colour_pixels(frame, render.WATER, 3).mean() > 0.4
        assert colour_pixels(frame, render.FOOD, 30).sum() > 20, "the food is drawn"
        # Contracting the dorsal muscles colours the upper edge dark; the frame changes.
        action = np.zeros(env.action_space.shape)
        action[0::3] = 1.0
        env.step(action)
        after = env.render()
        assert not np.array_equal(after, frame)
        assert colour_pixels(after, render.MAGMA[-1], 40).sum() > colour_pixels(frame, render.MAGMA[-1], 40).sum()
    finally:
        env.close()


def test_frames_are_cheap_to_draw():
    # Not a timing assertion: the number of polygon fills per frame stays proportional to the
    # compartments (one quad, a rung and a few edge segments each).
    g = scenes.geometry("arm-10", 10)
    names = ["theta", "omega"] + [f"{s}[{j}].{c}" for s in ("upper", "lower") for j in range(1, 11) for c in "x y vx vy".split()]
    r = render.Renderer(g, names)
    calls = []
    original = render.Canvas.polygon

    def counting(self, pts, colour):
        calls.append(1)
        return original(self, pts, colour)

    render.Canvas.polygon = counting
    try:
        obs = np.zeros(len(names))
        obs[0] = math.pi / 2
        for j in range(10):
            for k, side_y in (("upper", 1.0), ("lower", 0.0)):
                i = names.index(f"{k}[{j + 1}].x")
                obs[i], obs[i + 1] = j + 1.0, side_y
        frame = r.draw(obs)
    finally:
        render.Canvas.polygon = original
    assert frame.shape == (360, 480, 3)
    assert len(calls) < 10 * 12


def test_record_video_writes_a_file(server, tmp_path):
    pytest.importorskip("moviepy")
    from gymnasium.wrappers import RecordVideo

    env = gymnasium.make("OctopusArmTarget-v0", host=server.host, port=server.port, render_mode="rgb_array")
    env = RecordVideo(env, str(tmp_path), episode_trigger=lambda e: e == 0, video_length=10, disable_logger=True)
    try:
        env.reset(seed=0)
        for _ in range(12):
            env.step(env.action_space.sample())
    finally:
        env.close()
    videos = list(tmp_path.glob("*.mp4"))
    assert videos and videos[0].stat().st_size > 1000, list(tmp_path.iterdir())


def test_vector_env_renders_one_frame_per_arm(server):
    from octopus_arm.vector import OctopusArmVectorEnv

    envs = OctopusArmVectorEnv(2, "target", server.host, server.port, render_mode="rgb_array")
    try:
        envs.reset(seed=[1, 2])
        frames = envs.render()
        assert len(frames) == 2 and frames[0].shape == (360, 480, 3)
    finally:
        envs.close()
