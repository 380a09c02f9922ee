"""The episode viewer: thruster_biped.viewer.write_html's page opened in headless Chromium
(Debian's chromium and chromium-driver, scripts/install-system-deps.sh; driven by selenium with
that driver, no browser download), train/viewer.py's command and the benchmark's failure pages,
and the recordings they read (each thruster's thrust, pushes, window ends, the vector env's
trajectories).

Without the browser the browser tests fail (they do not skip): CI installs it."""

from __future__ import annotations

import base64
import copy
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import thruster_biped
from thruster_biped import InvalidParameterError, model, viewer

from helpers import headless_chromium
from thruster_biped.train import benchmark
from thruster_biped.train import viewer as command

GAIT_STEPS = 20
MAX_PAGE_BYTES = 3_000_000


def guarded_default_law_episode(**kwargs: Any) -> dict[str, Any]:
    """A recorded single-env episode, up to 20 gait steps, of the default thrust law in the
    windows and the NMPC's stance guard in single support (the zero action of the residual env
    around them: the benchmark's ``default:single_support=guard``) on the two-thruster robot
    with its thrust through the whole gait."""
    env = thruster_biped.ThrusterBipedEnv(record_trajectory=True, max_gait_steps=GAIT_STEPS, thrusters="pair",
                                          thrust_phases="gait", residual=thruster_biped.Residual(single_support="guard"),
                                          **kwargs)
    env.reset(seed=3)
    while True:
        _, _, terminated, truncated, _ = env.step(np.zeros(2, np.float32))
        if terminated or truncated:
            return env.trajectory()


PUSHED = "guarded default law, pushes"


@pytest.fixture(scope="module")
def episodes() -> dict[str, dict[str, Any]]:
    """Two 20-gait-step episodes: the recovery law's walk (simulate_walk) and the guarded default
    law with a push of up to 0.03 N s in each single support."""
    walk = model.simulate_walk(GAIT_STEPS)
    pushed = guarded_default_law_episode(push_probability=1.0, push_impulse=0.03)
    assert walk["completed_steps"] == GAIT_STEPS and pushed["completed_steps"] == GAIT_STEPS
    return {"recovery law (simulate_walk)": walk, PUSHED: pushed}


@pytest.fixture(scope="module")
def page(episodes: dict[str, dict[str, Any]], tmp_path_factory: pytest.TempPathFactory) -> Path:
    return viewer.write_html(tmp_path_factory.mktemp("viewer") / "page.html", episodes)


# ---------------------------------------------------------------------------------------------
# The recordings the page reads


def test_the_recording_has_each_thrusters_thrust_the_pushes_and_the_window_end_errors(episodes) -> None:
    pushed = episodes[PUSHED]
    n = pushed["time"].size
    assert pushed["thrusts"].shape == (n, 2)
    # The thrusters' forces add up to the recorded net force: both thrusters at the torso mass,
    # 30 degrees either side of the torso axis, pushing towards the hip.
    plant = pushed["plant"]
    np.testing.assert_allclose(plant["thruster_direction"], [math.pi - math.pi / 6, math.pi + math.pi / 6])
    q = pushed["qe"][:, 0] + pushed["qe"][:, 1] + pushed["qe"][:, 2]
    axis = np.stack([np.sin(q), np.cos(q)], axis=1)
    normal = np.stack([axis[:, 1], -axis[:, 0]], axis=1)
    net = sum(pushed["thrusts"][:, [j]] * (np.cos(d) * axis + np.sin(d) * normal)
              for j, d in enumerate(plant["thruster_direction"]))
    np.testing.assert_allclose(net, pushed["thrust_force"], atol=1e-9)
    assert (pushed["thrusts"][~pushed["in_window"]] > 0).any()  # thrust through the whole gait
    # One push per single support, each the env's draw (|impulse| <= 0.03 N s, horizontal), and an
    # event of the same time.
    names = [e[2] for e in pushed["events"]]
    assert pushed["pushes"].shape == (names.count("push"), 3) and names.count("push") >= GAIT_STEPS - 1
    assert np.all(np.abs(pushed["pushes"][:, 1]) <= 0.03) and np.all(pushed["pushes"][:, 2] == 0)
    np.testing.assert_array_equal(pushed["pushes"][:, 0], [e[0] for e in pushed["events"] if e[2] == "push"])
    # The window-end invariance error is the env's: its info squares it.
    walk = episodes["recovery law (simulate_walk)"]
    assert walk["window_ends"].shape == ([e[2] for e in walk["events"]].count("window_end"), 2)
    assert walk["window_ends"].shape[0] >= GAIT_STEPS
    env = thruster_biped.ThrusterBipedEnv(record_trajectory=True)
    env.reset(seed=4)
    errors = []
    while len(errors) < 3:
        _, _, terminated, _, info = env.step(np.zeros(1, np.float32))
        assert not terminated
        if info["window_end"]:
            errors.append(info["invariance_error"])
    np.testing.assert_allclose(env.trajectory()["window_ends"][:3, 1] ** 2, errors, rtol=1e-12)
    # The window-only env's thrusters are off in single support: 0 there.
    t = env.trajectory()
    assert np.all(t["thrusts"][~t["in_window"]] == 0)
    assert t["plant"].keys() == env.plant().keys()


