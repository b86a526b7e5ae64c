"""The report as one HTML file: Jinja2 templates (autoescaped), inlined style and script, a strict CSP.

Everything the page needs is inside it: the figures are ``data:`` URIs, the
style sheet and the sorting script are inlined from this package's files, and
fonts are the reader's system fonts.  A Content-Security-Policy lets the page
load nothing else (``default-src 'none'``; images only from ``data:``) and run
only its own script and style, named by their SHA-256 hashes, so even a value
that escaped escaping could neither run nor fetch anything.  Every value from a
study or a run folder goes through Jinja2's autoescaping.
"""

from __future__ import annotations

import base64
import hashlib
from importlib import resources
from pathlib import Path

import jinja2
from markupsafe import Markup

from tdlab import out_files


def asset(name: str) -> str:
    """A file of the report's templates folder (its style sheet, its script)."""
    return resources.files("tdlab.report").joinpath("templates", name).read_text(encoding="utf-8")


def _sha256(text: str) -> str:
    return "sha256-" + base64.b64encode(hashlib.sha256(text.encode("utf-8")).digest()).decode("ascii")


def content_security_policy(style: str, script: str) -> str:
    """Nothing from outside; images only as data: URIs; only this page's own style and script run."""
    return (f"default-src 'none'; img-src data:; style-src '{_sha256(style)}'; script-src '{_sha256(script)}'; "
            "base-uri 'none'; form-action 'none'")


def environment() -> jinja2.Environment:
    return jinja2.Environment(
        loader=jinja2.PackageLoader("tdlab.report", "templates"),
        autoescape=True,                 # every template, whatever its file name
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
    )


def render(context: dict) -> str:
    """The page's HTML from ``context`` (see :func:`tdlab.report.report` for what it holds)."""
    style, script = asset("report.css"), asset("report.js")
    template = environment().get_template("report.html.j2")
    return template.render(**context, style=Markup(style), script=Markup(script),
                           csp=content_security_policy(style, script))


def check_out_file(path: Path, force: bool) -> Path:
    """Refuse an --out that is not an .html file name, is a folder, or exists (without ``force``)."""
    return out_files.check_out_file(path, (".html", ".htm"), "the report is an HTML file and", force)


def write_atomically(path: Path, html: str) -> Path:
    """Write ``html`` whole or not at all (see :func:`tdlab.out_files.write_atomically`)."""
    return out_files.write_atomically(path, html)
