"""The HTML mission viewer: one self-contained file, and what a real browser shows of it.

The browser tests drive Debian's Chromium through playwright (never a downloaded browser) and
check the picture against the replay: an agent's colour must be on the screenshot's pixel where
the replay puts that agent, computed here from the canvas's bounding box and the documented
transform (the map's extent fills the canvas, x right, y up).
"""

from __future__ import annotations

import html
import io
import json
import re
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from searchtrack.errors import ConfigError
from searchtrack.replay import Replay
from searchtrack.scenario import Scenario
from searchtrack.sim.engine import run_mission
from searchtrack.viz import style
from searchtrack.viz.html import html_document, html_path, iframe_html, unpack_array, write_html

#: Largest difference per RGB channel between a drawn colour and the one asked for.
COLOUR_TOL = 24
VIEWPORT = {"width": 1100, "height": 800}


def small_scenario() -> Scenario:
    return Scenario().replace(
        map={"env": "open"}, agents={"count": 2}, targets={"count": 2}, cap_s=40, seed=3
    )


@pytest.fixture(scope="module")
def replay() -> Replay:
    rep = run_mission(small_scenario(), "hybrid-plus", replay=True).replay
    assert rep is not None
    return rep


@pytest.fixture(scope="module")
def viewer_file(replay: Replay, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_html(replay, tmp_path_factory.mktemp("viewer") / "mission.html")


def embedded_payload(text: str) -> dict[str, Any]:
    m = re.search(r'<script type="application/json" id="searchtrack-data">(.*?)</script>', text)
    assert m, "no embedded data element"
    return json.loads(m.group(1))


# ---------------------------------------------------------------------- the file


def test_the_file_loads_nothing_from_elsewhere(viewer_file: Path) -> None:
    text = viewer_file.read_text(encoding="utf-8")
    assert not re.search(r"https?://", text)
    assert not re.search(r"<script[^>]*\ssrc\s*=", text, re.IGNORECASE)
    assert not re.search(r"<link[^>]*\shref\s*=", text, re.IGNORECASE)
    assert not re.search(r"@import|url\(", text)
    assert "{{" not in text, "a template placeholder was left unfilled"


def test_the_file_embeds_the_mission(viewer_file: Path, replay: Replay) -> None:
    payload = embedded_payload(viewer_file.read_text(encoding="utf-8"))
    arrays = payload["arrays"]
    np.testing.assert_array_equal(
        unpack_array(arrays["agent_xy"]), replay.agent_xy.astype(np.float32)
    )
    np.testing.assert_array_equal(
        unpack_array(arrays["target_xy"]), replay.target_xy.astype(np.float32)
    )
    np.testing.assert_array_equal(unpack_array(arrays["belief_p"]), replay["belief/p"])
    np.testing.assert_array_equal(unpack_array(arrays["t"]), replay.t)
    np.testing.assert_array_equal(
        unpack_array(arrays["map_occupied"]).astype(bool), replay["map/occupied"]
    )
    assert payload["meta"]["duration_s"] == replay.duration_s
    assert payload["metrics"]["steps"] == replay.metrics["steps"]
    # The look comes from style.py, not from constants copied into the page.
    s = payload["style"]
    assert s["agent_colours"] == [style.agent_colour(a) for a in range(replay.meta["n_agents"])]
    assert s["legend"] == [list(e) for e in style.LEGEND]
    assert s["belief_stops"] == [list(b) for b in style.BELIEF_STOPS]


def test_html_path_checks_the_name_before_any_work(tmp_path: Path, replay: Replay) -> None:
    with pytest.raises(ConfigError, match=r"--html .*\.txt.*\.html"):
        html_path(tmp_path / "mission.txt")
    with pytest.raises(ConfigError, match="unknown extension"):
        write_html(replay, tmp_path / "mission.txt")
    assert not list(tmp_path.iterdir())
    assert html_path(tmp_path) == tmp_path / "mission.html"
    assert html_path(tmp_path / "Mission.HTML") == tmp_path / "Mission.HTML"


def test_the_iframe_holds_the_whole_page(replay: Replay) -> None:
    frame = iframe_html(replay)
    m = re.fullmatch(r'<iframe srcdoc="([^"]*)"[^>]*></iframe>', frame, re.DOTALL)
    assert m, frame[:200]
    assert html.unescape(m.group(1)) == html_document(replay)
    assert replay._repr_html_() == frame


def test_a_title_is_escaped(tmp_path: Path, replay: Replay) -> None:
    text = write_html(replay, tmp_path / "t.html", title="<b>a & b</b>").read_text("utf-8")
    assert "<title>&lt;b&gt;a &amp; b&lt;/b&gt;</title>" in text
    assert "<b>a & b</b>" not in text


@pytest.mark.slow
def test_a_full_city_mission_gives_a_small_file(tmp_path: Path) -> None:
    sc = Scenario().replace(
        map={"env": "city2"}, agents={"count": 8}, targets={"count": 10}, seed=1
    )
    rep = run_mission(sc, "hybrid-plus", replay=True).replay
    assert rep is not None
    size = write_html(rep, tmp_path / "city2.html").stat().st_size
    assert size < 3_000_000, f"{size / 1e6:.1f} MB"


# ---------------------------------------------------------------------- in a browser


@pytest.fixture(scope="module")
def browser() -> Any:
    sync_api = pytest.importorskip(
        "playwright.sync_api", reason="playwright not installed: pip install playwright"
    )
    exe = shutil.which("chromium") or "/usr/bin/chromium"
    if not Path(exe).is_file():
        pytest.skip("Chromium not installed: apt install chromium")
    with sync_api.sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=exe, args=["--no-sandbox"])
        yield b
        b.close()


