"""Rendering: ``render_mode="rgb_array"`` draws a stick figure with numpy (no display, no extra
dependency); ``render_mode="rgb_array_list"`` returns such frames at ``render_fps`` of simulated
time, sampled from the recorded integration steps (:class:`FrameSampler`), so that a video shows
the motion inside a step (the single support after a window); ``render_mode="human"`` shows the
frames in a Tk window (the standard library's tkinter), played back in real time."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

WIDTH, HEIGHT = 480, 360
#: Metres shown across the frame; the camera follows the hip.
VIEW_WIDTH = 1.8
_SCALE = WIDTH / VIEW_WIDTH
_GROUND_ROW = int(HEIGHT * 0.85)

_BACKGROUND = (245, 245, 240)
_GROUND = (90, 90, 90)
_STANCE_LEG = (30, 80, 200)
_SWING_LEG = (120, 160, 230)
_TORSO = (40, 40, 40)
_THRUST = (230, 120, 20)
_FORCE = (20, 160, 60)


def _line(img: np.ndarray, p0: np.ndarray, p1: np.ndarray, color: tuple[int, int, int], width: int = 3) -> None:
    """Draws a segment between pixel coordinates (x, y) by dense sampling (cheap at these sizes)."""
    n = int(max(abs(p1[0] - p0[0]), abs(p1[1] - p0[1]))) + 2
    t = np.linspace(0.0, 1.0, n)[:, None]
    pts = np.rint(p0 + t * (p1 - p0)).astype(int)
    r = width // 2
    for dx in range(-r, r + 1):
        for dy in range(-r, r + 1):
            x, y = pts[:, 0] + dx, pts[:, 1] + dy
            ok = (x >= 0) & (x < WIDTH) & (y >= 0) & (y < HEIGHT)
            img[y[ok], x[ok]] = color


def _disc(img: np.ndarray, c: np.ndarray, radius: int, color: tuple[int, int, int]) -> None:
    ys, xs = np.ogrid[:HEIGHT, :WIDTH]
    img[(xs - c[0]) ** 2 + (ys - c[1]) ** 2 <= radius**2] = color


def draw_frame(state: dict[str, Any], spec: dict[str, Any], info: dict[str, Any] | None) -> np.ndarray:
    """An RGB frame ``(HEIGHT, WIDTH, 3)`` uint8 of the robot at ``state``: legs (stance darker),
    torso, hip and torso masses, the ground, the thrust of the last step as exhaust plumes
    (orange, opposite to the force each applies), one per thruster at its mount point, and its
    ground forces (green), 1 cm per newton. ``info["thrust"]`` holds one thrust per thruster [N];
    without it, ``info["thrust_force"]`` (the net thrust force [N], as recorded samples hold it)
    is drawn as one plume at the mean mount point."""
    q1, q2, q3, xh, yh = (float(v) for v in state["qe"])
    l, lt = spec["leg_length"], spec["torso_com"]
    hip = np.array([xh, yh])
    foot = lambda phi: hip - l * np.array([np.sin(phi), np.cos(phi)])  # noqa: E731
    axis = np.array([np.sin(q1 + q2 + q3), np.cos(q1 + q2 + q3)])
    torso = hip + lt * axis
    origin_x = xh - VIEW_WIDTH / 2

    def px(p: np.ndarray) -> np.ndarray:
        return np.array([(p[0] - origin_x) * _SCALE, _GROUND_ROW - p[1] * _SCALE])

    img = np.empty((HEIGHT, WIDTH, 3), np.uint8)
    img[:] = _BACKGROUND
    img[_GROUND_ROW:, :] = (200, 200, 195)
    _line(img, np.array([0.0, _GROUND_ROW]), np.array([WIDTH - 1.0, _GROUND_ROW]), _GROUND, 2)
    # Ground marks every 0.25 m so that the motion is visible when the camera follows the hip.
    for k in np.arange(np.floor(origin_x / 0.25), np.ceil((origin_x + VIEW_WIDTH) / 0.25) + 1):
        x = (k * 0.25 - origin_x) * _SCALE
        _line(img, np.array([x, _GROUND_ROW]), np.array([x, _GROUND_ROW + 8.0]), _GROUND, 1)
    _line(img, px(hip), px(foot(q1 + q2)), _SWING_LEG, 4)
    _line(img, px(hip), px(foot(q1)), _STANCE_LEG, 5)
    _line(img, px(hip), px(torso), _TORSO, 5)
    _disc(img, px(hip), 7, _TORSO)
    _disc(img, px(torso), 9, _TORSO)
    if info:
        metres_per_newton = 0.01
        normal = np.array([axis[1], -axis[0]])  # the torso's forward normal
        mounts = [hip + s * axis + e * normal for s, e in zip(spec["thruster_mount"], spec["thruster_mount_normal"])]
        if "thrust" in info:
            thrust = np.atleast_1d(np.asarray(info["thrust"], float))
            for magnitude, direction, mount in zip(thrust, spec["thruster_direction"], mounts):
                if abs(magnitude) > 1e-9:
                    force = magnitude * (np.cos(direction) * axis + np.sin(direction) * normal)
                    # The exhaust plume, opposite to the force on the robot (the force itself would
                    # lie along the torso for the default thruster and hide behind it).
                    _line(img, px(mount), px(mount - metres_per_newton * force), _THRUST, 5)
        elif "thrust_force" in info:
            # A recorded sample holds the net thrust force only: one plume at the mean mount point.
            force = np.asarray(info["thrust_force"], float)
            if np.any(np.abs(force) > 1e-9):
                mount = np.mean(mounts, axis=0)
                _line(img, px(mount), px(mount - metres_per_newton * force), _THRUST, 5)
        for key, which in (("stance_force", q1), ("rear_force", q1 + q2)):
            f = np.asarray(info.get(key, [0.0, 0.0]), float)
            if np.any(np.abs(f) > 1e-9):
                p = foot(which)
                _line(img, px(p), px(p + metres_per_newton * f), _FORCE, 3)
    return img


def sample_frame(walk: dict[str, Any], i: int, spec: dict[str, Any]) -> np.ndarray:
    """The frame of sample ``i`` of a recorded trajectory (``env.trajectory()`` or
    ``model.simulate_walk``), with that sample's thrust and ground forces."""
    info = {
        # A sample records the net thrust force, not each thruster's thrust.
        "thrust_force": np.asarray(walk["thrust_force"][i]),
        "stance_force": np.nan_to_num(walk["stance_force"][i]),
        "rear_force": np.nan_to_num(walk["rear_force"][i]),
    }
    return draw_frame({"qe": walk["qe"][i]}, spec, info)


