"""Redraw the paper's result figures from recorded walks, for the NMPC and any other policies
side by side (default: the full-mode NMPC alone, 10 gait steps).

    python train/figures.py --steps 10 --policies nmpc runs/main/full/final_model.zip --out runs/figures

- ``fig5_joints.png``: joint angles (top) and velocities (bottom) over the walk, one curve per
  policy, the first policy's DS windows shaded.
- ``fig6_ground_forces.png``: friction ratio ``|T|/N`` and normal force at the stance and the rear
  foot inside the DS windows, the single supports omitted; green lines separate the windows
  (of the first policy).
- ``fig7_thrust.png``: the thrust inside the DS windows, the same way.
- ``fig9_erg_phase_portraits.png``: for the ERG presets generous / moderate / conservative
  (5.0 / 0.85 / 0.75 N m), the hip torques of every policy and, per policy, the ``q1`` phase
  portrait with single support (blue), DS window (red) and impacts (green). As in the paper the
  presets limit the single-support controller (env keyword ``single_support_torque_limit``); the
  DS window keeps the actuator limit ``torque_limit`` (5 N m), a peak rating for 20 ms against
  the continuous one of the stance (docs/MODEL.md §12, "ERG presets").

Every policy drives the same env (``ThrusterBiped-v0`` with ``record_trajectory=True``, every
integration step recorded) from the same seeded reset: ``nmpc`` / ``nmpc-full`` (the reference
NMPC, thrust or thrust-and-torque channels), ``default`` (the default thrust law), ``zero``, or the
path of an SB3 checkpoint (``.zip``, its VecNormalize statistics next to it, as train/train.py
writes them).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import thruster_biped  # noqa: E402
from thruster_biped import InvalidParameterError  # noqa: E402

from thruster_biped.train.benchmark import make_policy, policy_env_kwargs  # noqa: E402
from thruster_biped.train.policy_spec import PolicySpec, parse_policy  # noqa: E402

PRESETS = (("generous", 5.0), ("moderate", 0.85), ("conservative", 0.75))


def label_of(policy: str | PolicySpec) -> str:
    """A legend label a reader understands, short enough for a panel's title (the spec's)."""
    return parse_policy(policy).short_label


def record_walk(
    policy: str | PolicySpec, steps: int, seed: int, noise: float, torque_limit: float = 5.0, single_support_torque_limit: float | None = None
) -> dict:
    """One episode of ``policy`` for ``steps`` gait steps (or until it fails), every integration
    step recorded (:meth:`thruster_biped.ThrusterBipedEnv.trajectory`). ``torque_limit``: the
    actuator's hip-torque limit (both phases) [N m]; ``single_support_torque_limit``: the
    single-support controller's (``None``: the actuator's) [N m]."""
    env = gym.make(
        thruster_biped.ENV_ID,
        record_trajectory=True,
        max_gait_steps=steps,
        reset_noise_scale=noise,
        torque_limit=torque_limit,
        single_support_torque_limit=single_support_torque_limit,
        **policy_env_kwargs(policy),
    )
    controller = make_policy(policy, env)
    obs, _ = env.reset(seed=seed)
    done = False
    while not done:
        action, _ = controller.predict(obs, deterministic=True)
        obs, _, terminated, truncated, _ = env.step(np.asarray(action, np.float32).reshape(env.action_space.shape))
        done = terminated or truncated
    walk = env.unwrapped.trajectory()
    env.close()
    return walk


def window_segments(walk: dict) -> list[np.ndarray]:
    """Index arrays of the samples of each DS window."""
    idx = np.flatnonzero(walk["in_window"])
    if idx.size == 0:
        return []
    breaks = np.flatnonzero(np.diff(idx) > 1) + 1
    return np.split(idx, breaks)


def shade_windows(ax, walk: dict) -> None:
    for seg in window_segments(walk):
        ax.axvspan(walk["time"][seg[0]], walk["time"][seg[-1]], color="tab:red", alpha=0.15, lw=0)


def fig_joints(walks: list[tuple[str, dict]], path: Path, title: str) -> None:
    fig, axes = plt.subplots(2, 3, figsize=(13, 5.5), sharex=True)
    labels = [("q1", "rad"), ("q2", "rad"), ("q3", "rad"), ("q1'", "rad/s"), ("q2'", "rad/s"), ("q3'", "rad/s")]
    for k, ax in enumerate(axes.flat):
        for name, walk in walks:
            data = walk["qe"][:, k] if k < 3 else walk["qde"][:, k - 3]
            ax.plot(walk["time"], data, lw=1.2, label=name)
        shade_windows(ax, walks[0][1])
        ax.set_ylabel(f"{labels[k][0]} [{labels[k][1]}]")
    for ax in axes[1]:
        ax.set_xlabel("time [s]")
    if len(walks) > 1:
        axes[0, 0].legend(fontsize=8)
    fig.suptitle(f"Joint angles and velocities ({title}; DS windows of {walks[0][0]} shaded)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def concatenated_windows(walk: dict, key_fn) -> tuple[np.ndarray, np.ndarray, list[float]]:
    """(x, y, window boundaries) with the windows laid end to end, single supports omitted."""
    xs, ys, bounds, offset = [], [], [], 0.0
    for seg in window_segments(walk):
        t = walk["time"][seg] - walk["time"][seg[0]]
        xs.append(offset + t * 1e3)
        ys.append(key_fn(seg))
        offset += t[-1] * 1e3 + 1.0
        bounds.append(offset - 0.5)
    if not xs:
        return np.array([]), np.array([]), []
    return np.concatenate(xs), np.concatenate(ys), bounds[:-1]


def fig_ground_forces(walks: list[tuple[str, dict]], mu: float, path: Path, title: str) -> None:
    fig, axes = plt.subplots(2, 2, figsize=(12, 6), sharex=True)
    for row, key, foot in ((0, "stance_force", "stance foot"), (1, "rear_force", "rear foot")):
        for index, (name, walk) in enumerate(walks):
            f = walk[key]
            with np.errstate(invalid="ignore", divide="ignore"):
                ratio = np.abs(f[:, 0]) / f[:, 1]
            x, r, bounds = concatenated_windows(walk, lambda seg: ratio[seg])
            _, n, _ = concatenated_windows(walk, lambda seg: f[seg, 1])
            axes[row, 0].plot(x, r, ".", ms=2, label=name)
            axes[row, 1].plot(x, n, ".", ms=2, label=name)
            if index == 0:
                for ax in axes[row]:
                    for b in bounds:
                        ax.axvline(b, color="tab:green", lw=0.8)
        axes[row, 0].axhline(mu, color="k", ls="--", lw=0.8, label="mu")
        axes[row, 0].set_ylabel(f"|T|/N, {foot}")
        axes[row, 0].legend(loc="upper right", fontsize=8, markerscale=4)
        axes[row, 1].axhline(0.0, color="k", lw=0.8)
        axes[row, 1].set_ylabel(f"N [N], {foot}")
    for ax in axes[1]:
        ax.set_xlabel("time in the DS windows, laid end to end [ms]")
    fig.suptitle(f"Ground forces in the DS windows ({title}; NaN where a foot is not in contact)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fig_thrust(walks: list[tuple[str, dict]], path: Path, title: str) -> None:
    fig, ax = plt.subplots(figsize=(10, 3.5))
    for index, (name, walk) in enumerate(walks):
        x, thrust, bounds = concatenated_windows(walk, lambda seg: walk["thrust"][seg])
        ax.plot(x, thrust, lw=1.2, label=name)
        if index == 0:
            for b in bounds:
                ax.axvline(b, color="tab:green", lw=0.8)
    ax.set_xlabel("time in the DS windows, laid end to end [ms]")
    ax.set_ylabel("thrust [N]")
    ax.set_title(f"Thruster action in the DS windows ({title})")
    if len(walks) > 1:
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fig_erg(presets: list[tuple[str, float, list[tuple[str, dict]]]], path: Path, title: str, window_limit: float = 5.0) -> None:
    """Rows: presets (single-support torque limits); columns: u2, u3 (every policy; the first
    policy's DS windows shaded, where the actuator limit ``window_limit`` applies instead), then one
    q1 phase portrait per policy."""
    columns = 2 + len(presets[0][2])
    fig, axes = plt.subplots(len(presets), columns, figsize=(4.6 * columns, 3.2 * len(presets)), squeeze=False)
    for row, (preset, limit, walks) in enumerate(presets):
        for j in range(2):
            ax = axes[row, j]
            for name, walk in walks:
                ax.plot(walk["time"], walk["torque"][:, j], lw=1.0, label=name)
            shade_windows(ax, walks[0][1])
            ax.axhline(limit, color="k", ls="--", lw=0.8)
            ax.axhline(-limit, color="k", ls="--", lw=0.8)
            ax.set_ylim(-2.0, 2.0)
            ax.set_ylabel(f"u{j + 2} [N m]")
            ax.set_title(f"{preset}: SS limit {limit} N m (dashed), DS window {window_limit:g} N m (shaded)", fontsize=9)
        if len(walks) > 1:
            axes[row, 0].legend(fontsize=7)
        for col, (name, walk) in enumerate(walks, start=2):
            ax = axes[row, col]
            q1, q1d, win = walk["qe"][:, 0], walk["qde"][:, 0], walk["in_window"]
            ax.plot(np.where(~win, q1, np.nan), np.where(~win, q1d, np.nan), color="tab:blue", lw=1.0, label="single support")
            ax.plot(np.where(win, q1, np.nan), np.where(win, q1d, np.nan), color="tab:red", lw=1.5, label="DS window")
            # Impacts: the jump from the last single-support sample to the first window sample.
            for k in np.flatnonzero(win[1:] & ~win[:-1]) + 1:
                ax.plot(q1[k - 1 : k + 1], q1d[k - 1 : k + 1], color="tab:green", lw=1.5)
            ending = walk["termination_reason"] or f"{walk['completed_steps']} steps"
            ax.set_title(f"{name}, {preset} (SS {limit} N m): {ending}", fontsize=9)
            ax.set_xlabel("q1 [rad]")
            ax.set_ylabel("q1' [rad/s]")
            if row == 0 and col == 2:
                ax.legend(fontsize=8, loc="lower right")
    fig.suptitle(f"ERG presets on the single-support torques: hip torques and q1 phase portraits ({title}; impacts in green)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> list[Path]:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--steps", type=int, default=10, help="gait steps to simulate (default: 10)")
    p.add_argument("--policies", nargs="+", default=["nmpc-full"],
                   help="policy names (train/benchmark.py's: nmpc, nmpc-full, default, zero, ...) or SB3 checkpoint paths, "
                        "drawn side by side (default: nmpc-full, the paper's NMPC of thrust and hip torques)")
    p.add_argument("--seed", type=int, default=0, help="seed of the perturbed start (default: 0)")
    p.add_argument("--noise", type=float, default=0.05, help="relative noise on the initial joint velocities (default: 0.05)")
    p.add_argument("--out", type=Path, default=Path("runs/figures"), help="output folder (default: runs/figures)")
    args = p.parse_args(argv)
    try:
        policies = [parse_policy(q) for q in args.policies]
    except InvalidParameterError as e:
        p.error(str(e))
    args.out.mkdir(parents=True, exist_ok=True)
    title = f"{', '.join(label_of(q) for q in policies)}; {args.steps} gait steps, seed {args.seed}"
    walks = [(label_of(q), record_walk(q, args.steps, args.seed, args.noise)) for q in policies]
    paths = [args.out / name for name in ("fig5_joints.png", "fig6_ground_forces.png", "fig7_thrust.png", "fig9_erg_phase_portraits.png")]
    fig_joints(walks, paths[0], title)
    fig_ground_forces(walks, 0.3, paths[1], title)
    fig_thrust(walks, paths[2], title)
    presets = [
        (preset, u, [(label_of(q), record_walk(q, args.steps, args.seed, args.noise, single_support_torque_limit=u)) for q in policies])
        for preset, u in PRESETS
    ]
    fig_erg(presets, paths[3], title)
    for preset, u, runs in presets:
        for name, w in runs:
            print(f"{name:>16} {preset:12} SS limit {u:4.2f} N m (window 5 N m): {w['completed_steps']} gait steps, termination {w['termination_reason']}")
    print("wrote " + ", ".join(str(p) for p in paths))
    return paths


if __name__ == "__main__":
    main()