@dataclass
class Viewer:
    """A page showing a viewer file, with every console error and page error it raised."""

    page: Any
    errors: list[str] = field(default_factory=list)

    def wait_ready(self) -> None:
        self.page.wait_for_function("() => window.searchtrack !== undefined")
        self.page.evaluate("window.searchtrack.ready.then(() => true)")

    def slide_to(self, t: float) -> None:
        """Move the time slider as a user would: set its value, then an ``input`` event."""
        self.page.eval_on_selector(
            "#time",
            "(el, t) => { el.value = String(t); el.dispatchEvent(new Event('input')); }",
            round(t, 6),
        )

    def screenshot(self) -> np.ndarray:
        from PIL import Image

        png = self.page.screenshot()
        return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))

    def canvas_box(self) -> dict[str, float]:
        box = self.page.locator("#map").bounding_box()
        assert box is not None
        return box


def open_viewer(browser: Any, path: Path) -> Viewer:
    page = browser.new_page(viewport=VIEWPORT)
    v = Viewer(page)
    page.on("console", lambda msg: v.errors.append(msg.text) if msg.type == "error" else None)
    page.on("pageerror", lambda exc: v.errors.append(f"page error: {exc}"))
    page.goto(path.as_uri())
    v.wait_ready()
    return v


@pytest.fixture
def viewer(browser: Any, viewer_file: Path) -> Any:
    v = open_viewer(browser, viewer_file)
    yield v
    v.page.close()


def world_to_page(replay: Replay, box: dict[str, float], xy: np.ndarray) -> np.ndarray:
    """Page pixel of world point ``xy`` by the documented transform: the map's extent fills
    the canvas's bounding box, x to the right, y up."""
    m = replay.meta["map"]
    (x0, y0), res, (rows, cols) = m["origin_m"], m["resolution_m"], m["shape"]
    w_m, h_m = cols * res, rows * res
    return np.array([
        box["x"] + (xy[0] - x0) / w_m * box["width"],
        box["y"] + (y0 + h_m - xy[1]) / h_m * box["height"],
    ])  # fmt: skip


def pixel(img: np.ndarray, p: np.ndarray) -> np.ndarray:
    return img[int(p[1]), int(p[0])].astype(int)


def is_colour(rgb: np.ndarray, colour: str) -> bool:
    return bool(np.abs(rgb - np.array(style.hex_rgb(colour))).max() <= COLOUR_TOL)


def clear_steps(replay: Replay, min_gap_m: float = 2.0) -> np.ndarray:
    """Steps where no two agents, and no agent and target, are within ``min_gap_m``."""
    a, tg = replay.agent_xy, replay.target_xy
    d_aa = np.linalg.norm(a[:, :, None] - a[:, None, :], axis=-1)
    d_aa[:, np.arange(a.shape[1]), np.arange(a.shape[1])] = np.inf
    d_at = np.nan_to_num(np.linalg.norm(a[:, :, None] - tg[:, None, :], axis=-1), nan=np.inf)
    return np.flatnonzero((d_aa.min(axis=(1, 2)) > min_gap_m) & (d_at.min(axis=(1, 2)) > min_gap_m))


def test_the_page_starts_without_errors(viewer: Viewer, replay: Replay) -> None:
    page = viewer.page
    assert page.evaluate("searchtrack.time()") == 0
    assert page.locator("#clock").inner_text().startswith("t = 0.0 s")
    assert page.locator("#error").is_hidden()
    assert page.locator("#legend li").count() == len(style.LEGEND)
    assert page.locator("#metrics tr").count() == len(replay.metrics)
    assert float(page.locator("#time").get_attribute("max")) == replay.duration_s
    assert float(page.locator("#time").get_attribute("step")) == replay.meta["dt_s"]
    assert viewer.errors == []