def test_the_vector_env_records_each_sub_envs_episode_as_the_single_env_does() -> None:
    kwargs = dict(reset_noise_scale=0.05, push_probability=1.0, push_impulse=0.02)
    envs = thruster_biped.ThrusterBipedVectorEnv(num_envs=2, record_trajectory=True, max_gait_steps=3, **kwargs)
    obs, _ = envs.reset(seed=7)
    actions = np.zeros((2, 1), np.float32)
    done = np.zeros(2, bool)
    recorded = [None, None]
    while not done.all():
        obs, _, terminated, truncated, _ = envs.step(actions)
        for i in np.flatnonzero((terminated | truncated) & ~done):
            recorded[i] = envs.trajectory(int(i))  # before the autoreset of the next step
        done |= terminated | truncated
    single = thruster_biped.ThrusterBipedEnv(record_trajectory=True, max_gait_steps=3, **kwargs)
    for i in range(2):
        single.reset(seed=7 + i)
        while True:
            _, _, terminated, truncated, _ = single.step(np.zeros(1, np.float32))
            if terminated or truncated:
                break
        expected = single.trajectory()
        for key in ("time", "qe", "thrusts", "stance_force", "pushes", "window_ends"):
            np.testing.assert_array_equal(recorded[i][key], expected[key], err_msg=key)
        assert recorded[i]["events"] == expected["events"]
    # A copy keeps recording (its recording restarts empty, as the single env's does).
    copied = copy.deepcopy(envs)
    assert copied.trajectory(1)["time"].size == 0
    copied.step(actions)  # the autoreset of the ended episodes
    copied.step(actions)
    assert copied.trajectory(1)["time"].size > 0
    with pytest.raises(InvalidParameterError):
        envs.trajectory(2)
    with pytest.raises(InvalidParameterError):
        envs.trajectory(True)
    with pytest.raises(InvalidParameterError):
        thruster_biped.ThrusterBipedVectorEnv(num_envs=1).trajectory(0)
    with pytest.raises(InvalidParameterError):
        thruster_biped.ThrusterBipedVectorEnv(num_envs=1, record_trajectory="yes")


# ---------------------------------------------------------------------------------------------
# The page without a browser


