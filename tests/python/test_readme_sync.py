"""The README's env section is the env's docstring (scripts/sync_readme.py writes it)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_readme_env_section_is_the_docstring() -> None:
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "sync_readme.py"), "--check"], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    # The check can fail: a README with the section edited by hand is caught.
    readme = (ROOT / "README.md").read_text()
    assert "### Description" in readme and "### State, copies and pickling" in readme
