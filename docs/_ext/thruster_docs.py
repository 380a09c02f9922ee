"""Tables of the documentation generated at build time from the repository's own sources, so that
no scenario, keyword value or extra is typed by hand on a page:

- ``{scenarios-table}``: the evaluation scenarios, ``SCENARIOS`` of thruster_biped.train.scenarios;
- ``{training-scenarios-table}``: the training conditions, ``TRAINING`` and ``TRAINING_GROUPS``;
- ``{extras-table}``: the package's extras, ``[project.optional-dependencies]`` of pyproject.toml.

The scenarios' module is imported by its path in the source tree (the pages show the checkout's,
and the module needs nothing else of the package).
"""

from __future__ import annotations

import importlib.util
import re
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

from docutils import nodes
from sphinx.util.docutils import SphinxDirective

try:
    import tomllib
except ImportError:  # Python 3.10
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS_PATH = ROOT / "envs" / "thruster_biped" / "train" / "scenarios.py"


def load_scenarios() -> ModuleType:
    """envs/thruster_biped/train/scenarios.py as a module, by its path."""
    path = SCENARIOS_PATH
    spec = importlib.util.spec_from_file_location("_docs_train_scenarios", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up while the class is built
    spec.loader.exec_module(module)
    return module


def user_text(text: str) -> str:
    """A description as a user page shows it: without development-history references."""
    text = re.sub(r",\s*issue \d+", "", text)
    return re.sub(r"\s*\(issue \d+\)", "", text)


def fmt(value: Any) -> str:
    """A keyword's value as Python reads it, floats to 10 significant digits (0.3 * 1.5 is 0.45)."""
    if isinstance(value, float):
        text = f"{value:.10g}"
        return text if any(c in text for c in ".einf") else text + ".0"
    if isinstance(value, str):
        return f'"{value}"'
    return repr(value)


def inline(text: str) -> list[nodes.Node]:
    """``text`` as inline nodes, each `backticked` part a literal."""
    out: list[nodes.Node] = []
    for i, part in enumerate(text.split("`")):
        if part:
            out.append(nodes.literal(part, part) if i % 2 else nodes.Text(part))
    return out


def table(header: list[str], rows: list[list[str]], widths: list[int] | None = None) -> nodes.table:
    """A docutils table; each cell a string whose `backticked` parts are literals."""
    widths = widths or [1] * len(header)
    tab = nodes.table(classes=["generated-table", "colwidths-given"])
    group = nodes.tgroup(cols=len(header))
    tab += group
    for w in widths:
        group += nodes.colspec(colwidth=w)

    def row(cells: list[str]) -> nodes.row:
        r = nodes.row()
        for cell in cells:
            entry = nodes.entry()
            entry += nodes.paragraph("", "", *inline(cell))
            r += entry
        return r

    head = nodes.thead()
    head += row(header)
    body = nodes.tbody()
    for cells in rows:
        body += row(cells)
    group += head
    group += body
    return tab


def keywords(points: list[dict[str, Any]]) -> str:
    """The env keywords of a scenario's points: a constant one as ``k=v``, a swept one with its values."""
    keys: list[str] = []
    for kw in points:
        keys += [k for k in kw if k not in keys]
    parts = []
    for k in keys:
        values = [kw.get(k) for kw in points]
        if all(v == values[0] for v in values):
            parts.append(f"`{k}={fmt(values[0])}`")
        else:
            parts.append(f"`{k}` = " + ", ".join(f"`{fmt(v)}`" for v in values))
    return "; ".join(parts) if parts else "the defaults"


class ScenariosTable(SphinxDirective):
    """The evaluation scenarios (``SCENARIOS``): one row per scenario."""

    def run(self) -> list[nodes.Node]:
        self.env.note_dependency(str(SCENARIOS_PATH))
        scenarios = load_scenarios().SCENARIOS
        rows = []
        for s in scenarios.values():
            values = ", ".join(f"{p.value:g}" for p in s.points) if s.axis else "one condition"
            rows.append([f"`{s.name}`", user_text(s.description), s.axis or "-", values,
                         keywords([dict(p.env_kwargs) for p in s.points])])
        return [table(["scenario", "condition", "swept quantity", "points", "env keywords"], rows, [12, 36, 14, 12, 26])]


class TrainingScenariosTable(SphinxDirective):
    """The training conditions (``TRAINING``, ``train/train.py --scenario``)."""

    def run(self) -> list[nodes.Node]:
        self.env.note_dependency(str(SCENARIOS_PATH))
        module = load_scenarios()
        groups = getattr(module, "TRAINING_GROUPS", {})
        rows = []
        for name, kwargs in module.TRAINING.items():
            grouped = groups.get(name, ())
            group_text = (f"{len(grouped)} equal groups of the training envs: "
                          + "; ".join(", ".join(f"`{k}={fmt(v)}`" for k, v in g.items()) for g in grouped)
                          if grouped else "-")
            rows.append([f"`{name}`", keywords([dict(kwargs)]), group_text])
        return [table(["`--scenario`", "env keywords of every training env", "groups (keywords updated per group)"],
                      rows, [18, 45, 45])]


class ExtrasTable(SphinxDirective):
    """The package's extras and what each one installs, from pyproject.toml."""

    def run(self) -> list[nodes.Node]:
        path = ROOT / "pyproject.toml"
        self.env.note_dependency(str(path))
        project = tomllib.loads(path.read_text())["project"]
        rows = [[f"`{name}`", ", ".join(f"`{r}`" for r in reqs)]
                for name, reqs in project.get("optional-dependencies", {}).items()]
        core = ", ".join(f"`{r}`" for r in project.get("dependencies", []))
        rows.insert(0, ["(none)", core or "-"])
        return [table(["extra", "installs"], rows, [12, 60])]


def setup(app) -> dict[str, Any]:
    app.add_directive("scenarios-table", ScenariosTable)
    app.add_directive("training-scenarios-table", TrainingScenariosTable)
    app.add_directive("extras-table", ExtrasTable)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
