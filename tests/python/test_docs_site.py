"""The documentation site: scripts/build-docs.sh --rustdoc builds docs/ with Sphinx and the Rust
core's rustdoc (warnings as errors in both) and checks its internal links; then the built front
page, the environment page and the Rust core's page are opened in headless Chromium (Debian's
chromium and chromium-driver, scripts/install-system-deps.sh; driven by selenium with that driver,
no browser download), which must show every image, resolve every relative link to a built file and
anchor, and log no script error.

Without the browser or the docs' packages the tests fail (they do not skip): CI installs them."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path
from types import ModuleType
from typing import Any
from urllib.parse import unquote, urlsplit
from urllib.request import url2pathname

import pytest

from helpers import headless_chromium
from thruster_biped.train import scenarios

ROOT = Path(__file__).resolve().parents[2]
SITE = ROOT / "docs" / "_build" / "html"


def check_links() -> ModuleType:
    spec = importlib.util.spec_from_file_location("check_links", ROOT / "scripts" / "check_links.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def site() -> Path:
    """The site, built once by the build script with this interpreter."""
    r = subprocess.run(["bash", str(ROOT / "scripts" / "build-docs.sh"), "--rustdoc"], cwd=ROOT, capture_output=True, text=True,
                       env={**os.environ, "PYTHON": sys.executable})
    assert r.returncode == 0, f"scripts/build-docs.sh failed:\n{r.stdout[-4000:]}\n{r.stderr[-8000:]}"
    assert (SITE / "index.html").is_file() and (SITE / "environment.html").is_file()
    return SITE


@pytest.fixture(scope="module")
def browser():
    yield from headless_chromium()


def open_page(driver, path: Path) -> None:
    """Loads ``path`` and waits until the document and every image have finished loading (lazy
    images are made eager first, so that an image below the fold is checked too)."""
    from selenium.webdriver.support.ui import WebDriverWait

    driver.get_log("browser")  # drop the entries of earlier pages
    driver.get(path.as_uri())
    wait = WebDriverWait(driver, 30)
    wait.until(lambda d: d.execute_script("return document.readyState") == "complete")
    driver.execute_script("for (const img of document.images) { if (img.loading === 'lazy') {"
                          " img.loading = 'eager'; img.src = img.src; } }")
    wait.until(lambda d: d.execute_script("return Array.from(document.images).every(i => i.complete)"))


def missing_images(driver) -> list[str]:
    return driver.execute_script(
        "return Array.from(document.images).filter(i => !(i.complete && i.naturalWidth > 0))"
        ".map(i => i.getAttribute('src'));")


def broken_relative_links(driver, page: Path, links: Any) -> list[str]:
    """Every relative ``<a href>`` of the open page, as the browser resolved it, must be a built file,
    and its fragment an id of that file (of the live document for the page itself)."""
    ids = set(driver.execute_script("return Array.from(document.querySelectorAll('[id], a[name]'))"
                                    ".map(e => e.id || e.getAttribute('name'));"))
    broken = []
    for raw, resolved in driver.execute_script(
            "return Array.from(document.querySelectorAll('a[href]')).map(a => [a.getAttribute('href'), a.href]);"):
        if not raw or links.is_external(raw):
            continue
        parts = urlsplit(resolved)
        target = Path(url2pathname(parts.path))
        if target.is_dir():
            target = target / "index.html"
        fragment = unquote(parts.fragment)
        if not target.is_file():
            broken.append(f"{raw}: no file {target}")
        elif fragment:
            known = ids if target.resolve() == page.resolve() else links.parse(target.resolve()).ids
            if fragment not in known:
                broken.append(f"{raw}: no anchor #{fragment} in {target.name}")
    return broken


def severe_logs(driver) -> list[dict[str, Any]]:
    return [entry for entry in driver.get_log("browser") if entry["level"] == "SEVERE"]


@pytest.mark.parametrize("name", ["index.html", "environment.html", "rust.html"])
def test_the_built_page_in_chromium_shows_its_images_resolves_its_links_and_logs_no_error(site, browser,
                                                                                          name: str) -> None:
    from selenium.webdriver.common.by import By

    page = site / name
    open_page(browser, page)
    title = browser.find_element(By.TAG_NAME, "h1").text
    assert {"environment.html": "ThrusterBiped-v0", "rust.html": "Rust core"}.get(name, "ThrusterBiped") in title
    images = browser.execute_script("return document.images.length")
    if name == "index.html":
        assert images >= 1  # the animated walk
    assert missing_images(browser) == []
    links = check_links()
    assert browser.execute_script("return document.querySelectorAll('a[href]').length") > 20
    assert broken_relative_links(browser, page, links) == []
    assert severe_logs(browser) == []
    if name == "rust.html":  # the rustdoc built with the site, linked and present
        hrefs = browser.execute_script("return Array.from(document.querySelectorAll('a[href]')).map(a => a.getAttribute('href'));")
        assert "rustdoc/thruster_biped_core/index.html" in hrefs
        assert (site / "rustdoc" / "thruster_biped_core" / "index.html").is_file()


def test_the_environment_page_is_the_envs_docstring_with_its_sections(site, browser) -> None:
    from selenium.webdriver.common.by import By

    open_page(browser, site / "environment.html")
    headings = [h.text.rstrip("#¶ ").strip() for h in browser.find_elements(By.CSS_SELECTOR, "article h2")]
    for section in ("Description", "Action Space", "Observation Space", "Rewards", "Starting State", "Episode End",
                    "Arguments", "Version History"):
        assert section in headings, headings
    assert len(browser.find_elements(By.CSS_SELECTOR, "article table")) >= 3  # actions, observations, arguments


def test_every_internal_link_of_the_site_resolves(site) -> None:
    links = check_links()
    assert links.broken_links(site) == []


def test_the_notebook_is_built_outside_the_navigation_and_linked_once_from_the_front_page(site) -> None:
    links = check_links()
    assert (site / "notebook.html").is_file()
    index = links.parse(site / "index.html")
    assert [url for tag, url in index.refs if tag == "a" and urlsplit(url).path == "notebook.html"] == ["notebook.html"]
    # The sidebar of any other page (furo's navigation tree) does not list it.
    for page in ("usage.html", "environment.html", "results.html"):
        text = (site / page).read_text()
        assert 'href="notebook.html"' not in text, page


def test_the_scenario_tables_are_generated_from_train_scenarios(site) -> None:
    text = " ".join(check_links().parse(site / "scenarios.html").text)
    for name in (*scenarios.SCENARIOS, *scenarios.TRAINING):
        assert name in text, name
    for key in scenarios.SCENARIOS["pushes"].points[-1].env_kwargs:
        assert key in text, key
    assert "issue" not in text.lower()


def test_the_link_checker_finds_a_missing_file_a_missing_anchor_and_a_missing_image(tmp_path: Path) -> None:
    (tmp_path / "index.html").write_text(
        '<h1 id="top">t</h1><a href="#top">ok</a><a href="other.html#there">ok</a><a href="https://example.org/x">ext</a>'
        '<a href="missing.html">x</a><a href="#nowhere">x</a><a href="other.html#nope">x</a><img src="gone.png">')
    (tmp_path / "other.html").write_text('<p id="there">o</p>')
    broken = check_links().broken_links(tmp_path)
    assert len(broken) == 4, broken
    assert any("missing.html" in b for b in broken) and any("#nowhere" in b for b in broken)
    assert any("#nope" in b for b in broken) and any("gone.png" in b for b in broken)
