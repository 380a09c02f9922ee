"""An interactive episode viewer in one self-contained HTML file::

    import gymnasium as gym
    import thruster_biped
    from thruster_biped import viewer

    env = gym.make("ThrusterBiped-v0", record_trajectory=True)
    ...  # run an episode
    viewer.write_html("page.html", {"learned": env.unwrapped.trajectory(),
                                    "recovery law": thruster_biped.model.simulate_walk(20)})

:func:`write_html` takes named recorded episodes: what ``env.unwrapped.trajectory()`` returns
with ``record_trajectory=True``, the vector env's ``trajectory(i)`` (also
``record_trajectory=True``) or :func:`thruster_biped.model.simulate_walk`. The page needs no
network access (its script and style are inline): open it in any browser, or send it. It shows

- the bipeds side by side on one clock, each with its stance leg (dark) and swing leg (light), the
  torso, each thruster's exhaust plume at its mount (opposite to the force it applies, 1 cm per
  newton), the ground forces at the feet (green, 1 cm per newton) and the stance foot's friction
  cone; play, pause, playback speed and a time scrubber;
- plots on the same time axis with a cursor at the scrubber's time: each thruster's thrust, the
  hip torques, the stance foot's ``|T|/N`` against the friction coefficient ``mu`` of the
  episode's plant, its normal force (and the rear foot's in a window), the invariance error at
  each window end and the hip speed of each gait step;
- the events: impacts, the double-support windows (shaded), pushes with their impulse, the
  termination and its reason.

Every recorded sample of a window is kept; in single support the samples are thinned to one per
``min_dt`` (1 ms by default; impacts, window edges and the episode's last sample are always kept)
and numbers are rounded to well below what the plots resolve (10 us, 0.1 mrad, 0.1 mm, 0.01 N,
0.001 N m), so that a page of two 20-gait-step episodes stays well under 3 MB. The page shows each
kept sample as recorded (the pose at a time is the last sample at or before it), never an
interpolation. The speed of a gait step is the hip's advance from the previous impact (or the
episode's first sample) to the impact over its duration, the env's ``info["gait_step_speed"]``.

``train/viewer.py`` runs named policies on one seed and scenario and writes such a page;
``train/benchmark.py --viewer-pages`` writes one for the first failed episodes of each policy.
"""

from __future__ import annotations

import html
import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from thruster_biped._core import InvalidParameterError

__all__ = ["write_html", "episode_data"]

#: Keys a recorded episode must have (``trajectory()`` and ``simulate_walk`` both return them).
REQUIRED_KEYS = ("time", "in_window", "qe", "torque", "thrusts", "stance_force", "rear_force", "events",
                 "pushes", "window_ends", "plant")

#: Episode colours on the page, in order.
COLORS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#17becf")


def _check_episode(name: Any, walk: Any) -> None:
    if not isinstance(name, str) or not name:
        raise InvalidParameterError(f"episode names must be non-empty strings, got {name!r}")
    if not isinstance(walk, Mapping):
        raise InvalidParameterError(
            f"episode {name!r} must be a recorded episode (a dict from trajectory() or simulate_walk), got {type(walk).__name__}"
        )
    missing = [k for k in REQUIRED_KEYS if k not in walk]
    if missing:
        raise InvalidParameterError(
            f"episode {name!r} lacks {', '.join(missing)}: pass what env.unwrapped.trajectory() (record_trajectory=True), "
            "a vector env's trajectory(i) or model.simulate_walk(...) returns"
        )
    try:
        t = np.asarray(walk["time"], float)
        qe = np.asarray(walk["qe"], float)
    except (TypeError, ValueError) as e:
        raise InvalidParameterError(f"episode {name!r} has non-numeric samples: {e}") from None
    if t.ndim != 1 or t.size == 0:
        raise InvalidParameterError(f"episode {name!r} has no samples (record_trajectory=True, and step the env first)")
    n = t.size
    for key, width in (("qe", 5), ("torque", 2), ("stance_force", 2), ("rear_force", 2)):
        a = qe if key == "qe" else np.asarray(walk[key], float)
        if a.shape != (n, width):
            raise InvalidParameterError(f"episode {name!r}: {key} has shape {a.shape}, expected ({n}, {width})")
    thrusts = np.asarray(walk["thrusts"], float)
    if thrusts.ndim != 2 or thrusts.shape[0] != n:
        raise InvalidParameterError(f"episode {name!r}: thrusts has shape {thrusts.shape}, expected ({n}, n_thrusters)")
    if np.asarray(walk["in_window"]).shape != (n,):
        raise InvalidParameterError(f"episode {name!r}: in_window has {np.asarray(walk['in_window']).shape}, expected ({n},)")
    if np.any(np.diff(t) < -1e-9):  # (a window end may repeat its last time to the last bit)
        raise InvalidParameterError(f"episode {name!r}: the sample times decrease")


