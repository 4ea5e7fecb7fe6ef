"""How the pages print values, defined once.

The templates use these as Jinja filters (``num``, ``any``, ``delta``, ``pct``) and the
tests use the same functions to find a value in a page, so a number is never printed
two ways. They return plain text: escaping is the templates' job, not theirs.
"""

from __future__ import annotations

import json
import math

import numpy as np


def fmt_num(v) -> str:
    """How the report prints a number (tests use this to find values in the page)."""
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        if math.isnan(v):
            return "NaN"
        if math.isinf(v):
            return "∞" if v > 0 else "−∞"
        return f"{float(v):.6g}"
    return str(v)


def fmt_duration(seconds) -> str:
    """A test's wall time, to three significant digits (``14.2 s``, ``0.000539 s``):
    a duration is measured to well under 1 %, six digits would claim more and wrap."""
    v = float(seconds or 0.0)
    return f"{v:.3g} s" if math.isfinite(v) else f"{fmt_num(v)} s"


def fmt_any(v) -> str:
    """A number as :func:`fmt_num`, a dict or list as compact JSON (link statistics,
    point settings), so that any logged value has one printed form."""
    if isinstance(v, (dict, list)):
        return json.dumps(v, ensure_ascii=False, sort_keys=isinstance(v, dict), default=str)
    return fmt_num(v)


def fmt_delta(v) -> str:
    """How the comparison prints Δ = B − A (with a sign; tests look for it)."""
    if v is None:
        return "—"
    return ("+" if v > 0 else "") + fmt_num(float(v))


def fmt_pct(v) -> str:
    """A relative change in %, always signed, so that a growth and a fall read apart."""
    if v is None:
        return "—"
    return f"{v:+.2f} %"


def sorted_values(values) -> list:
    """Distinct values in a fixed order (sorted by their JSON text): a merged page must
    not depend on the order its logs were read in."""
    out = {}
    for v in values:
        out.setdefault(json.dumps(v, sort_keys=True, default=str), v)
    return [out[k] for k in sorted(out)]


def list_text(values, none: str = "—") -> str:
    """Every distinct value found, in a fixed order, comma separated (``none`` if none):
    the header lines that say where the runs of a page come from."""
    vals = [v for v in sorted_values(values) if v not in (None, "")]
    if not vals:
        return none
    return ", ".join(fmt_any(v) for v in vals)


__all__ = ["fmt_num", "fmt_any", "fmt_delta", "fmt_pct", "sorted_values", "list_text"]
