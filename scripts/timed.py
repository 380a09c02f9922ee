"""Runs a command and writes its wall time as a results bundle (train/bundle.py: the commit, the
machine, the package versions), for the commands whose time the README states:

    python scripts/timed.py --out results/test-command.json --where "a new virtual environment, a clean clone" \\
        -- bash .ci/run

Exits with the command's exit code; writes the bundle only when the command succeeded.
"""

from __future__ import annotations

import argparse
import importlib.util
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _bundle_module():
    """thruster_biped.train.bundle, loaded from the checkout by its path: this Python need not have
    the package installed (the timed command, .ci/run, installs it into a virtual environment of its
    own), and the module needs nothing but the standard library."""
    spec = importlib.util.spec_from_file_location("bundle", ROOT / "envs" / "thruster_biped" / "train" / "bundle.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, required=True, help="the bundle to write")
    p.add_argument("--where", required=True, help="how the command was run (for the README)")
    p.add_argument("command", nargs=argparse.REMAINDER, help="the command, after --")
    args = p.parse_args(argv)
    command = args.command[1:] if args.command[:1] == ["--"] else args.command
    if not command:
        p.error("no command given")
    t0 = time.time()
    rc = subprocess.run(command).returncode
    if rc == 0:
        bundle = _bundle_module()
        bundle.write(args.out, dict(study="timed-command", command=" ".join(command), where=args.where,
                                    provenance=bundle.provenance(), wall_seconds=dict(total=time.time() - t0)))
    return rc


if __name__ == "__main__":
    sys.exit(main())
