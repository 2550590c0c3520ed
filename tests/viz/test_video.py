"""Videos and the still picture: frame count and size, and agents drawn where the replay
says they are, in their colours."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from searchtrack.errors import ConfigError
from searchtrack.scenario import Scenario
from searchtrack.sim.engine import run_mission
from searchtrack.viz import style
from searchtrack.viz.frames import FRAME_H, FRAME_W, FrameRenderer
from searchtrack.viz.video import frame_times, write_video
from tests.helpers import bad_input, cli

SCENARIO = Scenario().replace(
    map={"env": "open"}, agents={"count": 3}, targets={"count": 2}, cap_s=40, seed=2
)


@pytest.fixture(scope="module")
def replay():
    return run_mission(SCENARIO, "nearest-frontier", replay=True).replay


def _colour_at(frame: np.ndarray, px: np.ndarray) -> np.ndarray:
    c, r = np.rint(px).astype(int)
    return frame[r - 1 : r + 2, c - 1 : c + 2].reshape(-1, 3).astype(float).mean(axis=0)


def _assert_agents_drawn(frame: np.ndarray, renderer: FrameRenderer, xy: np.ndarray, tol: float):
    px = renderer.pixel_of(xy)
    for a in range(len(xy)):
        want = np.array(style.hex_rgb(style.agent_colour(a)), dtype=float)
        got = _colour_at(frame, px[a])
        assert np.abs(got - want).max() < tol, (a, got, want)


def test_frame_times():
    class Fake:
        duration_s = 40.0

    times = frame_times(Fake(), fps=10, speed=10)  # type: ignore[arg-type]
    assert len(times) == 41 and times[-1] == 40.0
    times = frame_times(Fake(), fps=5, speed=20, t_from=10, t_to=30)  # type: ignore[arg-type]
    np.testing.assert_allclose(times, [10, 14, 18, 22, 26, 30])
    for kwargs in ({"fps": 0}, {"speed": -1}, {"t_from": 50}, {"t_from": 20, "t_to": 10}):
        with pytest.raises(ConfigError):
            frame_times(Fake(), **kwargs)  # type: ignore[arg-type]


def test_frame_shows_agents_at_their_recorded_positions(replay):
    renderer = FrameRenderer(replay)
    try:
        for t in (0.0, 17.3, 40.0):
            frame = renderer.draw(t)
            assert frame.shape == (FRAME_H, FRAME_W, 3)
            xy = replay.agent_xy[replay.step_at(t)]
            _assert_agents_drawn(frame, renderer, xy, tol=12)
        # The disc moved with the agent: at t = 0 agent 0's old place no longer has its colour
        # once it has gone more than a disc's width away.
        far = np.linalg.norm(replay.agent_xy[:, 0] - replay.agent_xy[0, 0], axis=1) > 3.0
        if far.any():
            t_far = float(replay.t[np.flatnonzero(far)[0]])
            frame = renderer.draw(t_far)
            want = np.array(style.hex_rgb(style.agent_colour(0)), dtype=float)
            old = _colour_at(frame, renderer.pixel_of(replay.agent_xy[0, 0]))
            assert np.abs(old - want).max() > 30
    finally:
        renderer.close()


def test_mp4_has_the_frames_asked_for(replay, tmp_path):
    import imageio_ffmpeg

    path = write_video(replay, tmp_path / "m.mp4", fps=5, speed=10, t_from=10, t_to=30)
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    assert meta["size"] == (FRAME_W, FRAME_H)
    frames = [np.frombuffer(f, dtype=np.uint8).reshape(FRAME_H, FRAME_W, 3) for f in reader]
    assert len(frames) == len(frame_times(replay, 5, 10, 10, 30)) == 11
    # Frame 5 shows t = 20 s; H.264 shifts colours a little.
    renderer = FrameRenderer(replay)
    try:
        _assert_agents_drawn(frames[5], renderer, replay.agent_xy[replay.step_at(20.0)], tol=40)
    finally:
        renderer.close()
    assert not list(tmp_path.glob(".*part*"))


def test_gif_from_the_command_line(replay, tmp_path, capsys):
    src = replay.save(tmp_path / "m.replay")
    out = tmp_path / "m.gif"
    code, stdout, err = cli(
        ["replay", src, "--video", out, "--fps", "4", "--speed", "20", "--quiet"], capsys
    )
    assert code == 0, err
    assert f"video written to {out}" in stdout
    with Image.open(out) as gif:
        assert gif.size == (FRAME_W, FRAME_H)
        assert gif.n_frames == len(frame_times(replay, 4, 20)) == 9
    assert "--video" in bad_input(["replay", src, "--video", tmp_path / "m.avi"], capsys)
    assert "--speed" in bad_input(["replay", src, "--video", out, "--speed", "0"], capsys)


def test_still_picture_keeps_working(tmp_path, capsys):
    out = tmp_path / "still.png"
    code, _, err = cli(
        ["run", "--env", "open", "--agents", "2", "--targets", "1", "--seed", "1", "--cap-s",
         "20", "--render", out],
        capsys,
    )  # fmt: skip
    assert code == 0, err
    with Image.open(out) as im:
        assert im.size[0] > 1000


def test_ellipses_are_the_2_sigma_contours():
    """Axes and outline of the drawn ellipse: every outline point x has xᵀ P⁻¹ x = 4, the
    width is the major axis and the angle points along it."""
    rng = np.random.default_rng(0)
    covs = [a @ a.T for a in rng.normal(size=(50, 2, 2))] + [np.diag([4.0, 1.0])]
    w, h, deg = style.ellipse_2sigma(*np.array([[c[0, 0], c[0, 1], c[1, 1]] for c in covs]).T)
    for c, wk, hk, dk in zip(covs, w, h, deg, strict=True):
        vals, vecs = np.linalg.eigh(c)
        np.testing.assert_allclose([wk, hk], 4.0 * np.sqrt(vals[::-1]))
        axis = np.array([np.cos(np.radians(dk)), np.sin(np.radians(dk))])
        assert abs(abs(axis @ vecs[:, 1]) - 1.0) < 1e-9
        pts = style.ellipse_outline(c[0, 0], c[0, 1], c[1, 1], points=40)
        np.testing.assert_allclose(np.einsum("ni,ij,nj->n", pts, np.linalg.inv(c), pts), 4.0)
    assert deg[-1] == 0.0 and (w[-1], h[-1]) == (8.0, 4.0)