def _sample(walk: dict[str, Any], i: int) -> dict[str, Any]:
    """What :func:`sample_frame` draws of sample ``i``, detached from the trajectory arrays."""
    return {
        "qe": np.array(walk["qe"][i]),
        "thrust_force": np.array(walk["thrust_force"][i]),
        "stance_force": np.nan_to_num(walk["stance_force"][i]),
        "rear_force": np.nan_to_num(walk["rear_force"][i]),
    }


def _draw(sample: dict[str, Any], spec: dict[str, Any]) -> np.ndarray:
    """The sample's frame, drawn once (a recorder may ask for a step's frames and the list since
    the last render, which share samples); each call returns its own copy."""
    if "image" not in sample:
        info = {k: sample[k] for k in ("thrust_force", "stance_force", "rear_force")} if "thrust_force" in sample else None
        sample["image"] = draw_frame({"qe": sample["qe"]}, spec, info)
    return sample["image"].copy()


class FrameSampler:
    """The frames of an episode at ``fps`` frames per second of simulated time, for the
    ``rgb_array_list`` render mode and the video recorders.

    Frame ``k`` of an episode shows the time ``t_reset + k / fps``: frame 0 the reset state, frame
    ``k >= 1`` the first recorded integration step at or after that time (integration steps are at
    most 2 ms apart, so a frame is at most 2 ms late). A step that simulated from ``t0`` to ``t1``
    owns the frames whose times fall in ``(t0, t1]``: ``(t1 - t0) * fps`` of them, give or take one
    (none for most 2 ms DS intervals, about a dozen for a window-end step and its single support).
    The samples are kept and drawn only when asked for.
    """

    def __init__(self, fps: float, accumulate: bool) -> None:
        self._period = 1.0 / fps
        #: Keep every frame since the last :meth:`pop` (``rgb_array_list``), not only the last step's.
        self._accumulate = accumulate
        self._pending: list[dict[str, Any]] = []
        self._last: list[dict[str, Any]] = []
        self._started = False

    def reset(self, state: dict[str, Any]) -> None:
        """A new episode from ``state`` (the simulator's after its reset; its trajectory is empty):
        its first frame; the frames not yet popped are dropped, as gymnasium's ``RenderCollection``
        does at a reset."""
        self._t0 = float(state["time"])
        self._next = 1  # index of the next frame time
        self._consumed = 0  # recorded samples of the episode already looked at
        self._last = [{"qe": np.array(state["qe"])}]
        self._pending = list(self._last)
        self._started = True

    def advance(self, sim: Any, after_reset: bool = False) -> None:
        """After a step of ``sim`` (a recording ``_core.Simulator``): the step's frames;
        ``after_reset``: the step came right after a :meth:`reset` in the same env step, whose
        frame stays in the last step's frames."""
        if not self._started:
            return
        walk = sim.trajectory(self._consumed)
        times = np.asarray(walk["time"])
        self._consumed += len(times)
        step: list[dict[str, Any]] = []
        if len(times):
            end = times[-1] + 1e-9
            while self._t0 + self._next * self._period <= end:
                i = int(np.searchsorted(times, self._t0 + self._next * self._period - 1e-9))
                step.append(_sample(walk, i))
                self._next += 1
        self._last = self._last + step if after_reset else step
        if self._accumulate:
            self._pending.extend(step)

    def last_step(self, spec: dict[str, Any]) -> list[np.ndarray]:
        """The frames of the last step (after a reset: the reset's frame)."""
        return [_draw(s, spec) for s in self._last]

    def pop(self, spec: dict[str, Any]) -> list[np.ndarray]:
        """The frames since the last call or the reset (the reset's frame first), then forgets them."""
        pending, self._pending = self._pending, []
        return [_draw(s, spec) for s in pending]


