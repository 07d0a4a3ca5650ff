"""Shared test configuration.

- puts ``tests/`` on ``sys.path`` so that tests import ``tolerances`` and the helper package
  ``reference`` (``tests/reference``: independent sympy and finite-element models);
- ``rng``: a numpy Generator seeded from a fixed root and the test's node id (deterministic,
  independent of test order and selection);
- ``figures``: records measured figures of merit (worst residuals, errors...); they are
  printed in the terminal summary and, when ``FLEXARM_FIGURES_JSON`` names a file, written
  there as JSON (``tests/model/report_figures.py`` uses that).
"""

from __future__ import annotations

import json
import math
import os
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest

TESTS = Path(__file__).resolve().parent
if str(TESTS) not in sys.path:
    sys.path.insert(0, str(TESTS))

ROOT_SEED = 20240613

_FIGURES: dict[str, dict] = {}


@pytest.fixture
def rng(request) -> np.random.Generator:
    return np.random.default_rng([ROOT_SEED, zlib.crc32(request.node.nodeid.encode())])


class FigureRecorder:
    """``figures.record(name, value)`` keeps the last value; ``figures.worst(name, value)``
    keeps the largest (for residuals over parametrised cases)."""

    def record(self, name: str, value, unit: str = "") -> None:
        _FIGURES[name] = {"value": _plain(value), "unit": unit}

    def worst(self, name: str, value: float, unit: str = "", where: str = "") -> None:
        value = float(value)
        old = _FIGURES.get(name)
        if old is None or not (old["value"] >= value):
            _FIGURES[name] = {"value": value, "unit": unit, "where": where}


def _plain(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value


@pytest.fixture(scope="session")
def figures() -> FigureRecorder:
    return FigureRecorder()


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.6g}" if math.isfinite(v) else str(v)
    if isinstance(v, list):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v)


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    if not _FIGURES:
        return
    terminalreporter.section("measured figures")
    for name in sorted(_FIGURES):
        f = _FIGURES[name]
        extra = f" ({f['where']})" if f.get("where") else ""
        unit = f" {f['unit']}" if f.get("unit") else ""
        terminalreporter.write_line(f"{name}: {_fmt(f['value'])}{unit}{extra}")
    path = os.environ.get("FLEXARM_FIGURES_JSON")
    if path:
        Path(path).write_text(json.dumps(_FIGURES, indent=2, sort_keys=True))


@pytest.fixture(scope="module")
def rigid2():
    """A rigid 2-link arm (general, non-unit parameters): the plant is exactly Lagrangian
    rigid-body dynamics, so controller tests can use it as a known plant."""
    import flexarm
    from flexarm import ArmParams, LinkParams

    links = (
        LinkParams(
            length=0.7, flexural_rigidity=3.1, linear_density=0.42, hub_inertia=0.013, n_modes=0
        ),
        LinkParams(
            length=0.45,
            flexural_rigidity=3.1,
            linear_density=0.42,
            hub_mass=0.31,
            hub_inertia=0.007,
            n_modes=0,
        ),
    )
    return flexarm.FlexibleArm(ArmParams(links, payload_mass=0.23, payload_inertia=0.002))
