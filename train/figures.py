"""Redraw the paper's result figures from simulated walks (default: the NMPC, 10 gait steps).

    python train/figures.py --steps 10 --policy nmpc --out runs/figures

- ``fig5_joints.png``: joint angles (top) and velocities (bottom) over the walk, DS windows shaded.
- ``fig6_ground_forces.png``: friction ratio ``|T|/N`` and normal force at the stance and the rear
  foot inside the DS windows, the single supports omitted; green lines separate the windows.
- ``fig7_thrust.png``: the thrust inside the DS windows, the same way.
- ``fig9_erg_phase_portraits.png``: for the ERG presets generous / moderate / conservative
  (5.0 / 0.85 / 0.75 N m), the hip torques and the ``q1`` phase portrait with single support
  (blue), DS window (red) and impacts (green).

The walks come from ``thruster_biped.model.simulate_walk`` (every integration step recorded).
``--policy`` picks the DS thrust law: ``nmpc`` (the reference NMPC, thrust channels) or
``default`` (the default thrust law).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from thruster_biped import model  # noqa: E402

PRESETS = (("generous", 5.0), ("moderate", 0.85), ("conservative", 0.75))
LAWS = {"nmpc": "nmpc", "default": "recovery"}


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


def fig_joints(walk: dict, path: Path, title: str) -> None:
    fig, axes = plt.subplots(2, 3, figsize=(13, 5.5), sharex=True)
    labels = [("q1", "rad"), ("q2", "rad"), ("q3", "rad"), ("q1'", "rad/s"), ("q2'", "rad/s"), ("q3'", "rad/s")]
    for k, ax in enumerate(axes.flat):
        data = walk["qe"][:, k] if k < 3 else walk["qde"][:, k - 3]
        ax.plot(walk["time"], data, lw=1.2)
        shade_windows(ax, walk)
        ax.set_ylabel(f"{labels[k][0]} [{labels[k][1]}]")
    for ax in axes[1]:
        ax.set_xlabel("time [s]")
    fig.suptitle(f"Joint angles and velocities ({title}; DS windows shaded)")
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


def fig_ground_forces(walk: dict, mu: float, path: Path, title: str) -> None:
    fig, axes = plt.subplots(2, 2, figsize=(12, 6), sharex=True)
    for row, key, name in ((0, "stance_force", "stance foot"), (1, "rear_force", "rear foot")):
        f = walk[key]
        with np.errstate(invalid="ignore", divide="ignore"):
            ratio = np.abs(f[:, 0]) / f[:, 1]
        x, r, bounds = concatenated_windows(walk, lambda seg: ratio[seg])
        _, n, _ = concatenated_windows(walk, lambda seg: f[seg, 1])
        axes[row, 0].plot(x, r, ".", ms=2)
        axes[row, 0].axhline(mu, color="k", ls="--", lw=0.8, label="mu")
        axes[row, 0].set_ylabel(f"|T|/N, {name}")
        axes[row, 0].legend(loc="upper right", fontsize=8)
        axes[row, 1].plot(x, n, ".", ms=2)
        axes[row, 1].axhline(0.0, color="k", lw=0.8)
        axes[row, 1].set_ylabel(f"N [N], {name}")
        for ax in axes[row]:
            for b in bounds:
                ax.axvline(b, color="tab:green", lw=0.8)
    for ax in axes[1]:
        ax.set_xlabel("time in the DS windows, laid end to end [ms]")
    fig.suptitle(f"Ground forces in the DS windows ({title}; NaN where a foot is not in contact)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fig_thrust(walk: dict, path: Path, title: str) -> None:
    fig, ax = plt.subplots(figsize=(10, 3.5))
    x, thrust, bounds = concatenated_windows(walk, lambda seg: walk["thrust"][seg])
    ax.plot(x, thrust, lw=1.2)
    for b in bounds:
        ax.axvline(b, color="tab:green", lw=0.8)
    ax.set_xlabel("time in the DS windows, laid end to end [ms]")
    ax.set_ylabel("thrust [N]")
    ax.set_title(f"Thruster action in the DS windows ({title})")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fig_erg(walks: list[tuple[str, float, dict]], path: Path, title: str) -> None:
    fig, axes = plt.subplots(len(walks), 3, figsize=(14, 3.2 * len(walks)), squeeze=False)
    for row, (name, limit, walk) in enumerate(walks):
        for j in range(2):
            ax = axes[row, j]
            ax.plot(walk["time"], walk["torque"][:, j], lw=1.0)
            ax.axhline(limit, color="k", ls="--", lw=0.8)
            ax.axhline(-limit, color="k", ls="--", lw=0.8)
            ax.set_ylim(-1.2 * min(limit, 2.0), 1.2 * min(limit, 2.0))
            ax.set_ylabel(f"u{j + 2} [N m]")
            ax.set_title(f"{name} (u_max = {limit} N m)", fontsize=9)
        ax = axes[row, 2]
        q1, q1d, win = walk["qe"][:, 0], walk["qde"][:, 0], walk["in_window"]
        ax.plot(np.where(~win, q1, np.nan), np.where(~win, q1d, np.nan), color="tab:blue", lw=1.0, label="single support")
        ax.plot(np.where(win, q1, np.nan), np.where(win, q1d, np.nan), color="tab:red", lw=1.5, label="DS window")
        # Impacts: the jump from the last single-support sample to the first window sample.
        for k in np.flatnonzero(win[1:] & ~win[:-1]) + 1:
            ax.plot(q1[k - 1 : k + 1], q1d[k - 1 : k + 1], color="tab:green", lw=1.5)
        ax.set_xlabel("q1 [rad]")
        ax.set_ylabel("q1' [rad/s]")
        if row == 0:
            ax.legend(fontsize=8, loc="lower right")
    fig.suptitle(f"ERG presets: hip torques and q1 phase portrait ({title}; impacts in green)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> list[Path]:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--steps", type=int, default=10, help="gait steps to simulate (default: 10)")
    p.add_argument("--policy", choices=sorted(LAWS), default="nmpc", help="DS thrust law (default: nmpc)")
    p.add_argument("--seed", type=int, default=0, help="seed of the perturbed start (default: 0)")
    p.add_argument("--noise", type=float, default=0.05, help="relative noise on the initial joint velocities (default: 0.05)")
    p.add_argument("--out", type=Path, default=Path("runs/figures"), help="output folder (default: runs/figures)")
    args = p.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    law = LAWS[args.policy]
    title = f"{args.policy}, {args.steps} gait steps"
    walk = model.simulate_walk(args.steps, law, seed=args.seed, noise=args.noise)
    paths = [args.out / name for name in ("fig5_joints.png", "fig6_ground_forces.png", "fig7_thrust.png", "fig9_erg_phase_portraits.png")]
    fig_joints(walk, paths[0], title)
    fig_ground_forces(walk, 0.3, paths[1], title)
    fig_thrust(walk, paths[2], title)
    erg = [(name, u, model.simulate_walk(args.steps, law, seed=args.seed, noise=args.noise, torque_limit=u)) for name, u in PRESETS]
    fig_erg(erg, paths[3], title)
    for name, u, w in erg:
        print(f"{name:12} u_max {u:4.2f} N m: {w['completed_steps']} gait steps, termination {w['termination_reason']}")
    print("wrote " + ", ".join(str(p) for p in paths))
    return paths


if __name__ == "__main__":
    main()
