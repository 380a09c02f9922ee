"""Under uniformly random actions, in both action modes, no episode ends as ``"numerical"``
(issue 36): every impact is resolved by its complementarity problem (docs/MODEL.md §5), so that
reason is left for singular or non-finite states, which random actions within the action space do
not reach. A fixed, seeded sample of a few thousand episode ends (the 10^5-end measurement is
``scripts/numerical_ends.py``)."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

import thruster_biped


@pytest.mark.parametrize("action_mode, steps, min_ends", [("full", 120, 1500), ("thrust", 600, 150)])
def test_random_actions_end_no_episode_as_numerical(action_mode: str, steps: int, min_ends: int) -> None:
    env = thruster_biped.ThrusterBipedVectorEnv(num_envs=64, action_mode=action_mode)
    env.reset(seed=7)
    rng = np.random.default_rng(7)
    reasons: Counter[str] = Counter()
    for _ in range(steps):
        actions = rng.uniform(-1.0, 1.0, size=(env.num_envs, *env.single_action_space.shape)).astype(np.float32)
        _, _, terminated, _, info = env.step(actions)
        reasons.update(str(info["termination_reason"][i]) for i in np.flatnonzero(terminated))
    assert sum(reasons.values()) >= min_ends, reasons
    assert reasons["numerical"] == 0, f"{reasons['numerical']} numerical ends among {dict(reasons)}"
