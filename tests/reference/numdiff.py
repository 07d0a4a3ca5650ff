"""High-order central differences (a reference for derivatives, independent of the model).

``central6(f, h)`` approximates f'(0) by the 6th-order stencil
(−f(−3h) + 9f(−2h) − 45f(−h) + 45f(h) − 9f(2h) + f(3h)) / (60h); truncation error
h⁶ f⁽⁷⁾/140, round-off about 1.8·eps·|f|/h.  It is exact for polynomials of degree ≤ 6, and
``f`` may return arrays.
"""

from __future__ import annotations

import numpy as np

_C6 = ((1, 45.0), (2, -9.0), (3, 1.0))


def central6(f, h: float):
    acc = 0.0
    for k, c in _C6:
        acc = acc + c * (np.asarray(f(k * h)) - np.asarray(f(-k * h)))
    return acc / (60.0 * h)


def central6_with_error(f, h: float):
    """(f'(0) at step h, estimated truncation error |D(h) − D(h/2)|)."""
    d1 = central6(f, h)
    d2 = central6(f, h / 2.0)
    return d2, np.abs(d1 - d2)
