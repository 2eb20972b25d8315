"""Walking: reference gaits of a legged robot (see ``docs/walking.md``).

:mod:`hinfwalk.gait.reference` generates a periodic trot or crawl, dynamically exact at
every knot with that knot's contact set; :mod:`hinfwalk.gait.check` checks it
(:func:`check_gait`); :mod:`hinfwalk.gait.record` holds the :class:`Gait` record and its files.

Layer: the package imports only :mod:`hinfwalk.lti` and :mod:`hinfwalk.model`; the
design layer may import it.
"""

from hinfwalk.gait.reference import (
    GAITS,
    Gait,
    GaitCheck,
    check_gait,
    generate_gait,
    load_gait,
    save_gait,
)

__all__ = ["GAITS", "Gait", "GaitCheck", "check_gait", "generate_gait", "load_gait", "save_gait"]
