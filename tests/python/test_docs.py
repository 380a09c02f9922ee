"""The generated documentation: README.md's tables, docs/results.md, docs/benchmarks.md and
docs/environment.md are what scripts/make_docs.py writes from the committed bundles and the env's
docstring, and the generator refuses a page whose blocks it does not know."""

from __future__ import annotations

import importlib.util
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def make_docs():
    spec = importlib.util.spec_from_file_location("make_docs", ROOT / "scripts" / "make_docs.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_committed_docs_equal_what_the_generator_writes() -> None:
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "make_docs.py"), "--check"], capture_output=True,
                       text=True)
    assert r.returncode == 0, r.stdout + r.stderr


def test_an_edited_table_is_caught(tmp_path: Path) -> None:
    docs = make_docs()
    readme = (ROOT / "README.md").read_text()
    make = docs.outputs()[ROOT / "README.md"]
    assert make(readme) == readme
    # A number typed into a generated block is overwritten by the generator, so --check sees it.
    edited = re.sub(r"(<!-- generated:paper-table -->\n)", r"\1| typed | 0.0001 |\n", readme)
    assert edited != readme and make(edited) == readme
    with pytest.raises(SystemExit, match="no generator for block 'bogus'"):
        docs.fill(readme + "\n<!-- generated:bogus -->\nx\n<!-- /generated:bogus -->\n", docs.readme_blocks(
            docs.bundle.read(ROOT / "results" / "main-job.json"), docs.bundle.read(ROOT / "results" / "distillation.json")),
            Path("README.md"))
    with pytest.raises(SystemExit, match="missing generated blocks"):
        docs.fill("no blocks here", {"paper-table": "x"}, Path("README.md"))


def test_every_number_of_the_readme_tables_is_in_the_bundle() -> None:
    """The README's results tables quote the bundle: each number in them appears, rounded as shown,
    among the bundle's numbers (so a table cannot drift from its bundle unnoticed)."""
    docs = make_docs()
    main = docs.bundle.read(ROOT / "results" / "main-job.json")
    readme = (ROOT / "README.md").read_text()
    table = readme[readme.index("<!-- generated:paper-table -->"):readme.index("<!-- /generated:paper-table -->")]
    numbers: list[float] = []

    def walk(v) -> None:
        if isinstance(v, bool):
            return
        if isinstance(v, (int, float)):
            numbers.append(float(v))
        elif isinstance(v, dict):
            for x in v.values():
                walk(x)
        elif isinstance(v, list):
            for x in v:
                walk(x)

    walk(main)
    for cell in re.findall(r"(?<![\w.])\d+\.\d{2,4}(?![\w.])", table):
        digits = len(cell.split(".")[1])
        assert any(abs(round(n, digits) - float(cell)) < 0.5 * 10**-digits for n in numbers), cell


def test_the_readme_is_short_and_its_links_resolve() -> None:
    readme = (ROOT / "README.md").read_text()
    assert len(readme.encode()) <= 12 * 1024
    for target in re.findall(r"\]\(([^)#]+)\)", readme):
        if not target.startswith("http"):
            assert (ROOT / target).exists(), target
    assert (ROOT / "LICENSE").is_file() and (ROOT / "CITATION.cff").is_file()


def test_user_pages_name_no_commit_hashes_or_issue_numbers() -> None:
    """How a result was reached (commits, issues) belongs to the lab notebook, not to the pages a
    user reads; a commit of this repository named on them is caught by resolving it with git."""
    pages = [ROOT / "README.md", *sorted(p for p in (ROOT / "docs").glob("*.md") if p.name != "notebook.md")]
    assert len(pages) > 10
    found = []
    for page in pages:
        text = page.read_text()
        for token in set(re.findall(r"\b[0-9a-f]{7,40}\b", text)):
            if re.search(r"[a-f]", token) and re.search(r"[0-9]", token):
                r = subprocess.run(["git", "cat-file", "-e", f"{token}^{{commit}}"], cwd=ROOT, capture_output=True)
                if r.returncode == 0:
                    found.append(f"{page.name}: commit {token}")
        found += [f"{page.name}: {m}" for m in re.findall(r"\b[Ii]ssues? #?\d+\b", text)]
    assert found == []