def test_the_page_is_self_contained_and_within_its_size(page: Path, episodes) -> None:
    text = page.read_text()
    size = page.stat().st_size
    print(f"page of two {GAIT_STEPS}-gait-step episodes: {size / 1e6:.3f} MB")
    assert size <= MAX_PAGE_BYTES
    # Nothing to fetch: no external script, style, image or font.
    assert "http://" not in text and "https://" not in text and "<link" not in text and "src=" not in text
    data = json.loads(text.split('<script id="episode-data" type="application/json">')[1].split("</script>")[0])
    shown = data["episodes"]
    assert [e["name"] for e in shown] == list(episodes)
    for e, walk in zip(shown, episodes.values()):
        # Every window sample and every event time kept; the impacts and the window ends as
        # recorded; the gait-step speeds those of the hip.
        assert sum(e["win"]) == int(walk["in_window"].sum())
        impacts = [t for t, _, name in walk["events"] if name == "swing_touchdown"]
        np.testing.assert_allclose(e["impacts"], impacts, atol=1e-5)
        assert len(e["steps"]) == GAIT_STEPS == e["completed_steps"]
        np.testing.assert_allclose([w[1] for w in e["window_ends"]], walk["window_ends"][:, 1], atol=1e-5)
        i = np.searchsorted(walk["time"], impacts[1], side="right") - 1
        j = np.searchsorted(walk["time"], impacts[0], side="right") - 1
        speed = (walk["qe"][i, 3] - walk["qe"][j, 3]) / (impacts[1] - impacts[0])
        assert e["steps"][1][2] == pytest.approx(speed, abs=1e-4)
        assert len(e["windows"]) >= GAIT_STEPS


def test_bad_input_raises_the_packages_errors(tmp_path: Path, episodes) -> None:
    walk = next(iter(episodes.values()))
    for bad in ({}, [walk], None, {"a": 3}, {"a": {"time": [0.0]}}, {"": walk}, {1: walk}):
        with pytest.raises(InvalidParameterError):
            viewer.write_html(tmp_path / "x.html", bad)
    env = thruster_biped.ThrusterBipedEnv(record_trajectory=True)
    env.reset(seed=0)
    empty = env.trajectory()
    if empty["time"].size == 0:
        with pytest.raises(InvalidParameterError, match="no samples"):
            viewer.write_html(tmp_path / "x.html", {"empty": empty})
    with pytest.raises(InvalidParameterError):
        viewer.write_html(tmp_path / "x.html", {"a": walk}, min_dt=-1.0)
    with pytest.raises(InvalidParameterError):
        viewer.write_html(None, {"a": walk})
    assert not (tmp_path / "x.html").exists()


# ---------------------------------------------------------------------------------------------
# The page in headless Chromium


@pytest.fixture(scope="module")
def browser():
    yield from headless_chromium()


def canvas_png(driver, script: str) -> bytes:
    url = driver.execute_script(f"return {script}.toDataURL('image/png');")
    return base64.b64decode(url.split(",", 1)[1])


def severe_logs(driver) -> list[dict[str, Any]]:
    return [entry for entry in driver.get_log("browser") if entry["level"] == "SEVERE"]