def _kept(t: np.ndarray, in_window: np.ndarray, event_times: np.ndarray, min_dt: float) -> np.ndarray:
    """Indices of the samples the page keeps: every window sample, every sample of an instant with
    several (before and after an impact, or an input change) or of an event's time, the samples
    either side of a phase change, the first and last, and in single support one per ``min_dt``."""
    n = t.size
    keep = np.zeros(n, bool)
    keep[[0, n - 1]] = True
    keep |= in_window
    change = np.flatnonzero(np.diff(in_window.astype(np.int8)) != 0)
    keep[change] = True
    keep[change + 1] = True
    if event_times.size:
        keep |= np.isin(t, event_times)
    # Samples of one instant (an input changed there, as at a control interval's end): all of them.
    same = np.flatnonzero(np.diff(t) < 1e-9)
    keep[same] = True
    keep[same + 1] = True
    last = -np.inf
    for i in range(n):  # thinning of single support; cheap at a few thousand samples
        if keep[i] or t[i] - last >= min_dt:
            keep[i] = True
            last = t[i]
    return np.flatnonzero(keep)


def _rounded(a: Any, decimals: int) -> list[Any]:
    """A column as JSON-ready numbers, rounded; NaN and infinities as None."""
    a = np.round(np.asarray(a, float), decimals)
    out: list[Any] = a.tolist()
    bad = ~np.isfinite(a)
    if bad.any():
        for i in np.flatnonzero(bad):
            out[i] = None
    if decimals <= 0:
        return [None if v is None else int(v) for v in out]
    return out


def _gait_steps(t: np.ndarray, hip_x: np.ndarray, impact_times: list[float]) -> list[list[float]]:
    """``[start, end, speed]`` of each completed gait step: the hip's advance from the previous
    impact (the first sample for the first step) to the impact, over the time between them."""
    steps = []
    t0, x0 = float(t[0]), float(hip_x[0])
    for te in impact_times:
        i = int(np.searchsorted(t, te, side="right")) - 1
        x = float(hip_x[max(i, 0)])
        if te > t0:
            steps.append([round(t0, 5), round(te, 5), round((x - x0) / (te - t0), 4)])
        t0, x0 = te, x
    return steps


def episode_data(walk: Mapping[str, Any], min_dt: float = 1e-3) -> dict[str, Any]:
    """One recorded episode in the page's compact layout (columns of rounded numbers, the events
    by kind): what :func:`write_html` embeds for it. ``InvalidParameterError`` for anything but a
    recorded episode."""
    _check_episode("episode", walk)
    t_all = np.asarray(walk["time"], float)
    qe_all = np.asarray(walk["qe"], float)
    events = [(float(e[0]), int(e[1]), str(e[2])) for e in walk["events"]]
    impacts = [e[0] for e in events if e[2] == "swing_touchdown"]
    idx = _kept(t_all, np.asarray(walk["in_window"], bool), np.array([e[0] for e in events]), min_dt)
    qe = qe_all[idx]
    stance = np.asarray(walk["stance_force"], float)[idx]
    rear = np.asarray(walk["rear_force"], float)[idx]
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(stance[:, 1] > 0, np.abs(stance[:, 0]) / stance[:, 1], np.nan)
    in_window = np.asarray(walk["in_window"], bool)
    # Window spans from the (unthinned) phase flags: a window starts at its impact (or the
    # episode's start) and ends at its window_end event or at the episode's end.
    spans, start = [], None
    for i in range(t_all.size):
        if in_window[i] and start is None:
            start = float(t_all[i - 1] if i > 0 else t_all[0])
        elif not in_window[i] and start is not None:
            spans.append([round(start, 5), round(float(t_all[i - 1]), 5)])
            start = None
    if start is not None:
        spans.append([round(start, 5), round(float(t_all[-1]), 5)])
    termination = next((e for e in reversed(events) if e[2].startswith("termination:")), None)
    plant = walk["plant"]
    thrusts = np.asarray(walk["thrusts"], float)[idx]
    return {
        "t": _rounded(t_all[idx], 5),
        "q1": _rounded(qe[:, 0], 4), "q2": _rounded(qe[:, 1], 4), "q3": _rounded(qe[:, 2], 4),
        "x": _rounded(qe[:, 3], 4), "y": _rounded(qe[:, 4], 4),
        "win": _rounded(in_window[idx], 0),
        "u2": _rounded(np.asarray(walk["torque"], float)[idx, 0], 3),
        "u3": _rounded(np.asarray(walk["torque"], float)[idx, 1], 3),
        "thrust": [_rounded(thrusts[:, j], 2) for j in range(thrusts.shape[1])],
        "sT": _rounded(stance[:, 0], 2), "sN": _rounded(stance[:, 1], 2),
        "rT": _rounded(rear[:, 0], 2), "rN": _rounded(rear[:, 1], 2),
        "ratio": _rounded(ratio, 4),
        "impacts": [round(v, 5) for v in impacts],
        "windows": spans,
        "window_ends": [[round(float(a), 5), round(float(b), 5)] for a, b in np.asarray(walk["window_ends"], float).reshape(-1, 2)],
        "pushes": [[round(float(a), 5), round(float(b), 4), round(float(c), 4)]
                   for a, b, c in np.asarray(walk["pushes"], float).reshape(-1, 3)],
        "steps": _gait_steps(t_all, qe_all[:, 3], impacts),
        "termination": None if termination is None else {"t": round(termination[0], 5), "reason": termination[2].split(":", 1)[1]},
        "completed_steps": int(walk.get("completed_steps", len(impacts))),
        "end": round(float(t_all[-1]), 5),
        "plant": {
            "leg_length": float(plant["leg_length"]), "torso_com": float(plant["torso_com"]),
            "friction": float(plant["friction"]),
            "max_thrust": [float(v) for v in np.atleast_1d(plant["max_thrust"])],
            "mount": [float(v) for v in np.atleast_1d(plant["thruster_mount"])],
            "mount_normal": [float(v) for v in np.atleast_1d(plant["thruster_mount_normal"])],
            "direction": [float(v) for v in np.atleast_1d(plant["thruster_direction"])],
        },
    }


