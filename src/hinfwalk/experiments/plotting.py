"""The figure and file conventions every plot of the report shares.

A :func:`figure` is drawn off screen (Agg) at the report's resolution with a
constrained layout; :func:`save` writes it, making the folder. The resolution is
:func:`dpi` (110; ``hinfwalk reproduce --quick`` draws at 60 through :func:`resolution`:
the same figures, fewer pixels to render). Both the report's
figures (:mod:`hinfwalk.experiments.figures`) and the sections that draw their own
(:mod:`hinfwalk.experiments.paper_model`) take them from here.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

__all__ = ["dpi", "figure", "resolution", "save"]

#: The report's resolution [dots per inch].
DPI = 110
_dpi = [DPI]


def dpi() -> int:
    """The resolution figures are drawn and saved at now (:data:`DPI` unless inside
    :func:`resolution`)."""
    return _dpi[-1]


@contextlib.contextmanager
def resolution(value: int) -> Iterator[None]:
    """Draw and save the figures at ``value`` dpi inside the ``with`` block.

    Parameters
    ----------
    value : int
        Dots per inch.
    """
    _dpi.append(int(value))
    try:
        yield
    finally:
        _dpi.pop()


def figure(w: float = 8.0, h: float = 4.5) -> Figure:
    """A new off-screen figure of ``w`` x ``h`` inches at :func:`dpi`, constrained layout."""
    fig = Figure(figsize=(w, h), dpi=dpi(), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save(fig: Figure, path: str | Path) -> Path:
    """Write ``fig`` to ``path`` (:func:`dpi`, tight bounding box), creating its folder."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi(), bbox_inches="tight")
    return path
