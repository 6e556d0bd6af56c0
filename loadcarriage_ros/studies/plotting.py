"""Matplotlib for the studies' figures: the Agg backend (no display) and one way to save."""

from __future__ import annotations

from pathlib import Path


def pyplot():
    """``matplotlib.pyplot`` on the Agg backend (imported on first use: the studies' analysis
    does not need matplotlib)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def save(fig, path, dpi: int = 100, *, mkdir: bool = False) -> Path:
    """Write ``fig`` as PNG at ``dpi`` (its parent folder created when ``mkdir``), close it and
    return the path."""
    path = Path(path)
    if mkdir:
        path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    pyplot().close(fig)
    return path


__all__ = ["pyplot", "save"]
