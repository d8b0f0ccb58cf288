"""The cells of the studies' Markdown tables: a rate as a percentage, a rate with its interval, SPL, a
time; None (nothing to show, e.g. no passable world) is "—"."""

from __future__ import annotations


def pct(x) -> str:
    """A rate in [0, 1] as a percentage with one decimal."""
    return "—" if x is None else f"{100 * x:.1f} %"


def ci(p: dict, field: str, ci: str) -> str:
    if p.get(field) is None:
        return "—"
    return f"{pct(p[field])} [{pct(p[ci][0])}, {pct(p[ci][1])}]"


def spl(config: dict) -> str:
    return "—" if config.get("spl") is None else f"{config['spl']:.3f}"


def seconds(value) -> str:
    return "—" if value is None else f"{value:.1f}"
