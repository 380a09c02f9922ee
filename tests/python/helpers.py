"""Helpers shared by the Python tests."""

from __future__ import annotations

import shutil
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

#: train/: the commands (thin entry points into thruster_biped.train) and RL Zoo's hyperparameters.
TRAIN = Path(__file__).resolve().parents[2] / "train"


def run_episodes(env: gym.Env, seed: int, steps: int, action_seed: int = 0) -> tuple[list[np.ndarray], list[float]]:
    """Steps a single env ``steps`` times with seeded random actions (some out of range),
    resetting without a seed after each episode end; returns the observations and rewards."""
    rng = np.random.default_rng(action_seed)
    obs, _ = env.reset(seed=seed)
    observations, rewards = [obs], []
    for _ in range(steps):
        action = rng.uniform(-1.5, 1.5, size=env.action_space.shape).astype(np.float32)
        obs, reward, terminated, truncated, _ = env.step(action)
        observations.append(obs)
        rewards.append(float(reward))
        if terminated or truncated:
            obs, _ = env.reset()
            observations.append(obs)
    return observations, rewards


def display_available() -> bool:
    """Whether a window can be opened (``render_mode="human"``); False on a headless machine."""
    import tkinter

    try:
        tkinter.Tk().destroy()
    except tkinter.TclError:
        return False
    return True


def nmpc_rollout(env: gym.Env, policy, seed: int, steps: int) -> tuple[list[float], list[dict]]:
    """Up to ``steps`` steps of ``policy`` (an NMPC) from ``env.reset(seed=seed)``, asserting that
    the episode never terminates; the window-end invariance errors and each step's solver report."""
    obs, _ = env.reset(seed=seed)
    errors, reports = [], []
    for _ in range(steps):
        action, _ = policy.predict(obs, deterministic=True)
        reports.append(dict(policy.last_info))
        obs, _, terminated, truncated, info = env.step(action)
        if info["window_end"]:
            errors.append(info["invariance_error"])
        assert not terminated, info.get("termination_reason")
        if truncated:
            break
    return errors, reports



def headless_chromium():
    """A selenium driver of Debian's headless Chromium (scripts/install-system-deps.sh), with the
    browser's console log kept; a generator for a pytest fixture (the driver quits after it).
    Without the browser the test fails, never skips: the test command installs it."""
    chromium = next(filter(None, map(shutil.which, ("chromium", "chromium-browser"))), None)
    driver_path = shutil.which("chromedriver")
    if chromium is None or driver_path is None:
        pytest.fail("headless Chromium and its driver are needed: run scripts/install-system-deps.sh "
                    "(Debian's chromium and chromium-driver)")
    from selenium import webdriver
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service

    options = Options()
    options.binary_location = chromium
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                "--window-size=1280,1800", "--force-device-scale-factor=1"):
        options.add_argument(arg)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(driver_path), options=options)
    driver.set_page_load_timeout(60)
    yield driver
    driver.quit()
