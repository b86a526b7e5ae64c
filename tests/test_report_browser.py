"""`tdlab report` in a real headless Chromium: screenshots, images, sorting, no network, hostile text.

Chromium is Debian's (``apt-get install chromium``; ``.ci/run`` installs it),
driven by Playwright without a browser download of its own.  Without it these
tests skip, naming the package; under ``TDLAB_REQUIRE_ALL=1`` (CI) they fail
instead (see ``system_packages.py``).  ``TDLAB_CHROMIUM`` names another
Chromium executable.
"""

from __future__ import annotations

import os
import re
import shutil
from pathlib import Path

import pytest

import tdlab
from report_runs import hostile_study, run_folder
from system_packages import require

CHROMIUM_FLAGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync"]
DESKTOP = {"width": 1280, "height": 900}
PHONE = {"width": 390, "height": 844}

#: Run in the page before anything else: records CSP violations and script errors.
WATCH = """
window.__violations = [];
window.__errors = [];
document.addEventListener("securitypolicyviolation",
                          e => window.__violations.push(e.violatedDirective + " " + e.blockedURI));
window.addEventListener("error", e => window.__errors.push(String(e.message)));
"""


def chromium_executable() -> str:
    path = os.environ.get("TDLAB_CHROMIUM") or shutil.which("chromium") or shutil.which("chromium-browser")
    return require(path, "Debian's chromium (a headless browser for the report's tests)",
                   "apt-get update && apt-get install -y chromium, or TDLAB_CHROMIUM=PATH")


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    """One headless Chromium for the module, with a fresh, empty profile."""
    from playwright.sync_api import sync_playwright

    executable = chromium_executable()
    with sync_playwright() as playwright:
        context = playwright.chromium.launch_persistent_context(
            str(tmp_path_factory.mktemp("chromium-profile")), executable_path=executable, headless=True,
            args=CHROMIUM_FLAGS, viewport=DESKTOP)
        yield context
        context.close()


class Opened:
    """A report opened in a page, with every request the browser made for it."""

    def __init__(self, context, path: Path, viewport: dict):
        self.requests: list[str] = []
        self.page = context.new_page()
        self.page.set_viewport_size(viewport)
        self.page.add_init_script(WATCH)
        self.page.on("request", lambda request: self.requests.append(request.url))
        self.page.goto(path.resolve().as_uri(), wait_until="load")
        self.url = path.resolve().as_uri()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.page.close()

    def js(self, expression: str):
        return self.page.evaluate(expression)

    def check_self_contained(self) -> None:
        """Every image decoded; nothing fetched but the file itself; no policy violation, no script error."""
        images = self.js("Array.from(document.images).map(i => [i.complete, i.naturalWidth, i.naturalHeight, i.alt])")
        assert images and all(done and w > 0 and h > 0 and alt for done, w, h, alt in images), images
        assert self.js("performance.getEntriesByType('resource').map(e => e.name)") == []
        assert [u for u in self.requests if not u.startswith("data:")] == [self.url]
        assert self.js("window.__violations") == [] and self.js("window.__errors") == []


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[str, Path]:
    base = tmp_path_factory.getbasetemp()
    return {name: run_folder(base, name) for name in ("cartpole", "cartpole-fast", "robot")}


def column_values(opened: Opened, table_id: str, column: int) -> list[str]:
    return opened.js(f"Array.from(document.querySelectorAll('#{table_id} tbody tr'))"
                     f".map(r => r.cells[{column}].getAttribute('data-sort'))")


