"""Videos of ThrusterBiped-v0 that show the whole motion (``pip install moviepy``).

Gymnasium's ``RecordVideo`` and SB3's ``VecVideoRecorder`` take one frame per env step. An env
step is a 2 ms DS interval, or, at a window's end, the whole single support after it (about
230 ms, the swing): their videos jump from one touchdown to the next. The env's frames at
``render_fps`` of simulated time (``render_mode="rgb_array_list"``, or
``ThrusterBipedEnv.step_frames`` in either rgb_array mode) hold the motion inside each step;
gymnasium's ``RecordVideo`` keeps only the last frame of each such list. The recorders here record
all of them, so a second of video is a second of simulated walking:

- :class:`RecordVideo`, for a single env: gymnasium's ``RecordVideo`` (same arguments).
- :class:`thruster_biped.sb3.VecVideoRecorder`, for SB3 vector envs (the native batch
  ``ThrusterBipedVecEnv`` or RL Zoo's ``DummyVecEnv``): SB3's, recording sub-env 0.

::

    import gymnasium as gym
    import thruster_biped
    from thruster_biped.video import RecordVideo

    env = RecordVideo(gym.make("ThrusterBiped-v0", render_mode="rgb_array_list"), "videos",
                      episode_trigger=lambda episode: episode == 0)
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

__all__ = ["RecordVideo"]


def _step_frames(env: gym.Env) -> Any:
    """The env's ``step_frames`` method, or None for an env that has none (not ThrusterBiped-v0)."""
    try:
        return env.get_wrapper_attr("step_frames")
    except AttributeError:
        return None


class RecordVideo(gym.wrappers.RecordVideo):
    """Gymnasium's ``RecordVideo`` (same arguments and triggers) recording every frame of each
    step at ``render_fps`` of simulated time, not one a step, on ThrusterBiped-v0 made with
    ``render_mode="rgb_array_list"`` (or ``"rgb_array"``). ``video_length`` counts frames (50 a
    second of simulated time). With ``rgb_array_list``, ``render()`` keeps gymnasium's meaning: the
    frames since the last call (those the recorder took included). On other envs, gymnasium's
    behaviour."""

    def _capture_frame(self) -> None:
        assert self.recording, "Cannot capture a frame, recording wasn't started."
        step_frames = _step_frames(self.env)
        if step_frames is None or self.env.render_mode not in ("rgb_array", "rgb_array_list"):
            super()._capture_frame()
            return
        if self.env.render_mode == "rgb_array_list":
            # The recorder consumes the list, as gymnasium's does; render() returns it later.
            self.render_history += self.env.render()
        self.recorded_frames.extend(step_frames())
