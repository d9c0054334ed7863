"""Validation stages: Monte Carlo (:func:`validate`), falsification (:func:`falsify`) and the
seeded set sampler they share (:mod:`stlc.validate.sampling`).

``stlc.validate.falsify`` is the function (the module of the same name is
``importlib.import_module("stlc.validate.falsify")``).  Only numpy is imported here; scipy is
imported where it is used.
"""

from __future__ import annotations

from .falsify import falsify
from .montecarlo import validate
from .sampling import sample_initial, sample_set

__all__ = ["validate", "falsify", "sample_set", "sample_initial"]