def test_the_page_plays_in_chromium_and_its_cursor_follows_the_scrubber(browser, page: Path, episodes) -> None:
    from selenium.webdriver.common.by import By
    from selenium.webdriver.common.keys import Keys

    browser.get(page.as_uri())
    assert browser.execute_script("return typeof window.__viewer") == "object", severe_logs(browser)
    V = "window.__viewer"
    start = browser.execute_script(f"return {V}.time")
    first = browser.execute_script(f"return {V}.geometry")
    assert set(first) == set(episodes)
    frame0 = canvas_png(browser, f"{V}.bipedCanvases()[0]")

    # Play: time advances and the drawn bipeds move.
    browser.find_element(By.ID, "play").click()
    time.sleep(1.5)
    assert browser.execute_script(f"return {V}.playing")
    browser.find_element(By.ID, "play").click()  # pause
    later = browser.execute_script(f"return {V}.time")
    assert later > start + 0.05
    moved = browser.execute_script(f"return {V}.geometry")
    for name in episodes:
        a, b = np.array(first[name]["swing_foot"]), np.array(moved[name]["swing_foot"])
        c, d = np.array(first[name]["stance_foot"]), np.array(moved[name]["stance_foot"])
        assert max(np.abs(a - b).max(), np.abs(c - d).max()) > 2.0, name
    assert canvas_png(browser, f"{V}.bipedCanvases()[0]") != frame0

    # The drawn geometry is the recorded state's: the stance foot one leg length from the hip
    # along the stance-leg angle of the last sample at or before the time (the page draws at
    # SCALE pixels per metre).
    scale = 540 / 2.0
    for t in (0.31, 1.234, 2.5):
        browser.execute_script(f"{V}.setTime(arguments[0])", t)
        geometry = browser.execute_script(f"return {V}.geometry")
        for name, walk in episodes.items():
            g = geometry[name]
            i = int(np.searchsorted(walk["time"], g["t"] + 5e-6, side="right")) - 1
            assert abs(walk["time"][i] - g["t"]) <= 5e-6 and walk["time"][i] <= t + 1e-5
            assert i + 1 == walk["time"].size or walk["time"][i + 1] > t - 1e-3  # no sample kept in between was skipped
            q1, l = walk["qe"][i, 0], walk["plant"]["leg_length"]
            rel = np.array(g["stance_foot"]) - np.array(g["hip"])
            np.testing.assert_allclose(rel, [-l * math.sin(q1) * scale, l * math.cos(q1) * scale], atol=0.1)
            if walk["thrusts"][i].any():  # a plume per thruster at its mount, 1 cm per newton
                for (m, e), f in zip(g["plumes"], walk["thrusts"][i]):
                    assert np.hypot(*(np.array(e) - np.array(m))) == pytest.approx(0.01 * f * scale, abs=0.2)

    # The scrubber: a user's input moves every plot's cursor to the time's place on the axis.
    scrubber = browser.find_element(By.ID, "scrubber")
    color = browser.execute_script(f"return {V}.cursorColor")
    rgb = [int(color[k:k + 2], 16) for k in (1, 3, 5)]
    previous = None
    for t in (0.8, 2.9):
        browser.execute_script(
            "arguments[0].value = arguments[1]; arguments[0].dispatchEvent(new Event('input', {bubbles: true}));",
            scrubber, t)
        assert browser.execute_script(f"return {V}.time") == pytest.approx(t, abs=1e-4)
        expected = browser.execute_script(f"return Math.round({V}.timeToX(arguments[0])) + 0.5", t)
        cursors = browser.execute_script(f"return {V}.cursors()")
        assert cursors == [expected] * len(cursors)
        # The cursor's colour is drawn in that pixel column of every plot, and no longer at the
        # previous position.
        column = browser.execute_script(
            "const out = []; for (const c of window.__viewer.plotCanvases()) {"
            " const g = c.getContext('2d'); const x = Math.floor(arguments[0]);"
            " const px = g.getImageData(x, Math.floor(c.height / 2), 1, 1).data;"
            " const old = arguments[1] === null ? null : g.getImageData(Math.floor(arguments[1]), Math.floor(c.height / 2), 1, 1).data;"
            " out.push([Array.from(px).slice(0, 3), old && Array.from(old).slice(0, 3)]); } return out;",
            expected, previous)
        for now, old in column:
            assert now == rgb
            assert old is None or old != rgb
        if previous is not None:
            assert expected > previous
        previous = expected
    # A key press on the scrubber (the browser's own input) moves the time and the cursor too.
    before = browser.execute_script(f"return {V}.time")
    scrubber.send_keys(Keys.ARROW_LEFT)
    after = browser.execute_script(f"return {V}.time")
    assert after < before
    assert browser.execute_script(f"return {V}.cursors()")[1] == browser.execute_script(
        f"return Math.round({V}.timeToX({V}.time)) + 0.5")

    # The zoomed time axis centres the cursor; play to the end stops there.
    browser.execute_script("const z = document.getElementById('zoom'); z.value = '0.1'; z.dispatchEvent(new Event('change'));")
    a, b = browser.execute_script(f"return {V}.range()")
    assert b - a == pytest.approx(0.1) and a <= after <= b
    browser.execute_script(f"{V}.setTime({V}.end - 0.01); document.getElementById('speed').value = '2';"
                           "document.getElementById('speed').dispatchEvent(new Event('change'));")
    browser.find_element(By.ID, "play").click()
    time.sleep(0.5)
    assert not browser.execute_script(f"return {V}.playing")
    assert browser.execute_script(f"return {V}.time") == pytest.approx(browser.execute_script(f"return {V}.end"))

    assert browser.execute_script(f"return {V}.errors") == []
    assert severe_logs(browser) == []


