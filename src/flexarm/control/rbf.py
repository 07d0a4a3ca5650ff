"""Gaussian radial-basis-function network ϑ(z) of the composite-learning controller (eq. 20)."""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from numba import njit

from .. import _validation as v
from ..errors import DimensionError, ParameterError

NN_INPUTS = ("y_ydot", "e1_e2")


@njit(cache=True, nogil=True)
def rbf_eval(z, scale, centers, inv_b2):
    """ϑ_j = exp(−‖scale⊙z − c_j‖² / b²), shape (P,)."""
    P, din = centers.shape
    out = np.empty(P)
    for j in range(P):
        s = 0.0
        for k in range(din):
            dz = scale[k] * z[k] - centers[j, k]
            s += dz * dz
        out[j] = np.exp(-s * inv_b2)
    return out


def grid_centers(dim: int, levels=(-1.0, 0.0, 1.0)) -> np.ndarray:
    """All ``len(levels)**dim`` grid points; 3⁴ = 81 is the paper's network size."""
    return np.array(list(itertools.product(levels, repeat=dim)), dtype=float)


def grid_levels(centers) -> np.ndarray | None:
    """The levels (din, L) when ``centers`` (P, din) is exactly the grid of L levels per
    component in :func:`grid_centers`' order (the last component varying fastest; the
    levels of each component ascending); None for any other set of centres.

    The compiled law evaluates ϑ on such a grid as a product of per-component factors
    (din·L exponentials instead of P); other centres are evaluated directly.
    """
    c = np.asarray(centers, dtype=float)
    if c.ndim != 2 or c.shape[0] < 1 or c.shape[1] < 1:
        return None
    P, din = c.shape
    lv = [np.unique(c[:, k]) for k in range(din)]
    L = lv[0].size
    if any(x.size != L for x in lv) or L**din != P:
        return None
    levels = np.array(lv)
    if not np.array_equal(c, np.array(list(itertools.product(*levels)), dtype=float)):
        return None
    return levels


@dataclass(frozen=True)
class RBFNetwork:
    """Input map, scaling, centres and width of the RBF regressor.

    Parameters
    ----------
    n : int
        Number of outputs (links); the input has 2n components.
    input : {"y_ydot", "e1_e2"}
        ``y_ydot``: z = [y, ẏ] (spec default); ``e1_e2``: z = [e1, e2].
    scale : sequence of float, optional
        Multiplies z component-wise before the distance; default [1.., 1/(2π)..] (spec).
    centers : array (P, 2n) or "grid3"
        Centres c_j in scaled units; "grid3" is {−1, 0, 1}^(2n).
    width : float
        b (scaled units), > 0.
    """

    n: int = 2
    input: str = "y_ydot"
    scale: tuple[float, ...] | None = None
    centers: object = "grid3"
    width: float = 1.0

    def __post_init__(self) -> None:
        n = v.integer("RBFNetwork", "n", self.n, 1)
        v.choice("RBFNetwork", "input", self.input, NN_INPUTS)
        din = 2 * n
        if self.scale is None:
            scale = np.concatenate([np.ones(n), np.full(n, 1.0 / (2.0 * np.pi))])
        else:
            scale = v.vector("RBFNetwork", "scale", self.scale, din, "1/unit of z")
        object.__setattr__(self, "scale", tuple(scale.tolist()))
        if isinstance(self.centers, str):
            if self.centers != "grid3":
                raise ParameterError(
                    f"unknown RBFNetwork.centers {self.centers!r}; valid: grid3 or an array"
                )
            c = grid_centers(din)
        else:
            c = v.float_array("RBFNetwork", "centers", self.centers, "scaled units", "an array")
            if c.ndim != 2 or c.shape[0] < 1:
                raise DimensionError(
                    f"RBFNetwork.centers must be an array (P, {din}) with P >= 1, got {c.shape}"
                )
            if c.shape[1] != din:
                raise DimensionError(
                    f"RBFNetwork: centers have dimension {c.shape[1]}, input has {din}"
                )
            if not np.all(np.isfinite(c)):
                raise ParameterError("RBFNetwork.centers must be finite")
        object.__setattr__(self, "centers", c)
        object.__setattr__(
            self, "width", v.positive("RBFNetwork", "width", self.width, "scaled units")
        )

    @property
    def size(self) -> int:
        """P, the number of basis functions."""
        return int(self.centers.shape[0])

    def __call__(self, z) -> np.ndarray:
        z = v.vector("RBFNetwork", "z", z, 2 * self.n)
        return rbf_eval(z, np.array(self.scale), self.centers, 1.0 / self.width**2)

    def __hash__(self) -> int:  # centers is an array
        return hash((self.n, self.input, self.scale, self.width, self.centers.tobytes()))

    def __eq__(self, other) -> bool:
        return (
            isinstance(other, RBFNetwork)
            and (self.n, self.input, self.scale, self.width)
            == (other.n, other.input, other.scale, other.width)
            and np.array_equal(self.centers, other.centers)
        )