def write_html(path: str | os.PathLike[str], episodes: Mapping[str, Mapping[str, Any]], title: str | None = None,
               min_dt: float = 1e-3) -> Path:
    """Writes the viewer page of ``episodes`` (a name for each recorded episode, in the order
    shown) to ``path`` and returns the path. ``title`` heads the page (default: the names);
    ``min_dt`` [s] thins single support (see the module's docstring). ``InvalidParameterError``
    (a ``ValueError``) for no episodes, a value that is not a recorded episode, a bad name or a
    bad ``min_dt``; ``OSError`` if the file cannot be written."""
    if not isinstance(episodes, Mapping):
        raise InvalidParameterError(f"episodes must map names to recorded episodes, got {type(episodes).__name__}")
    if not episodes:
        raise InvalidParameterError("episodes is empty: give at least one recorded episode")
    if isinstance(min_dt, bool) or not isinstance(min_dt, (int, float)) or not 0 <= min_dt <= 0.1:
        raise InvalidParameterError(f"min_dt must be a number of seconds in [0, 0.1], got {min_dt!r}")
    if title is not None and not isinstance(title, str):
        raise InvalidParameterError(f"title must be a string, got {type(title).__name__}")
    if not isinstance(path, (str, os.PathLike)):
        raise InvalidParameterError(f"path must be a file path, got {type(path).__name__}")
    for name, walk in episodes.items():
        _check_episode(name, walk)
    data = {
        "title": title or " vs ".join(episodes),
        "episodes": [{"name": name, "color": COLORS[i % len(COLORS)], **episode_data(walk, min_dt)}
                     for i, (name, walk) in enumerate(episodes.items())],
    }
    # Inside <script>, "<" is escaped so that no string in the data can close the element.
    payload = json.dumps(data, separators=(",", ":"), allow_nan=False).replace("<", "\\u003c")
    page = (_TEMPLATE.replace("__TITLE__", html.escape(data["title"]))
            .replace("__STYLE__", _STYLE).replace("__SCRIPT__", _SCRIPT).replace("__DATA__", payload))
    out = Path(path)
    out.write_text(page, encoding="utf-8")
    return out


_TEMPLATE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>__TITLE__</title>
<style>__STYLE__</style>
</head>
<body>
<header><h1>__TITLE__</h1><div id="legend"></div></header>
<div id="stage"></div>
<div id="controls">
  <button id="play" type="button" title="play / pause (space)">&#9654; play</button>
  <label>speed <select id="speed">
    <option value="0.02">0.02x</option><option value="0.05">0.05x</option><option value="0.1">0.1x</option>
    <option value="0.25" selected>0.25x</option><option value="0.5">0.5x</option><option value="1">1x (real time)</option>
    <option value="2">2x</option></select></label>
  <input id="scrubber" type="range" min="0" max="1" step="0.0001" value="0" aria-label="time">
  <span id="clock">t = 0.0000 s</span>
  <label>time axis <select id="zoom">
    <option value="0">whole episode</option><option value="2">2 s</option><option value="0.5">0.5 s</option>
    <option value="0.1">0.1 s</option><option value="0.04">40 ms</option></select></label>