class HumanViewer:
    """A Tk window that plays recorded samples in real time, one frame per ``1 / fps`` s of
    simulated time. Closing the window stops the display, not the env."""

    def __init__(self, title: str, fps: float) -> None:
        import tkinter

        from thruster_biped._core import InvalidParameterError

        try:
            self._root = tkinter.Tk()
        except tkinter.TclError as e:
            raise InvalidParameterError(
                f"render_mode='human' needs a display ({e}); use render_mode='rgb_array' without one"
            ) from e
        self._root.title(title)
        self._label = tkinter.Label(self._root)
        self._label.pack()
        self._tk = tkinter
        self._period = 1.0 / fps
        self._image: Any = None
        self._wall = 0.0
        self.reset()

    def reset(self) -> None:
        """A new episode: its samples start at index 0."""
        self._shown = 0
        self._next_time = -np.inf

    @property
    def shown(self) -> int:
        """Samples of the episode played so far (the next call starts there)."""
        return self._shown

    def play(self, new: dict[str, Any], spec: dict[str, Any]) -> None:
        """Shows the samples ``new`` recorded since the last call, paced to real time."""
        times = new["time"]
        for i in range(len(times)):
            if times[i] + 1e-12 >= self._next_time:
                self._next_time = times[i] + self._period
                self.show(sample_frame(new, i, spec))
        self._shown += len(times)

    def show(self, frame: np.ndarray) -> None:
        if self._root is None:
            return
        height, width, _ = frame.shape
        try:
            ppm = b"P6 %d %d 255 " % (width, height) + frame.tobytes()
            self._image = self._tk.PhotoImage(master=self._root, data=ppm, format="PPM")
            self._label.configure(image=self._image)
            self._root.update()
        except self._tk.TclError:  # the window was closed
            self._root = None
            return
        wait = self._wall + self._period - time.perf_counter()
        if wait > 0:
            time.sleep(wait)
        self._wall = time.perf_counter()

    def close(self) -> None:
        if self._root is not None:
            try:
                self._root.destroy()
            except self._tk.TclError:
                pass
            self._root = None
