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
import os
import tempfile
from importlib import resources
from pathlib import Path

import jinja2
from markupsafe import Markup

from tdlab.errors import UserError


def _asset(name: str) -> str:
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
    style, script = _asset("report.css"), _asset("report.js")
    template = environment().get_template("report.html.j2")
    return template.render(**context, style=Markup(style), script=Markup(script),
                           csp=content_security_policy(style, script))


def check_out_file(path: Path, force: bool) -> Path:
    """Refuse an --out that is not an .html file name, is a folder, or exists (without ``force``)."""
    if path.suffix.lower() not in (".html", ".htm"):
        raise UserError(f"--out {path}: the report is an HTML file; give a name ending in .html")
    if path.is_dir():
        raise UserError(f"--out {path}: is a folder; give a file name ending in .html")
    if path.exists() and not force:
        raise UserError(f"--out {path}: the file exists; choose another name or pass --force to replace it")
    if path.parent.exists() and not path.parent.is_dir():
        raise UserError(f"--out {path}: {path.parent} is not a folder")
    return path


def write_atomically(path: Path, html: str) -> Path:
    """Write ``html`` to a temporary file beside ``path`` and rename it into place."""
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".partial", dir=path.parent)
    try:
        with os.fdopen(handle, "w", encoding="utf-8") as stream:
            stream.write(html)
            stream.flush()
            os.fsync(stream.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(temporary, 0o666 & ~umask)   # mkstemp makes it private; the report gets the usual permissions
        os.replace(temporary, path)
    finally:
        if os.path.exists(temporary):
            os.unlink(temporary)
    return path
