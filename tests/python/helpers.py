"""Helpers shared by the Python tests."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import gymnasium as gym
import numpy as np

#: The training and benchmark scripts' folder.
TRAIN = Path(__file__).resolve().parents[2] / "train"


def load_train_script(name: str) -> ModuleType:
    """``train/<name>.py`` as a module (the scripts import each other, so their folder goes on the path)."""
    if str(TRAIN) not in sys.path:
        sys.path.insert(0, str(TRAIN))
    spec = importlib.util.spec_from_file_location(name, TRAIN / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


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

