"""The replay page in a real headless browser: Debian's chromium driven by Selenium.

`make browser` installs chromium and chromium-driver (CI does, in .ci/run). Without them the
tests skip, saying why — except under CI (the ``CI`` variable set), where they fail.
"""

from __future__ import annotations

import io
import os
import shutil
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from matplotlib.colors import to_rgb
from PIL import Image

from pursuit.policies.replay import SCALE, record_episodes, write_replay
from pursuit.policies.rollout import Trajectory

TOL = 0.5 / SCALE + 1e-9  # the page holds thousandths
FLAGS = (
    "--headless",
    "--no-sandbox",  # CI runs as root
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",  # the network is closed: no update or sync noise
    "--disable-component-update",
    "--disable-sync",
    "--window-size=1400,1000",
    "--force-device-scale-factor=1",  # one screenshot pixel per CSS pixel
)


def _unavailable(why: str) -> None:
    if os.environ.get("CI"):
        pytest.fail(f"{why}; CI must run the browser tests (.ci/run calls `make browser`)")
    pytest.skip(f"{why}; `make browser` installs them (Debian packages, as root)")


@pytest.fixture(scope="module")
def driver(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
    except ImportError:
        _unavailable("selenium is not installed (the test/dev extras hold it)")
    browser, chromedriver = shutil.which("chromium"), shutil.which("chromedriver")
    if browser is None or chromedriver is None:
        _unavailable("chromium or chromedriver is not on the PATH")
    opts = webdriver.ChromeOptions()
    opts.binary_location = browser  # with both paths given, Selenium downloads nothing
    for flag in FLAGS:
        opts.add_argument(flag)
    opts.add_argument(f"--user-data-dir={tmp_path_factory.mktemp('chromium-profile')}")
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    drv = webdriver.Chrome(service=Service(executable_path=chromedriver), options=opts)
    yield drv
    drv.quit()


@pytest.fixture(scope="module")
def trajs() -> list[Trajectory]:
    """Three games with moving obstacles, rays that hit, collisions; then one with captures."""
    moving = {"num_obstacles": 6, "obstacle_speed": 0.1}
    games = record_episodes("greedy", "flee", "paper", moving, seed=1, episodes=3)
    return [*games, *record_episodes("greedy", "still", "exp3", seed=0)]


@pytest.fixture(scope="module")
def page(driver: Any, trajs: list[Trajectory], tmp_path_factory: pytest.TempPathFactory) -> Any:
    path = write_replay(trajs, tmp_path_factory.mktemp("replay") / "replay.html")
    driver.get(path.as_uri())
    return driver


def _api(drv: Any, call: str) -> Any:
    return drv.execute_script(f"return window.pursuitReplay.{call};")


def _check_drawn(drv: Any, traj: Trajectory, episode: int, t: int) -> None:
    """What the page drew is state ``t`` of ``traj``: agents, headings, obstacles, rays,
    and the numbers in the agents table."""
    d = _api(drv, "drawn()")
    assert (d["episode"], d["step"]) == (episode, t)
    xy = np.array([[a["x"], a["y"]] for a in d["agents"]])
    np.testing.assert_allclose(xy, traj.positions[t], rtol=0, atol=TOL)
    heads = np.array([a["heading"] for a in d["agents"]])
    np.testing.assert_allclose(heads, traj.headings[t], rtol=0, atol=TOL)
    obst = np.array([[o["x"], o["y"], o["r"]] for o in d["obstacles"]]).reshape(-1, 3)
    np.testing.assert_allclose(obst, traj.obstacles[t], rtol=0, atol=TOL)
    np.testing.assert_allclose(np.array(d["rays"]), traj.readings[t], rtol=0, atol=TOL)
    canvas = drv.find_element("id", "arena")
    assert canvas.get_attribute("data-step") == str(t)
    rows = drv.find_elements("css selector", "#agents tbody tr")
    shown = [[float(r.find_element("class name", c).text) for c in ("x", "y")] for r in rows]
    np.testing.assert_allclose(shown, traj.positions[t], rtol=0, atol=1e-3)


def _slide(drv: Any, t: int) -> None:
    """Set the slider as a drag does: a new value, then an ``input`` event."""
    slider = drv.find_element("id", "step")
    drv.execute_script(
        "arguments[0].value = arguments[1];"
        "arguments[0].dispatchEvent(new Event('input', {bubbles: true}));",
        slider,
        str(t),
    )


def _screenshot(drv: Any) -> np.ndarray:
    return np.asarray(Image.open(io.BytesIO(drv.get_screenshot_as_png())).convert("RGB"))


def test_page_loads_without_console_errors(page: Any, trajs: list[Trajectory]) -> None:
    logs = page.get_log("browser")
    severe = [e for e in logs if e["level"] == "SEVERE"]
    assert not severe, severe
    assert _api(page, "errors") == []
    assert _api(page, "numEpisodes()") == len(trajs)
    assert _api(page, "numSteps()") == trajs[0].num_steps
    # nothing was fetched: no script, style, font or image from anywhere
    assert page.execute_script("return performance.getEntriesByType('resource').length") == 0
    _check_drawn(page, trajs[0], 0, 0)


def test_slider_moves_the_agents_to_the_recorded_positions(
    page: Any, trajs: list[Trajectory]
) -> None:
    from selenium.webdriver.common.keys import Keys

    page.find_element("id", "episode")  # the page is up
    traj, last = trajs[0], trajs[0].num_steps
    for t in (1, 17, last, 0, 31):
        _slide(page, t)
        _check_drawn(page, traj, 0, t)
    slider = page.find_element("id", "step")
    slider.send_keys(Keys.HOME)
    _check_drawn(page, traj, 0, 0)
    for t in (1, 2, 3):  # keyboard on the focused slider: the browser's own input events
        slider.send_keys(Keys.ARROW_RIGHT)
        _check_drawn(page, traj, 0, t)
    page.find_element("id", "prev").click()
    _check_drawn(page, traj, 0, 2)
    assert not [e for e in page.get_log("browser") if e["level"] == "SEVERE"]


def test_agents_are_drawn_at_their_pixels_in_their_colours(
    page: Any, trajs: list[Trajectory]
) -> None:
    """The screenshot's pixel at each agent's reported place has the agent's colour."""
    traj = trajs[0]
    pos = traj.positions
    gaps = np.linalg.norm(pos[:, :, None] - pos[:, None], axis=-1) + np.eye(pos.shape[1]) * 1e9
    t = int(np.argmax(gaps.min(axis=(1, 2))))  # the state whose agents are furthest apart
    _slide(page, t)
    _check_drawn(page, traj, 0, t)
    img = _screenshot(page)
    left, top = page.execute_script(
        "const c = document.getElementById('arena'), r = c.getBoundingClientRect();"
        "return [r.left + c.clientLeft, r.top + c.clientTop];"
    )
    agents = _api(page, "drawn()")["agents"]
    script = "return JSON.parse(document.getElementById('replay-data').textContent)"
    colors = page.execute_script(f"{script}.episodes[0].colors;")
    px = np.array([[a["px"], a["py"]] for a in agents])
    apart = np.linalg.norm(px[:, None] - px[None], axis=-1) + np.eye(len(px)) * 1e9
    assert apart.min() > 25  # no marker, heading line or label of another agent on top
    for i, (x, y) in enumerate(px):
        got = img[round(top + y), round(left + x)] / 255
        np.testing.assert_allclose(got, to_rgb(colors[i]), atol=0.05, err_msg=agents[i]["name"])
    # and those places are where the recorded positions lie in the arena's drawn frame
    x0, x1, y0, y1 = _frame(img, left, top, page.find_element("id", "arena").size["width"])
    half = traj.scenario().half
    want_x = x0 + (pos[t, :, 0] + half) / (2 * half) * (x1 - x0)
    want_y = y0 + (half - pos[t, :, 1]) / (2 * half) * (y1 - y0)
    origin = np.array([left, top])
    np.testing.assert_allclose(px + origin, np.stack([want_x, want_y], -1), atol=1.5)


def _frame(img: np.ndarray, left: float, top: float, size: int) -> tuple[float, ...]:
    """Left, right, top, bottom of the arena's black frame in the screenshot (pixel centres):
    the only lines of the canvas that are dark along most of their length."""
    box = img[round(top) : round(top) + size, round(left) : round(left) + size].max(axis=-1)
    dark = box < 160  # the anti-aliased 1.2 px frame; obstacles are lighter (about 180)

    def ends(lines: np.ndarray) -> tuple[float, float]:
        assert len(lines) >= 2, "no arena frame drawn"
        lo, hi = lines[lines <= lines[0] + 2], lines[lines >= lines[-1] - 2]
        return float(lo.mean()), float(hi.mean())

    (x0, x1), (y0, y1) = (
        ends(np.flatnonzero(dark.mean(0) > 0.6)),
        ends(np.flatnonzero(dark.mean(1) > 0.6)),
    )
    return round(left) + x0, round(left) + x1, round(top) + y0, round(top) + y1


def test_episode_selector_switches_episodes(page: Any, trajs: list[Trajectory]) -> None:
    from selenium.webdriver.support.select import Select

    _slide(page, 12)
    select = Select(page.find_element("id", "episode"))
    for k in (2, 3, 1):
        select.select_by_index(k)
        t = min(12, trajs[k].num_steps)
        _check_drawn(page, trajs[k], k, t)
        assert page.find_element("id", "episodeTitle").text.startswith(trajs[k].info["scenario"])
    select.select_by_index(0)
    _check_drawn(page, trajs[0], 0, 12)


def test_events_show_and_the_log_jumps(page: Any, trajs: list[Trajectory]) -> None:
    from selenium.webdriver.support.select import Select

    Select(page.find_element("id", "episode")).select_by_index(3)  # the game with captures
    traj = trajs[3]
    first = int(traj.first_in_range[traj.first_in_range > 0].min())
    items = page.find_elements("css selector", "#log li")
    assert items and items[0].text.startswith((f"step {first}:", f"steps {first}–"))
    items[0].click()
    _check_drawn(page, traj, 3, first)
    events = page.find_element("id", "stepEvents").text
    assert "within attack range" in events and "(new)" in events
    Select(page.find_element("id", "episode")).select_by_index(0)


def test_play_advances_and_pause_stops(page: Any, trajs: list[Trajectory]) -> None:
    from selenium.webdriver.support.select import Select
    from selenium.webdriver.support.ui import WebDriverWait

    _slide(page, 0)
    speed = Select(page.find_element("id", "speed"))
    speed.select_by_value("10")  # 5 s for the episode: the pause below lands before its end
    page.find_element("id", "play").click()
    WebDriverWait(page, 20, poll_frequency=0.05).until(lambda d: _api(d, "step()") >= 3)
    page.find_element("id", "play").click()  # pause
    assert not _api(page, "playing()")
    t = _api(page, "step()")
    assert 3 <= t < trajs[0].num_steps
    time.sleep(0.5)  # a timer left running would have drawn about 5 more steps by now
    assert _api(page, "step()") == t
    _check_drawn(page, trajs[0], 0, t)
    speed.select_by_value("50")
    page.find_element("id", "play").click()  # runs on to the end and stops there
    last = trajs[0].num_steps
    WebDriverWait(page, 30, poll_frequency=0.05).until(lambda d: not _api(d, "playing()"))
    assert _api(page, "step()") == last
    _check_drawn(page, trajs[0], 0, last)


def test_screenshot_is_not_blank(page: Any, tmp_path: Path) -> None:
    _slide(page, 20)
    img = _screenshot(page)
    (tmp_path / "replay.png").write_bytes(page.get_screenshot_as_png())
    left, top, size = page.execute_script(
        "const c = document.getElementById('arena'), r = c.getBoundingClientRect();"
        "return [r.left + c.clientLeft, r.top + c.clientTop, c.clientWidth];"
    )
    arena = img[round(top) : round(top + size), round(left) : round(left + size)].reshape(-1, 3)
    assert arena.std() > 10
    assert len(np.unique(arena // 8, axis=0)) > 30  # several distinct colours
    r, g, b = arena.astype(int).T
    assert ((r - b > 80) & (r - g > 80)).sum() > 30  # pursuers' reds
    assert ((b - r > 80) & (b > 120)).sum() > 10  # evaders' blues
    assert not [e for e in page.get_log("browser") if e["level"] == "SEVERE"]
