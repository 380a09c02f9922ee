"""Animate a simulated walk as a GIF (the env's rgb_array frames, drawn along the recorded
trajectory, so single support is shown too and not only the DS-window steps).

    python train/animate.py --steps 4 --policy nmpc --out runs/rollout.gif

One frame every ``--frame-ms`` of simulated time (default 10 ms, played at that rate); thrust is
drawn as the orange exhaust plume, ground forces in green. Needs Pillow (a matplotlib dependency).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from PIL import Image

import thruster_biped
from thruster_biped import model
from thruster_biped.render import sample_frame

LAWS = {"nmpc": "nmpc", "default": "recovery", "zero": "zero"}


def frames(steps: int, law: str, frame_ms: float, seed: int = 0) -> list[np.ndarray]:
    walk = model.simulate_walk(steps, law, seed=seed)
    spec = thruster_biped.ThrusterBipedEnv()._spec
    out, next_time = [], 0.0
    for i, t in enumerate(walk["time"]):
        if t + 1e-12 < next_time:
            continue
        next_time = t + frame_ms * 1e-3
        out.append(sample_frame(walk, i, spec))
    return out


def main(argv: list[str] | None = None) -> Path:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--steps", type=int, default=4, help="gait steps to simulate (default: 4)")
    p.add_argument("--policy", choices=sorted(LAWS), default="nmpc", help="DS thrust law (default: nmpc)")
    p.add_argument("--frame-ms", type=float, default=10.0, help="simulated time between frames [ms] (default: 10)")
    p.add_argument("--seed", type=int, default=0, help="seed of the start (default: 0)")
    p.add_argument("--out", type=Path, default=Path("runs/rollout.gif"), help="output GIF (default: runs/rollout.gif)")
    args = p.parse_args(argv)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    images = [Image.fromarray(f) for f in frames(args.steps, LAWS[args.policy], args.frame_ms, args.seed)]
    images[0].save(args.out, save_all=True, append_images=images[1:], duration=int(args.frame_ms), loop=0, optimize=True)
    print(f"wrote {args.out} ({len(images)} frames)")
    return args.out


if __name__ == "__main__":
    main()