def test_agents_are_drawn_where_the_replay_puts_them(viewer: Viewer, replay: Replay) -> None:
    page, n = viewer.page, replay.meta["n_agents"]
    steps = clear_steps(replay)
    first = steps[(replay.t[steps] >= 5.0)][0]
    moved = np.linalg.norm(replay.agent_xy[steps] - replay.agent_xy[first], axis=-1).min(axis=1)
    later = steps[moved > 3.0]
    assert later.size, "the test mission has no pair of times where every agent moved"
    second = later[0]

    shown: dict[int, np.ndarray] = {}
    for k in (first, second):
        t = float(replay.t[k])
        viewer.slide_to(t)
        assert page.evaluate("searchtrack.time()") == pytest.approx(t, abs=1e-6)
        assert page.evaluate(f"searchtrack.stepAt({t})") == k
        assert page.locator("#clock").inner_text().startswith(f"t = {t:.1f} s")
        img, box = viewer.screenshot(), viewer.canvas_box()
        shown[k] = np.array([world_to_page(replay, box, replay.agent_xy[k, a]) for a in range(n)])
        for a in range(n):
            p = shown[k][a]
            xy = [float(v) for v in replay.agent_xy[k, a]]
            own = np.array(page.evaluate("xy => searchtrack.worldToCanvas(...xy)", xy))
            own += [box["x"], box["y"]]
            np.testing.assert_allclose(own, p, atol=0.5)
            rgb = pixel(img, p)
            assert is_colour(rgb, style.agent_colour(a)), (t, a, p, rgb)
    assert (np.linalg.norm(shown[second] - shown[first], axis=1) > 10).all()

    # With the layers that use the agents' colours off (unticked like a user), the agents'
    # old places no longer show their colours.
    for name in ("footprints", "paths", "tracks", "assignments"):
        page.uncheck(f"#layer-{name}")
    img = viewer.screenshot()
    for a in range(n):
        assert is_colour(pixel(img, shown[second][a]), style.agent_colour(a))
        assert not is_colour(pixel(img, shown[first][a]), style.agent_colour(a))
    assert viewer.errors == []


def test_play_advances_the_time_and_pause_stops_it(viewer: Viewer, replay: Replay) -> None:
    page = viewer.page
    viewer.slide_to(1.0)
    page.select_option("#speed", "10")
    start = time.monotonic()
    page.click("#play")
    page.wait_for_function("() => searchtrack.time() > 3", timeout=5000)
    assert page.evaluate("searchtrack.playing()")
    page.click("#play")
    elapsed = time.monotonic() - start
    t = page.evaluate("searchtrack.time()")
    assert 3 < t <= 1.0 + 10 * elapsed + 0.5
    assert not page.evaluate("searchtrack.playing()")
    page.wait_for_timeout(200)
    assert page.evaluate("searchtrack.time()") == t
    assert float(page.locator("#time").input_value()) == pytest.approx(t, abs=replay.meta["dt_s"])
    assert page.locator("#clock").inner_text().startswith(f"t = {t:.1f} s")

    # Played to the end, it stops there.
    page.select_option("#speed", "100")
    viewer.slide_to(replay.duration_s - 2)
    page.click("#play")
    page.wait_for_function("() => !searchtrack.playing()", timeout=5000)
    assert page.evaluate("searchtrack.time()") == replay.duration_s
    assert viewer.errors == []


