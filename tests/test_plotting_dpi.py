"""The report's figure resolution: 110 dpi, lower inside ``plotting.resolution``."""

from __future__ import annotations

import matplotlib.image as mpimg

from hinfwalk.experiments import plotting


def _pixels(path):
    return mpimg.imread(path).shape[:2]


def test_resolution_scales_the_saved_pixels_and_is_restored(tmp_path):
    def draw(name):
        fig = plotting.figure(4.0, 3.0)
        fig.add_subplot().plot([0, 1], [0, 1])
        return _pixels(plotting.save(fig, tmp_path / name))

    full = draw("a.png")
    with plotting.resolution(55):
        assert plotting.dpi() == 55
        low = draw("b.png")
    assert plotting.dpi() == plotting.DPI == 110
    again = draw("c.png")
    assert again == full  # left the block: the full resolution again
    # the tight bounding box trims a little; the pixel ratio follows the dpi ratio
    for f, lo in zip(full, low, strict=True):
        assert abs(lo / f - 55 / 110) < 0.05
