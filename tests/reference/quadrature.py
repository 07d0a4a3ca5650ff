"""Composite Gauss-Legendre quadrature on [0, l] (independent of the model's 240-node rule)."""

from __future__ import annotations

from itertools import pairwise

import numpy as np


def composite_gauss(
    length: float, panels: int = 16, nodes: int = 16
) -> tuple[np.ndarray, np.ndarray]:
    """Nodes and weights: ``panels`` equal panels with ``nodes`` Gauss points each."""
    xg, wg = np.polynomial.legendre.leggauss(nodes)
    edges = np.linspace(0.0, length, panels + 1)
    x = np.concatenate([(a + b) / 2 + (b - a) / 2 * xg for a, b in pairwise(edges)])
    w = np.concatenate([(b - a) / 2 * wg for a, b in pairwise(edges)])
    return x, w