</div>
<div id="plots"></div>
<footer>Stance leg dark, swing leg light; orange: each thruster's exhaust plume at its mount (opposite to its
force), green: ground forces, grey lines: the stance foot's friction cone (both 1 cm per newton). Shaded on the
time axis: double-support windows. Click or drag on a plot to move the time; space plays and pauses, the arrow
keys step 2 ms.</footer>
<script id="episode-data" type="application/json">__DATA__</script>
<script>__SCRIPT__</script>
</body>
</html>
"""

_STYLE = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;margin:12px 18px;color:#222;background:#fafaf7}
h1{font-size:18px;margin:0 0 4px 0}
#legend span{display:inline-block;margin-right:18px;font-size:13px}
#legend i{display:inline-block;width:14px;height:10px;margin-right:5px;vertical-align:middle}
#stage{display:flex;flex-wrap:wrap;gap:8px;margin:8px 0}
#stage canvas{border:2px solid #ccc;background:#f5f5f0}
#controls{display:flex;align-items:center;gap:14px;margin:6px 0 10px 0;font-size:13px;flex-wrap:wrap}
#scrubber{flex:1;min-width:260px}
#clock{font-family:ui-monospace,monospace;min-width:130px}
button{font-size:13px;padding:3px 10px}
#plots canvas{display:block;margin:0 0 2px 0;cursor:crosshair}
footer{font-size:12px;color:#666;margin-top:8px;max-width:1100px}
"""

