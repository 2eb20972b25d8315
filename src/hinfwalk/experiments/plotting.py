"""The figure and file conventions every plot of the report shares.

A :func:`figure` is drawn off screen (Agg) at the report's resolution with a
constrained layout; :func:`save` writes it, making the folder. Both the report's
figures (:mod:`hinfwalk.experiments.figures`) and the sections that draw their own
(:mod:`hinfwalk.experiments.paper_model`) take them from here.
"""

from __future__ import annotations

from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

__all__ = ["figure", "save"]


def figure(w: float = 8.0, h: float = 4.5) -> Figure:
    """A new off-screen figure of ``w`` x ``h`` inches at 110 dpi, constrained layout."""
    fig = Figure(figsize=(w, h), dpi=110, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save(fig: Figure, path: str | Path) -> Path:
    """Write ``fig`` to ``path`` (110 dpi, tight bounding box), creating its folder."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    return path