def test_a_terminated_episode_and_a_vector_env_episode_show_without_error(browser, tmp_path: Path) -> None:
    envs = thruster_biped.ThrusterBipedVectorEnv(num_envs=1, record_trajectory=True, max_gait_steps=GAIT_STEPS,
                                                  friction=0.18, reset_noise_scale=0.05)
    envs.reset(seed=10_001)
    while True:  # the thrusters off on a slippery ground
        _, _, terminated, truncated, _ = envs.step(np.full((1, 1), -1.0, np.float32))
        if terminated[0] or truncated[0]:
            break
    slipped = envs.trajectory(0)
    reason = slipped["termination_reason"]
    assert reason is not None
    path = viewer.write_html(tmp_path / "ended.html", {"zero thrust, mu 0.18": slipped, "walk": model.simulate_walk(3)},
                             title="a <b>title</b> & </script>")
    browser.get(path.as_uri())
    V = "window.__viewer"
    assert browser.title == "a <b>title</b> & </script>"
    browser.execute_script(f"{V}.setTime({V}.end)")
    assert browser.execute_script(f"return {V}.errors") == []
    assert severe_logs(browser) == []
    # The termination's reason is on the page's data and drawn after it.
    data = json.loads(path.read_text().split('type="application/json">')[1].split("</script>")[0])
    assert data["episodes"][0]["termination"]["reason"] == reason
    assert data["episodes"][0]["plant"]["friction"] == pytest.approx(0.18)


# ---------------------------------------------------------------------------------------------
# train/viewer.py and the benchmark's failure pages


def test_the_command_runs_named_policies_on_one_seed_and_scenario(tmp_path: Path) -> None:
    out = command.main(["--policies", "default", "zero", "--seed", "10002", "--scenario", "pushes", "--value", "0.02",
                        "--gait-steps", "4", "--out", str(tmp_path / "page.html")])
    data = json.loads(out.read_text().split('type="application/json">')[1].split("</script>")[0])
    assert [e["name"] for e in data["episodes"]] == ["default", "zero"]
    assert "seed 10002" in data["title"] and "pushes 0.02" in data["title"]
    assert all(e["pushes"] for e in data["episodes"] if e["completed_steps"] >= 1)
    with pytest.raises(InvalidParameterError, match="unknown baseline"):
        command.run_episode("nmpc-bogus", 0)
    with pytest.raises(InvalidParameterError, match="no checkpoint"):
        command.run_episode(str(tmp_path / "missing.zip"), 0)
    with pytest.raises(InvalidParameterError, match="unknown scenario"):
        command.write_page(["default"], 0, scenario="bogus")
    with pytest.raises(InvalidParameterError, match="no point"):
        command.write_page(["default"], 0, scenario="pushes", value=0.5)
    with pytest.raises(SystemExit):
        command.main(["--policies", "bogus", "--out", str(tmp_path / "bad.html")])


def test_the_benchmark_writes_pages_of_its_failed_episodes_with_the_baselines(tmp_path: Path) -> None:
    results = benchmark.main(["--policies", "zero", "default", "--seeds", "3", "--gait-steps", "6", "--scenario", "friction",
                              "--out", str(tmp_path), "--viewer-pages", "1"])
    pages = sorted((tmp_path / "viewer").glob("*.html"))
    failed = {(r.policy, r.value): [i for i, ok in enumerate(r.episode_success) if not ok] for r in results}
    expected = {f"friction-{value:g}_{policy}_seed{10_000 + seeds[0]}.html" for (policy, value), seeds in failed.items() if seeds}
    assert expected and {p.name for p in pages} == expected
    for p in pages:
        data = json.loads(p.read_text().split('type="application/json">')[1].split("</script>")[0])
        failed_policy = p.name.split("_")[1]
        names = [e["name"] for e in data["episodes"]]
        assert names[0] == failed_policy and sorted(names) == ["default", "zero"]
        # The page's episode is the benchmark's: it failed there too, before the gait steps.
        assert data["episodes"][0]["termination"] is not None and data["episodes"][0]["completed_steps"] < 6
