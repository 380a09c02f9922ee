"""Results bundles: one JSON file per run of a study (the main job, the complete study), holding
where it ran (the commit, the machine, the package versions), what it ran (the seeds, the
commands, each block's wall time) and every number that a table or figure of the documentation
shows. ``scripts/make_docs.py`` turns the committed bundles in ``results/`` into the README's
and the docs' tables; nothing there is typed by hand.
"""

from __future__ import annotations

import importlib.metadata
import json
import math
import os
import platform
import subprocess
from datetime import datetime, timezone
from pathlib import Path
from typing import Any


def checkout() -> Path:
    """The checkout a study runs in: the git work tree of the current directory (the study's
    commands run from the checkout's root: scripts/main-job.sh and scripts/reproduce.sh change to
    it), else that of this file (loaded from a source tree by its path, as scripts/timed.py does),
    else the current directory."""
    for folder in (Path.cwd(), Path(__file__).resolve().parent):
        try:
            top = subprocess.run(["git", "rev-parse", "--show-toplevel"], cwd=folder, capture_output=True, text=True,
                                 check=True).stdout.strip()
        except (OSError, subprocess.CalledProcessError):
            continue
        return Path(top)
    return Path.cwd()


#: The Python distributions whose versions a bundle records.
PACKAGES = ("thruster-biped", "numpy", "gymnasium", "torch", "stable-baselines3", "ray", "rliable", "matplotlib")


def _run(*cmd: str) -> str | None:
    try:
        return subprocess.run(cmd, cwd=checkout(), capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None


def commit() -> dict[str, Any]:
    """The checkout's commit and whether its tracked files differ from it (None outside git)."""
    sha = _run("git", "rev-parse", "HEAD")
    status = _run("git", "status", "--porcelain", "--untracked-files=no")
    return dict(sha=sha, dirty=bool(status) if status is not None else None)


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine() -> dict[str, Any]:
    """The machine: processor, cores, memory, system."""
    memory = None
    try:
        pages, size = os.sysconf("SC_PHYS_PAGES"), os.sysconf("SC_PAGE_SIZE")
        memory = round(pages * size / 2**30, 1)
    except (ValueError, OSError, AttributeError):
        pass
    return dict(cpu=cpu_model(), cores=os.cpu_count(), memory_gib=memory, system=platform.platform(),
                python=platform.python_version())


def packages() -> dict[str, str | None]:
    versions: dict[str, str | None] = {}
    for name in PACKAGES:
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            versions[name] = None
    versions["rustc"] = _run("rustc", "--version")
    return versions


def provenance() -> dict[str, Any]:
    """Where and when a result was made."""
    return dict(commit=commit(), date=datetime.now(timezone.utc).isoformat(timespec="seconds"), machine=machine(),
                packages=packages())


def finite(value: Any) -> Any:
    """``value`` with every non-finite float as None (JSON has no NaN), recursively."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite(v) for v in value]
    if hasattr(value, "item") and callable(value.item):  # numpy scalars
        return finite(value.item())
    return value


def write(path: Path, bundle: dict[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(finite(bundle), indent=1, sort_keys=False) + "\n")


def read(path: Path) -> dict[str, Any]:
    return json.loads(Path(path).read_text())


def collect(folder: Path) -> dict[str, Any]:
    """Every result file of a study's output folder, by its path under ``folder``: the sweeps'
    ``summary.json`` (without the per-trial records, kept in ``trials.csv``), the benchmarks'
    ``results.json`` and the policy selections' ``selection.json``."""
    found: dict[str, Any] = {}
    for path in sorted(folder.rglob("summary.json")) + sorted(folder.rglob("results.json")) + sorted(
            folder.rglob("selection.json")):
        rel = str(path.relative_to(folder))
        if rel == "results.json" or "/trials/" in rel:
            continue
        data = json.loads(path.read_text())
        if isinstance(data, dict):
            data.pop("trials", None)
        found[rel] = data
    return found


def block_seconds(blocks: Path, started: float, ended: float) -> dict[str, float]:
    """Each block's wall time from the lines ``NUMBER<TAB>UNIX_TIME<TAB>TITLE`` that a study writes
    as each block starts: ``install`` (from ``started`` to the first block), then ``"N. TITLE"``
    (to the next block's start, the last to ``ended``)."""
    rows = [line.split("\t", 2) for line in blocks.read_text().splitlines() if line.strip()]
    starts = [float(t) for _, t, _ in rows]
    out = {"install": starts[0] - started} if rows else {}
    for (number, _, title), start, end in zip(rows, starts, [*starts[1:], ended]):
        out[f"{number}. {title}"] = end - start
    return out


def main(argv: list[str] | None = None) -> None:
    import argparse
    import time

    p = argparse.ArgumentParser(description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)
    c = sub.add_parser("collect", help="write FOLDER/results.json from the result files of a study's FOLDER")
    c.add_argument("folder", type=Path)
    c.add_argument("--study", required=True, help="the study's name (reproduce)")
    c.add_argument("--command", required=True, help="the command that ran it")
    c.add_argument("--started", type=float, required=True, help="Unix time the study started")
    c.add_argument("--blocks", type=Path, default=None,
                   help="the study's block starts, one 'NUMBER<TAB>UNIX_TIME<TAB>TITLE' line each: a wall time per block")
    c.add_argument("--settings", nargs="*", default=[], metavar="KEY=VALUE",
                   help="the study's settings (seeds, env steps), recorded in the bundle; integer values as numbers")
    args = p.parse_args(argv)
    settings = {}
    for item in args.settings:
        key, eq, value = item.partition("=")
        if not eq:
            p.error(f"--settings takes KEY=VALUE, got {item!r}")
        settings[key] = int(value) if value.lstrip("-").isdigit() else value
    ended = time.time()
    wall = block_seconds(args.blocks, args.started, ended) if args.blocks else {}
    data = dict(study=args.study, command=args.command, provenance=provenance(), settings=settings,
                wall_seconds=dict(**wall, total=ended - args.started), results=collect(args.folder))
    write(args.folder / "results.json", data)
    print(f"the bundle: {args.folder / 'results.json'} ({len(data['results'])} result files)")


if __name__ == "__main__":
    main()