def test_tooltips_name_what_is_under_the_mouse(viewer: Viewer, replay: Replay) -> None:
    k = int(clear_steps(replay)[len(replay.t) // 4])
    viewer.slide_to(float(replay.t[k]))
    box = viewer.canvas_box()
    x, y = world_to_page(replay, box, replay.agent_xy[k, 1])
    viewer.page.mouse.move(x, y)
    tip = viewer.page.locator("#tooltip")
    assert tip.is_visible()
    assert tip.inner_text().startswith("agent 1 at")
    assert "tracks:" in tip.inner_text()
    x, y = world_to_page(replay, box, replay.target_xy[k, 0])
    viewer.page.mouse.move(x, y)
    assert tip.inner_text().startswith("target 0 at")
    assert "first detected at" in tip.inner_text()
    viewer.page.mouse.move(box["x"] + box["width"] + 50, box["y"])
    assert tip.is_hidden()
    assert viewer.errors == []


def walled(replay: Replay, occlusion: bool) -> Replay:
    """The small replay with a wall 1.5 m east of agent 0's start, to cast footprints on."""
    arrays = dict(replay.arrays)
    occ = np.array(replay["map/occupied"])
    m = replay.meta["map"]
    res, (x0, y0) = m["resolution_m"], m["origin_m"]
    ax, ay = replay.agent_xy[0, 0]
    col = int((ax + 1.5 - x0) / res)
    row0, row1 = int((ay - 3 - y0) / res), int((ay + 3 - y0) / res)
    occ[row0:row1, col : col + 3] = True
    arrays["map/occupied"] = occ
    return Replay({**replay.meta, "occlusion": occlusion}, arrays)


@pytest.mark.parametrize("occlusion", [True, False])
def test_footprints_are_cast_as_in_style(
    browser: Any, replay: Replay, tmp_path: Path, occlusion: bool
) -> None:
    rep = walled(replay, occlusion)
    v = open_viewer(browser, write_html(rep, tmp_path / "walled.html"))
    try:
        m = rep.meta["map"]
        for a in range(rep.meta["n_agents"]):
            xy = rep.agent_xy[0, a].astype(np.float32).astype(float)
            want = style.footprint_polygon(
                rep["map/occupied"], m["origin_m"], m["resolution_m"], xy,
                float(rep["agents/range_m"][a]), occlusion=occlusion,
            )  # fmt: skip
            got = np.array(v.page.evaluate(f"searchtrack.footprint({a}, 0)"))
            np.testing.assert_allclose(got, want, atol=1e-4)
        radius = np.linalg.norm(
            np.array(v.page.evaluate("searchtrack.footprint(0, 0)")) - rep.agent_xy[0, 0], axis=1
        )
        if occlusion:
            assert radius.min() < 2.0  # the wall cuts the footprint
        else:
            np.testing.assert_allclose(radius, rep["agents/range_m"][0], atol=1e-3)
        assert v.errors == []
    finally:
        v.page.close()


def test_the_iframe_viewer_runs(browser: Any, replay: Replay) -> None:
    page = browser.new_page(viewport=VIEWPORT)
    errors: list[str] = []
    page.on("console", lambda msg: errors.append(msg.text) if msg.type == "error" else None)
    page.on("pageerror", lambda exc: errors.append(str(exc)))
    try:
        page.set_content(f"<!DOCTYPE html><html><body>{iframe_html(replay)}</body></html>")
        frame = page.frames[1]
        frame.wait_for_function("() => window.searchtrack !== undefined")
        frame.evaluate("searchtrack.ready.then(() => true)")
        assert frame.evaluate("searchtrack.seek(12.3)") == pytest.approx(12.3)
        assert errors == []
    finally:
        page.close()


def with_tracks(replay: Replay) -> Replay:
    """The small replay with made-up tracks of target 0 at every step: agent 0's 3 m north of
    the target and HQ's 3 m east of it, each with a 2 m (2σ) circle."""
    k = len(replay.t)
    tx, ty = np.nan_to_num(replay.target_xy[:, 0].T)
    step = np.arange(k)
    rows = {
        "step": np.repeat(step, 2),
        "owner": np.tile([0, -1], k),
        "label": np.zeros(2 * k, dtype=np.int32),
        "x": np.column_stack([tx, tx + 3.0]).ravel(),
        "y": np.column_stack([ty + 3.0, ty]).ravel(),
        "vx": np.zeros(2 * k),
        "vy": np.zeros(2 * k),
        "pxx": np.ones(2 * k),
        "pxy": np.zeros(2 * k),
        "pyy": np.ones(2 * k),
    }
    arrays = dict(replay.arrays) | {f"tracks/{c}": v for c, v in rows.items()}
    return Replay(dict(replay.meta), arrays)


def test_tracks_are_drawn_in_their_owners_colours(
    browser: Any, replay: Replay, tmp_path: Path
) -> None:
    rep = with_tracks(replay)
    gap = np.linalg.norm(rep.agent_xy - rep.target_xy[:, :1], axis=-1).min(axis=1)
    k = int(np.flatnonzero(np.isfinite(gap) & (gap > 8.0))[0])
    v = open_viewer(browser, write_html(rep, tmp_path / "tracks.html"))
    try:
        v.slide_to(float(rep.t[k]))
        img, box = v.screenshot(), v.canvas_box()
        tx, ty = rep.target_xy[k, 0]
        own = world_to_page(rep, box, np.array([tx, ty + 3.0]))
        hq = world_to_page(rep, box, np.array([tx + 3.0, ty]))
        assert is_colour(pixel(img, own), style.agent_colour(0))
        assert is_colour(pixel(img, hq), style.HQ_TRACK_COLOUR)
        x, y = world_to_page(rep, box, rep.agent_xy[k, 0])
        v.page.mouse.move(x, y)
        assert "tracks: target 0" in v.page.locator("#tooltip").inner_text()
        v.page.uncheck("#layer-tracks")
        img = v.screenshot()
        assert not is_colour(pixel(img, own), style.agent_colour(0))
        assert v.errors == []
    finally:
        v.page.close()
