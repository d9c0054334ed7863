"""Per-(trial, stream) reference of the counter-based draws of stlc.numerics.disturbances.

Obviously correct and slow: one :class:`numpy.random.Generator` over numpy's own
:class:`numpy.random.Philox` bit generator per (trial, stream), started so that its first block
is the one at counter ``(0, stream, trial, 0)`` (numpy increments the counter *before* each
block, so the generator starts at that counter minus one, with the borrow).  Its ``random()``
is ``(word >> 11)·2⁻⁵³``, the library's uniform; Box–Muller is written out per draw.  No shared
code with the library beyond numpy.
"""

from __future__ import annotations

import math

import numpy as np

MASK = (1 << 64) - 1


def _counter_minus_one(stream: int, trial: int) -> np.ndarray:
    value = (int(stream) << 64) | (int(trial) << 128)
    value = (value - 1) % (1 << 256)
    return np.array([(value >> (64 * i)) & MASK for i in range(4)], dtype=np.uint64)


def generator(key: np.ndarray, trial: int, stream: int) -> np.random.Generator:
    bg = np.random.Philox(key=np.asarray(key, dtype=np.uint64), counter=_counter_minus_one(stream, trial))
    return np.random.Generator(bg)


def uniforms(key, trial: int, stream: int, count: int) -> np.ndarray:
    return generator(key, trial, stream).random(count)


def normals(key, trial: int, stream: int, count: int) -> np.ndarray:
    """Normal j: the cosine (j even) or sine (j odd) output of Box–Muller on the pair j // 2."""
    u = uniforms(key, trial, stream, 2 * ((count + 1) // 2))
    out = []
    for j in range(count):
        m = j // 2
        r = math.sqrt(-2.0 * math.log1p(-u[2 * m]))
        th = 2.0 * math.pi * u[2 * m + 1]
        out.append(r * (math.cos(th) if j % 2 == 0 else math.sin(th)))
    return np.array(out)
