"""The one place where HTML is made: a Jinja2 environment with autoescape on.

Every value reaches a page through a template and is escaped there, whoever computed
it; nothing builds HTML in Python. The exceptions are marked
:class:`markupsafe.Markup` where they are made, with the reason: the SVG of a
:class:`~reports.figures.Figure` (svg.py escapes its text), the stylesheets read
from this package and the ``breakable`` filter (escapes, then adds ``<wbr>``). Numbers print through the filters of :mod:`reports.formatting`.

A page stays one self-contained file: the CSS is inlined in ``<style>``, the plots are
inline SVG, links go only to the MCAP files beside the page (relative) and to anchors.
"""

from __future__ import annotations

import datetime as _dt
import os
import re
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from urllib.parse import quote

from jinja2 import Environment, PackageLoader, StrictUndefined
from markupsafe import Markup, escape

from reports.formatting import fmt_any, fmt_delta, fmt_num, fmt_pct
from reports.dut_settings_section import HEADERS as SETTINGS_HEADERS
from reports.timing_section import HEADERS as TIMING_HEADERS, triple
from reports.verdict import OUTCOMES

ENV = Environment(loader=PackageLoader("reports", "templates"), autoescape=True,
                  undefined=StrictUndefined, trim_blocks=True, lstrip_blocks=True,
                  keep_trailing_newline=True)
#: where a name (metric, test id, sweep point) may break across lines: after these,
#: when a letter or digit follows. Browsers break at none of them by themselves.
_NAME_BREAK = re.compile(r"(::|[_/\[,=.])(?=[0-9A-Za-z])")


def breakable(text) -> Markup:
    """``text`` escaped, with a ``<wbr>`` after each separator of a name
    (``itae_pos_<wbr>improvement_pct``): a long name wraps at its parts, never inside a
    word, while its cell's narrowest width stays its longest part, not one letter.
    ``<wbr>`` adds no character, so the text copies and searches as written."""
    return Markup(_NAME_BREAK.sub(lambda m: m[1] + "<wbr>", str(escape(str(text)))))


ENV.filters.update(num=fmt_num, any=fmt_any, delta=fmt_delta, pct=fmt_pct, triple=triple,
                   breakable=breakable)
ENV.globals.update(outcomes=OUTCOMES, timing_headers=TIMING_HEADERS,
                   settings_headers=SETTINGS_HEADERS)


def stylesheet(*names: str) -> Markup:
    """The package's CSS files, concatenated, for a ``<style>`` element.

    Marked safe because they are files of this package, not data from a log; a
    stylesheet must not close the element it is inlined in.
    """
    css = "".join(resources.files("reports").joinpath(n).read_text(encoding="utf-8")
                  for n in names)
    if "</style" in css.lower():
        raise ValueError("a stylesheet must not close its <style> element")
    return Markup(css)


def render(template: str, **context) -> str:
    return ENV.get_template(template).render(**context)


def fragment(template: str, **context) -> Markup:
    """A part of a page rendered on its own (a section that may fail alone): the output
    of an autoescaping template, so it is safe to insert as it is."""
    return Markup(render(template, **context))


def section_error(sid: str, err: Exception) -> Markup:
    """What stands in for a section that could not be drawn: one odd log must not
    lose the page."""
    return ENV.get_template("macros.html.j2").module.section_error(sid, type(err).__name__,
                                                                   str(err))


def generated_now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M:%S UTC")


def relpath(path, base: Path) -> str:
    try:
        return os.path.relpath(os.path.abspath(path), os.path.abspath(base))
    except ValueError:          # another drive on Windows
        return str(path)


def badge(cls: str, text: str, rest: str | None = None) -> dict:
    """A value shown as a coloured tag (CSS class ``cls``), then ``rest``: what the
    ``value`` macro of macros.html.j2 draws for a mapping."""
    return {"badge": cls, "text": text, **({} if rest is None else {"rest": rest})}


@dataclass(frozen=True)
class Link:
    """A relative link from the page to an MCAP file beside it."""

    href: str
    title: str
    text: str


def file_link(path, base: Path, short: bool = False) -> Link:
    rel = relpath(path, base)
    return Link(quote(rel.replace(os.sep, "/")), rel, Path(path).name if short else rel)


__all__ = ["ENV", "Link", "badge", "file_link", "fragment", "generated_now", "relpath", "render",
           "section_error", "stylesheet"]
