"""Prints the requirements of pyproject.toml's extras named on the command line, one a line, with
the extras that name the package itself (``thruster-biped[train]``) expanded: what
scripts/install.sh installs while the wheel builds. The declaration stays pyproject.toml's alone.

    python scripts/requirements.py test
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def requirements(extras: list[str]) -> list[str]:
    try:
        import tomllib
    except ImportError:  # Python 3.10: nothing ahead of the build; the wheel's metadata brings it all
        return []
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    name = re.sub(r"[-_.]+", "-", project["name"]).lower()
    optional = project.get("optional-dependencies", {})
    out, seen, todo = list(project.get("dependencies", [])), set(), list(extras)
    while todo:
        extra = todo.pop()
        if extra in seen:
            continue
        if extra not in optional:
            raise SystemExit(f"requirements.py: no extra {extra!r} in pyproject.toml; valid: {', '.join(optional)}")
        seen.add(extra)
        for req in optional[extra]:
            own = re.fullmatch("[-_.]".join(map(re.escape, name.split("-"))) + r"\[([^\]]+)\]", req.strip(), re.IGNORECASE)
            if own:
                todo.extend(e.strip() for e in own.group(1).split(","))
            elif req not in out:
                out.append(req)
    return out


if __name__ == "__main__":
    print("\n".join(requirements([e for arg in sys.argv[1:] for e in arg.split(",")])))