_SCRIPT = r"""
"use strict";
(function () {
const errors = [];
window.addEventListener("error", e => errors.push(String(e.message || e)));
const D = JSON.parse(document.getElementById("episode-data").textContent);
const E = D.episodes;
const T_END = Math.max(...E.map(e => e.end));
const T_START = Math.min(...E.map(e => e.t[0]));
const DPR = window.devicePixelRatio || 1;
const state = {t: T_START, playing: false, speed: 0.25, zoom: 0, last: null, geometry: {}};

// ---- helpers
function lastAtOrBefore(a, t) {  // index of the last entry <= t (0 if none)
  let lo = 0, hi = a.length - 1;
  if (t <= a[0]) return 0;
  while (lo < hi) { const m = (lo + hi + 1) >> 1; if (a[m] <= t) lo = m; else hi = m - 1; }
  return lo;
}
function makeCanvas(parent, w, h) {
  const c = document.createElement("canvas");
  c.width = Math.round(w * DPR); c.height = Math.round(h * DPR);
  c.style.width = w + "px"; c.style.height = h + "px";
  parent.appendChild(c);
  const g = c.getContext("2d"); g.setTransform(DPR, 0, 0, DPR, 0, 0);
  return [c, g];
}
function fmt(v, d) { return v === null || v === undefined || !isFinite(v) ? "-" : v.toFixed(d); }

// ---- legend
const legend = document.getElementById("legend");
for (const e of E) {
  const s = document.createElement("span");
  const end = e.termination ? `terminated (${e.termination.reason}) at ${e.termination.t.toFixed(3)} s`
                            : `no termination, ${e.end.toFixed(3)} s`;
  s.innerHTML = `<i style="background:${e.color}"></i><b></b> - ${e.completed_steps} gait steps, ${end}, mu ${e.plant.friction.toFixed(3)}`;
  s.querySelector("b").textContent = e.name;
  legend.appendChild(s);
}

// ---- the bipeds
const stage = document.getElementById("stage");
const SW = E.length > 2 ? 400 : 540, SH = Math.round(SW * 0.7);
const views = E.map(e => { const [c, g] = makeCanvas(stage, SW, SH); c.style.borderColor = e.color; return {c, g, e}; });
const SCALE = SW / 2.0;  // pixels per metre (2 m across); the camera follows the hip
const GROUND = SH - 50;
function drawBiped(v, t) {
  const {g, e} = v, p = e.plant;
  const i = lastAtOrBefore(e.t, t);
  const q1 = e.q1[i], q2 = e.q2[i], q3 = e.q3[i], xh = e.x[i], yh = e.y[i];
  const ox = xh - SW / SCALE / 2;
  const P = (x, y) => [(x - ox) * SCALE, GROUND - y * SCALE];
  const foot = phi => [xh - p.leg_length * Math.sin(phi), yh - p.leg_length * Math.cos(phi)];
  const ax = [Math.sin(q1 + q2 + q3), Math.cos(q1 + q2 + q3)], nm = [ax[1], -ax[0]];
  const torso = [xh + p.torso_com * ax[0], yh + p.torso_com * ax[1]];
  g.clearRect(0, 0, SW, SH);
  g.fillStyle = "#f5f5f0"; g.fillRect(0, 0, SW, SH);
  g.fillStyle = "#dcdcd5"; g.fillRect(0, GROUND, SW, SH - GROUND);
  g.strokeStyle = "#5a5a5a"; g.lineWidth = 2; line(g, [0, GROUND], [SW, GROUND]);
  g.lineWidth = 1;
  for (let k = Math.floor(ox / 0.25); k * 0.25 <= ox + SW / SCALE; k++) {
    const x = (k * 0.25 - ox) * SCALE; line(g, [x, GROUND], [x, GROUND + 8]);
  }
  const sf = foot(q1), wf = foot(q1 + q2);
  const geo = {t: e.t[i], index: i, hip: P(xh, yh), stance_foot: P(...sf), swing_foot: P(...wf), torso: P(...torso), plumes: []};
  // Friction cone at the stance foot (its half-angle atan(mu)).
  const cone = 0.45, mu = p.friction, fp = P(...sf);
  g.strokeStyle = "#9a9a9a"; g.setLineDash([4, 3]); g.lineWidth = 1;
  const r = cone / Math.sqrt(1 + mu * mu);
  line(g, fp, P(sf[0] + mu * r, sf[1] + r)); line(g, fp, P(sf[0] - mu * r, sf[1] + r));
  g.setLineDash([]);
  g.lineCap = "round";
  g.strokeStyle = "#78a0e6"; g.lineWidth = 5; line(g, P(xh, yh), P(...wf));
  g.strokeStyle = "#1e50c8"; g.lineWidth = 6; line(g, P(xh, yh), P(...sf));
  g.strokeStyle = "#282828"; g.lineWidth = 6; line(g, P(xh, yh), P(...torso));
  disc(g, P(xh, yh), 7, "#282828"); disc(g, P(...torso), 9, "#282828");
  // Thruster plumes, opposite to each thruster's force, 1 cm per newton.
  g.strokeStyle = "#e67814"; g.lineWidth = 6;
  for (let j = 0; j < e.thrust.length; j++) {
    const f = e.thrust[j][i] || 0;
    const m = [xh + p.mount[j] * ax[0] + p.mount_normal[j] * nm[0], yh + p.mount[j] * ax[1] + p.mount_normal[j] * nm[1]];
    const d = [Math.cos(p.direction[j]) * ax[0] + Math.sin(p.direction[j]) * nm[0],
               Math.cos(p.direction[j]) * ax[1] + Math.sin(p.direction[j]) * nm[1]];
    const end = [m[0] - 0.01 * f * d[0], m[1] - 0.01 * f * d[1]];
    if (Math.abs(f) > 1e-6) line(g, P(...m), P(...end));
    geo.plumes.push([P(...m), P(...end)]);
  }
  // Ground forces (tangential, normal), 1 cm per newton.
  g.strokeStyle = "#14a03c"; g.lineWidth = 3;
  if (e.sN[i] !== null) line(g, P(...sf), P(sf[0] + 0.01 * e.sT[i], sf[1] + 0.01 * e.sN[i]));
  if (e.rN[i] !== null) line(g, P(...wf), P(wf[0] + 0.01 * e.rT[i], wf[1] + 0.01 * e.rN[i]));
  g.lineCap = "butt";
  // A push within 40 ms: an arrow at the hip with its impulse.
  for (const [tp, jx] of e.pushes) {
    if (t >= tp && t - tp < 0.04) {
      const h = P(xh, yh), s = Math.sign(jx) || 1;
      g.strokeStyle = "#c000c0"; g.lineWidth = 3; line(g, [h[0] - s * 50, h[1] - 20], [h[0] - s * 12, h[1] - 4]);
      g.fillStyle = "#c000c0"; g.font = "bold 13px sans-serif";
      g.fillText(`push ${jx.toFixed(3)} N s`, h[0] - s * 50 - (s > 0 ? 40 : -4), h[1] - 26);
    }
  }
  // Text.
  g.fillStyle = e.color; g.font = "bold 14px sans-serif"; g.fillText(e.name, 8, 18);
  // The sample's figures, in the ground band under the robot.
  g.fillStyle = "#222"; g.font = "12px ui-monospace,monospace";
  const phase = e.win[i] ? "DS window" : "single support";
  const steps = e.impacts.filter(x => x <= t).length;
  g.fillText(`t ${e.t[i].toFixed(4)} s  step ${steps}  ${phase}`, 8, GROUND + 15);
  const th = e.thrust.map(c => fmt(c[i], 1)).join(", ");
  g.fillText(`thrust [${th}] N  hip torques ${fmt(e.u2[i], 2)}, ${fmt(e.u3[i], 2)} N m`, 8, GROUND + 30);
  g.fillText(`stance |T|/N ${fmt(e.ratio[i], 3)} (mu ${mu.toFixed(3)})  N ${fmt(e.sN[i], 1)} N`, 8, GROUND + 45);
  if (e.termination && t >= e.termination.t) {
    g.fillStyle = "rgba(200,0,0,0.9)"; g.font = "bold 15px sans-serif";
    g.fillText(`terminated: ${e.termination.reason} at ${e.termination.t.toFixed(3)} s`, 8, 38);
  } else if (t > e.end) {
    g.fillStyle = "#555"; g.font = "bold 14px sans-serif"; g.fillText(`episode ended at ${e.end.toFixed(3)} s`, 8, 38);
  }
  state.geometry[e.name] = geo;
}
function line(g, a, b) { g.beginPath(); g.moveTo(a[0], a[1]); g.lineTo(b[0], b[1]); g.stroke(); }
function disc(g, c, r, col) { g.fillStyle = col; g.beginPath(); g.arc(c[0], c[1], r, 0, 2 * Math.PI); g.fill(); }

// ---- plots
const PW = Math.max(700, Math.min(1200, window.innerWidth - 40)), LEFT = 64, RIGHT = 14;
const plotsDiv = document.getElementById("plots");
function range() {
  if (!state.zoom) return [T_START, T_END];
  const h = state.zoom / 2;
  let a = state.t - h, b = state.t + h;
  if (a < T_START) { b += T_START - a; a = T_START; }
  if (b > T_END) { a = Math.max(T_START, a - (b - T_END)); b = T_END; }
  return [a, b];
}
function timeToX(t) { const [a, b] = range(); return LEFT + (t - a) / Math.max(b - a, 1e-9) * (PW - LEFT - RIGHT); }
function xToTime(x) { const [a, b] = range(); return a + (x - LEFT) / (PW - LEFT - RIGHT) * (b - a); }
const DASH = [[], [6, 3], [2, 2], [10, 3, 2, 3]];
function series(key, j) { return e => (j === undefined ? e[key] : e[key][j]); }
const PLOTS = [
  {title: "events", h: 40 + 18 * E.length, kind: "events"},
  {title: "thrust of each thruster [N]: thruster 0 solid, 1 dashed, 2 dotted", h: 120, allThrusters: true},
  {title: "hip torques u2 (solid), u3 (dashed) [N m]", h: 120, lines: [{label: "u2", get: series("u2"), dash: 0}, {label: "u3", get: series("u3"), dash: 1}]},
  {title: "stance foot |T|/N; dashed: mu", h: 110, lines: [{label: "|T|/N", get: series("ratio"), dash: 0}], mu: true},
  {title: "normal force [N]: stance (solid), rear foot in a window (dotted)", h: 110,
   lines: [{label: "stance N", get: series("sN"), dash: 0}, {label: "rear N", get: series("rN"), dash: 2}]},
  {title: "invariance error at window ends [rad]", h: 100, kind: "window_ends"},
  {title: "hip speed per gait step [m/s]", h: 100, kind: "steps"},
];
for (const p of PLOTS) {
  const [c, g] = makeCanvas(plotsDiv, PW, p.h); p.c = c; p.g = g;
  const drag = ev => { if (ev.buttons & 1 || ev.type === "mousedown") setTime(xToTime(ev.offsetX)); };
  c.addEventListener("mousedown", drag); c.addEventListener("mousemove", drag);
}
function yRange(p, a, b) {
  let lo = Infinity, hi = -Infinity;
  const take = v => { if (v !== null && isFinite(v)) { lo = Math.min(lo, v); hi = Math.max(hi, v); } };
  for (const e of E) {
    if (p.kind === "window_ends") { for (const [t, v] of e.window_ends) if (t >= a && t <= b) take(v); continue; }
    if (p.kind === "steps") { for (const s of e.steps) if (s[1] >= a && s[0] <= b) take(s[2]); continue; }
    const i0 = lastAtOrBefore(e.t, a), i1 = lastAtOrBefore(e.t, b);
    const ls = p.allThrusters ? e.thrust.map((_, j) => series("thrust", j)) : p.lines.map(l => l.get);
    for (const get of ls) { const col = get(e); for (let i = i0; i <= i1; i++) take(col[i]); }
    if (p.mu) take(e.plant.friction);
  }
  if (!isFinite(lo)) { lo = 0; hi = 1; }
  if (p.kind === "window_ends" || p.mu || p.allThrusters) lo = Math.min(lo, 0);
  if (hi - lo < 1e-9) { hi += 0.5; lo -= 0.5; }
  const pad = (hi - lo) * 0.08;
  return [lo - pad, hi + pad];
}
function drawPlot(p) {
  const g = p.g, h = p.h, [a, b] = range();
  g.clearRect(0, 0, PW, h); g.fillStyle = "#fff"; g.fillRect(LEFT, 2, PW - LEFT - RIGHT, h - 16);
  g.save(); g.beginPath(); g.rect(LEFT, 2, PW - LEFT - RIGHT, h - 16); g.clip();
  for (const e of E) {  // windows, shaded in each episode's colour
    g.fillStyle = e.color + "1f";
    for (const [w0, w1] of e.windows) if (w1 >= a && w0 <= b) g.fillRect(timeToX(w0), 2, Math.max(timeToX(w1) - timeToX(w0), 1), h - 16);
  }
  const top = 2, bottom = h - 14;
  const labels = [];
  if (p.kind === "events") {
    E.forEach((e, k) => {
      const y = top + 30 + 18 * k;
      g.fillStyle = e.color; g.strokeStyle = e.color; g.lineWidth = 1.5;
      labels.push([e.name, e.color, y]);
      for (const t of e.impacts) if (t >= a && t <= b) line(g, [timeToX(t), y - 7], [timeToX(t), y + 7]);
      g.font = "11px sans-serif";
      let free = -Infinity;  // labels only where they do not overlap
      for (const [t, jx] of e.pushes) if (t >= a && t <= b) {
        const x = timeToX(t); g.beginPath(); g.moveTo(x, y - 7); g.lineTo(x - 5, y + 3); g.lineTo(x + 5, y + 3); g.fill();
        const label = `${jx.toFixed(3)} N s`;
        if (x + 6 >= free) { g.fillText(label, x + 6, y + 4); free = x + 12 + g.measureText(label).width; }
      }
      if (e.termination && e.termination.t >= a && e.termination.t <= b) {
        const x = timeToX(e.termination.t); g.strokeStyle = "#c00"; g.lineWidth = 2.5;
        line(g, [x - 5, y - 6], [x + 5, y + 6]); line(g, [x - 5, y + 6], [x + 5, y - 6]);
        g.fillStyle = "#c00"; g.font = "bold 11px sans-serif"; g.fillText(e.termination.reason, x + 8, y + 4);
      }
    });
  } else {
    const [lo, hi] = yRange(p, a, b), Y = v => bottom - (v - lo) / (hi - lo) * (bottom - top);
    g.strokeStyle = "#eee"; g.lineWidth = 1;
    if (lo < 0 && hi > 0) { g.strokeStyle = "#bbb"; line(g, [LEFT, Y(0)], [PW - RIGHT, Y(0)]); }
    for (const e of E) {
      g.strokeStyle = e.color; g.fillStyle = e.color; g.lineWidth = 1.4;
      if (p.kind === "window_ends") {
        for (const [t, v] of e.window_ends) if (t >= a && t <= b) { g.beginPath(); g.arc(timeToX(t), Y(v), 3, 0, 7); g.fill(); }
        continue;
      }
      if (p.kind === "steps") {
        g.lineWidth = 2.5;
        for (const [s0, s1, v] of e.steps) if (s1 >= a && s0 <= b) line(g, [timeToX(s0), Y(v)], [timeToX(s1), Y(v)]);
        continue;
      }
      const i0 = Math.max(0, lastAtOrBefore(e.t, a) - 1), i1 = Math.min(e.t.length - 1, lastAtOrBefore(e.t, b) + 1);
      const ls = p.allThrusters ? e.thrust.map((_, j) => ({get: series("thrust", j), dash: j})) : p.lines;
      for (const l of ls) {
        const col = l.get(e); g.setLineDash(DASH[l.dash % DASH.length]); g.beginPath(); let pen = false;
        for (let i = i0; i <= i1; i++) {
          const v = col[i]; if (v === null) { pen = false; continue; }
          const x = timeToX(e.t[i]), y = Y(v); if (pen) g.lineTo(x, y); else { g.moveTo(x, y); pen = true; }
        }
        g.stroke(); g.setLineDash([]);
      }
      if (p.mu) { g.setLineDash([5, 4]); line(g, [LEFT, Y(e.plant.friction)], [PW - RIGHT, Y(e.plant.friction)]); g.setLineDash([]); }
    }
    g.restore(); g.save();
    g.fillStyle = "#444"; g.font = "10px sans-serif"; g.textAlign = "right";
    g.fillText(hi.toPrecision(3), LEFT - 4, top + 9); g.fillText(lo.toPrecision(3), LEFT - 4, bottom);
  }
  g.restore();
  g.fillStyle = "#222"; g.font = "11px sans-serif"; g.textAlign = "left"; g.fillText(p.title, LEFT + 4, 12);
  if (p.kind === "events") {
    g.fillStyle = "#444"; g.font = "10px sans-serif";
    g.fillText("impacts |   pushes \u25b2 with their impulse (zoom the time axis for every label)   "
               + "termination \u2715 and its reason   shaded: double-support windows", LEFT + 60, 12);
    g.textAlign = "right"; g.font = "bold 10px sans-serif";
    for (const [name, color, y] of labels) { g.fillStyle = color; g.fillText(name.slice(0, 10), LEFT - 4, y + 4); }
    g.textAlign = "left";
  }
  g.fillStyle = "#666"; g.font = "10px sans-serif";
  g.fillText(`${a.toFixed(3)} s`, LEFT, h - 2); g.textAlign = "right"; g.fillText(`${b.toFixed(3)} s`, PW - RIGHT, h - 2); g.textAlign = "left";
  // The cursor.
  const x = Math.round(timeToX(state.t)) + 0.5;
  g.strokeStyle = CURSOR; g.lineWidth = 1; line(g, [x, 0], [x, h - 14]);
  p.cursorX = x;
}
const CURSOR = "#ff00aa";

// ---- controls
const playBtn = document.getElementById("play"), speedSel = document.getElementById("speed");
const scrub = document.getElementById("scrubber"), clock = document.getElementById("clock"), zoomSel = document.getElementById("zoom");
scrub.min = T_START; scrub.max = T_END; scrub.step = 0.0001; scrub.value = T_START;
function render() {
  for (const v of views) drawBiped(v, state.t);
  for (const p of PLOTS) drawPlot(p);
  clock.textContent = `t = ${state.t.toFixed(4)} s`;
}
function setTime(t) {
  state.t = Math.min(Math.max(t, T_START), T_END);
  scrub.value = state.t;
  render();
}
function play() {
  if (state.t >= T_END) state.t = T_START;
  state.playing = true; state.last = null; playBtn.innerHTML = "&#10074;&#10074; pause";
  requestAnimationFrame(tick);
}
function pause() { state.playing = false; playBtn.innerHTML = "&#9654; play"; }
function tick(now) {
  if (!state.playing) return;
  if (state.last !== null) setTime(state.t + (now - state.last) / 1000 * state.speed);
  state.last = now;
  if (state.t >= T_END) { pause(); return; }
  requestAnimationFrame(tick);
}
playBtn.addEventListener("click", () => (state.playing ? pause() : play()));
speedSel.addEventListener("change", () => { state.speed = parseFloat(speedSel.value); });
zoomSel.addEventListener("change", () => { state.zoom = parseFloat(zoomSel.value); render(); });
scrub.addEventListener("input", () => { pause(); setTime(parseFloat(scrub.value)); });
document.addEventListener("keydown", ev => {
  if (ev.target.tagName === "SELECT" || ev.target.tagName === "INPUT") return;  // their own keys
  if (ev.code === "Space") { ev.preventDefault(); state.playing ? pause() : play(); }
  if (ev.code === "ArrowRight") { pause(); setTime(state.t + 0.002); }
  if (ev.code === "ArrowLeft") { pause(); setTime(state.t - 0.002); }
});
state.speed = parseFloat(speedSel.value);
render();

// For tests and scripts: the time, the drawn geometry (canvas pixels) and the plots' cursor.
window.__viewer = {
  errors, setTime, play, pause, timeToX,
  get time() { return state.t; }, get playing() { return state.playing; },
  get geometry() { return JSON.parse(JSON.stringify(state.geometry)); },
  cursors() { return PLOTS.map(p => p.cursorX); },
  plotCanvases() { return PLOTS.map(p => p.c); }, bipedCanvases() { return views.map(v => v.c); },
  range: () => range(), start: T_START, end: T_END, cursorColor: CURSOR, dpr: DPR,
};
})();
"""


if __name__ == "__main__":  # pragma: no cover - a pointer to the command
    import sys

    sys.exit("the command that runs policies and writes a viewer page is train/viewer.py in the repository "
             "(it builds the policies with train/benchmark.py): python train/viewer.py --policies nmpc default "
             "--seed 10000 --scenario nominal --out page.html; from Python: thruster_biped.viewer.write_html")
