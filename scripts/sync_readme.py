"""Copies the env's user documentation, the docstring of ``thruster_biped.env.ThrusterBipedEnv``
from ``## Description`` on, into README.md's "The environment" section (headings one level
down), so the two never disagree. ``--check``: exit 1 if the README is out of date instead.

    python scripts/sync_readme.py [--check]
"""

from __future__ import annotations

import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
START, END = "### Description", "### Vector environment and Stable-Baselines3"


def env_section() -> str:
    source = (ROOT / "envs" / "thruster_biped" / "env.py").read_text()
    doc = source[source.index("    ## Description"):source.index('    """\n\n    metadata')]
    return "#" + textwrap.dedent(doc).replace("\n## ", "\n### ").rstrip() + "\n\n"


def synced_readme() -> str:
    readme = (ROOT / "README.md").read_text()
    return readme[:readme.index(START)] + env_section() + readme[readme.index(END):]


def main() -> int:
    new = synced_readme()
    if "--check" in sys.argv[1:]:
        if new != (ROOT / "README.md").read_text():
            print("README.md's env section differs from ThrusterBipedEnv's docstring: run scripts/sync_readme.py")
            return 1
        return 0
    (ROOT / "README.md").write_text(new)
    return 0


if __name__ == "__main__":
    sys.exit(main())
