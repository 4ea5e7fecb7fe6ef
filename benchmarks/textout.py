"""Plain-text tables for the benchmark scripts (run as `python benchmarks/NAME.py`)."""


def rule(width: int = 78) -> None:
    print("-" * width)


def table(headers: list[str], rows: list[list[str]], align: str) -> None:
    """Print rows under headers; ``align`` has one 'l' or 'r' per column."""
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(headers)]

    def fmt(cells):
        return "  ".join(c.ljust(w) if a == "l" else c.rjust(w)
                         for c, w, a in zip(cells, widths, align))
    print("  " + fmt(headers))
    print("  " + "  ".join("-" * w for w in widths))
    for r in rows:
        print("  " + fmt(r))