def test_one_run_in_chromium_loads_every_image_from_itself_and_sorts(browser, runs, tmp_path):
    out = tdlab.report(runs["robot"], out=tmp_path / "robot.html")
    n_png = len(list((runs["robot"] / "plots").glob("*.png")))
    with Opened(browser, out, DESKTOP) as opened:
        opened.check_self_contained()
        assert opened.js("document.images.length") == n_png
        opened.page.screenshot(path=str(tmp_path / "desktop.png"), full_page=True)
        assert (tmp_path / "desktop.png").stat().st_size > 50_000
        heading = opened.js("document.querySelector('h1').textContent")  # a modified run says what changed
        assert heading.startswith("robot-collision-avoidance (modified: seeds=2, episodes=20"), heading
        assert opened.js("document.querySelector('details.study').open") is False
    cartpole = tdlab.report(runs["cartpole"], out=tmp_path / "cartpole.html")
    with Opened(browser, cartpole, DESKTOP) as opened:
        opened.check_self_contained()
        table = "run-1-cartpole-table"
        headers = opened.js(f"Array.from(document.querySelectorAll('#{table} th[data-col]'))"
                            ".map(th => [th.textContent.trim(), +th.dataset.col])")
        mean_column = next(col for text, col in headers if text == "mean")   # final training return, mean
        button = opened.page.locator(f"#{table} th[data-col='{mean_column}'] button")
        button.click()
        ascending = [float(v) for v in column_values(opened, table, mean_column)]
        assert ascending == sorted(ascending) and len(set(ascending)) > 1
        assert opened.js(f"document.querySelector('#{table} th[data-col=\"{mean_column}\"]')"
                         ".getAttribute('aria-sort')") == "ascending"
        button.click()
        descending = [float(v) for v in column_values(opened, table, mean_column)]
        assert descending == sorted(ascending, reverse=True)
        label_button = opened.page.locator(f"#{table} th[data-col='0'] button")
        label_button.click()
        labels = opened.js(f"Array.from(document.querySelectorAll('#{table} tbody th')).map(th => th.textContent)")
        assert labels == sorted(labels, key=str.lower)
        assert "Sorted by configuration, ascending" in opened.js("document.getElementById('sort-status').textContent")


def test_on_a_phone_the_page_fits_its_width(browser, runs, tmp_path):
    out = tdlab.report(runs["cartpole"], out=tmp_path / "cartpole.html")
    with Opened(browser, out, PHONE) as opened:
        opened.check_self_contained()
        assert opened.js("document.documentElement.scrollWidth") <= PHONE["width"]
        widths = opened.js("Array.from(document.images).map(i => i.getBoundingClientRect().right)")
        assert max(widths) <= PHONE["width"]
        opened.page.screenshot(path=str(tmp_path / "phone.png"), full_page=True)
        assert (tmp_path / "phone.png").stat().st_size > 30_000


def test_comparison_in_chromium_highlights_differences_and_prints_a_page_per_run(browser, runs, tmp_path):
    out = tdlab.report([runs["cartpole"], runs["cartpole-fast"]], out=tmp_path / "cmp.html")
    with Opened(browser, out, DESKTOP) as opened:
        opened.check_self_contained()
        differing = opened.js("Array.from(document.querySelectorAll('#studies-table tr.differs th code'))"
                              ".map(c => c.textContent)")
        assert "learner.alpha" in differing and "env.id" not in differing
        shown = "Array.from(document.querySelectorAll('#studies-table tbody tr')).filter(r => r.offsetParent).length"
        every = opened.js(shown)
        opened.page.locator("input[aria-controls='studies-table']").check()
        assert opened.js(shown) == len(differing) < every
        opened.page.screenshot(path=str(tmp_path / "comparison.png"), full_page=True)
        opened.page.emulate_media(media="print")
        breaks = opened.js("Array.from(document.querySelectorAll('main > section.chapter'))"
                           ".map(s => getComputedStyle(s).breakBefore)")
        assert breaks[0] != "page" and breaks[1:] == ["page", "page"]
        pdf = opened.page.pdf(format="A4", print_background=True)
        pages = len(re.findall(rb"/Type\s*/Page(?!s)", pdf))
        assert pdf.startswith(b"%PDF") and pages >= 3, pages   # the comparison, then a page (or more) per run


def test_hostile_study_name_and_label_are_shown_as_text_in_chromium(browser, tmp_path):
    name = "<script>window.__pwned = 1</script>"
    label = '"><img src=x onerror="window.__pwned = 2"><b>bold</b>'
    description = "</p><style>body{display:none}</style><a href='https://example.com'>link</a>"
    folder = tmp_path / "hostile"
    tdlab.run(hostile_study(name, label, description)).save(folder)
    out = tdlab.report(folder, out=tmp_path / "hostile.html")
    with Opened(browser, out, DESKTOP) as opened:
        opened.check_self_contained()
        assert opened.js("window.__pwned") is None
        assert opened.js("document.title") == name
        assert opened.js("document.querySelector('h1').textContent") == name
        assert opened.js("document.querySelector('.lede').textContent") == description
        assert opened.js("document.querySelectorAll('script').length") == 1
        assert opened.js("document.querySelectorAll('b, a[href^=\"http\"], main style, header style').length") == 0
        rows = opened.js("Array.from(document.querySelectorAll('table.sortable tbody th')).map(th => th.textContent)")
        assert label in rows
        assert opened.js("getComputedStyle(document.body).display") == "block"
        opened.page.screenshot(path=str(tmp_path / "hostile.png"))
