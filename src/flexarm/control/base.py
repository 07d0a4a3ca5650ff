"""The controller interface: explicit state and a pure update at each sample.

A controller is any object with

- ``sample_period`` (s): it is updated at t_k = k·Ts and its torque held (zero-order hold);
- ``init_state(t0, q, qdot, ref) -> state``;
- ``update(t, state, q, qdot, ref) -> (u, new_state, diagnostics)``, where ``ref`` is
  the reference sample ``(y_r, ẏ_r, ÿ_r)``, ``u`` the joint torques (N m, shape (n,)) and
  ``diagnostics`` a dict of arrays.  ``update`` must not mutate its inputs.

Subclass :class:`Controller` (or just duck-type it) to plug a controller of your own
into :func:`flexarm.simulate`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import Any

import numpy as np


class Controller(ABC):
    """Base class of discrete-time controllers (see the module docstring)."""

    sample_period: float
    name: str = ""  # shown in messages and metadata; the class name when empty

    @abstractmethod
    def init_state(self, t0: float, q: np.ndarray, qdot: np.ndarray, ref) -> Any:
        """The state at the first sample t0."""

    @abstractmethod
    def update(
        self, t: float, state: Any, q: np.ndarray, qdot: np.ndarray, ref
    ) -> tuple[np.ndarray, Any, Mapping[str, np.ndarray]]:
        """Torque held over [t, t + Ts), the state at t + Ts, and diagnostics."""
