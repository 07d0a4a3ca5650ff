"""The Saltelli sample design of a sweep's ``[sensitivity]`` table (see
:mod:`flexarm.sweep.sensitivity` for the method and the analysis).

This module sits below :mod:`flexarm.sweep.spec` (which calls it to parse the table and to
draw the samples) and imports nothing of the sweep package, so the spec and the analysis
import it one way.
"""

from __future__ import annotations

import functools
import math
import zlib
from typing import TYPE_CHECKING

import numpy as np

from .._validation import unknown_key_message
from ..errors import ParameterError

if TYPE_CHECKING:  # pragma: no cover - annotations only
    from .spec import Distribution, SweepSpec

METHODS = ("sobol",)
TABLE_KEYS = {"method": "", "samples": 0}


def _per_link(dist) -> bool:
    """Whether a drawn key has one distribution per link (a ``spec.PerLink``)."""
    return hasattr(dist, "dists")


def _err(where: str, msg: str) -> ParameterError:
    return ParameterError(f"sweep {where}: [sensitivity] {msg}")


def _n_dims(raw_random: dict) -> int:
    return sum(len(v) if isinstance(v, list) else 1 for v in raw_random.values())


def parse_table(data: dict, where: str) -> tuple[str, int, int]:
    """The validated [sensitivity] table: (method, N base samples, the design's sample
    count N * (d + 2))."""
    table = data["sensitivity"]
    if not isinstance(table, dict):
        raise ParameterError(f"sweep {where}: [sensitivity] must be a table, got {table!r}")
    for k in table:
        if k not in TABLE_KEYS:
            raise _err(where, unknown_key_message(k, TABLE_KEYS, "[sensitivity]"))
    method = table.get("method", "sobol")
    if method not in METHODS:
        raise _err(
            where, f"unknown method {method!r}; the methods are: {', '.join(map(repr, METHODS))}"
        )
    n = table.get("samples")
    if isinstance(n, bool) or not isinstance(n, int) or n < 2 or n & (n - 1):
        raise _err(
            where,
            f"samples (N, the number of base samples) must be a power of two >= 2 (the "
            f"balance of Sobol' points and scipy.stats.sobol_indices need one), got {n!r}",
        )
    raw_random = data.get("random", {})
    if not isinstance(raw_random, dict) or not raw_random:
        raise _err(
            where,
            "needs drawn parameters: add a [random] table (the indices say how much of a "
            "metric's variance each drawn key explains)",
        )
    if data.get("grid"):
        raise _err(
            where,
            f"cannot be combined with a [grid] ({', '.join(data['grid'])}): the indices are "
            "over the drawn keys of one scenario; fix the gridded keys in [set] (one sweep "
            "per grid point) or draw them in [random]",
        )
    d = _n_dims(raw_random)
    design = n * (d + 2)
    given = data.get("samples")
    if given is not None and given != design:
        raise _err(
            where,
            f"samples = {n} base samples over d = {d} drawn parameter(s) make a Saltelli "
            f"design of N * (d + 2) = {design} samples, but the file's top-level "
            f"samples = {given!r}; leave the top-level samples out",
        )
    return method, n, design


def parameters(spec: SweepSpec) -> list[tuple[str, int | None, Distribution]]:
    """The design's parameters: (key, link index or None, distribution), in column order."""
    out = []
    for key, dist in spec.random.items():
        if _per_link(dist):
            out += [(key, j, d) for j, d in enumerate(dist.dists)]
        else:
            out.append((key, None, dist))
    return out


def parameter_name(key: str, j: int | None) -> str:
    return key if j is None else f"{key}[{j + 1}]"


def check_spec(spec: SweepSpec, where: str) -> None:
    for key, j, dist in parameters(spec):
        if dist.kind == "choice":
            raise _err(
                where,
                f"random {parameter_name(key, j)} is a discrete choice {list(dist.params)!r}: "
                "Sobol indices need continuous distributions (uniform, normal, lognormal, "
                "loguniform); fix it in [set] or give it a continuous distribution",
            )


def _ppf(dist: Distribution, u: np.ndarray) -> np.ndarray:
    """The inverse CDF of ``dist`` at ``u`` in (0, 1)."""
    from scipy.special import ndtri

    a, b = dist.params
    if dist.kind == "uniform":
        return a + u * (b - a)
    if dist.kind == "normal":
        return a + b * ndtri(u)
    if dist.kind == "lognormal":
        return np.exp(a + b * ndtri(u))
    if dist.kind == "loguniform":
        return np.exp(math.log(a) + u * (math.log(b) - math.log(a)))
    raise ValueError(f"no inverse CDF for {dist.kind}")  # pragma: no cover - refused on parse


def unit_design(seed: int, n: int, d: int) -> np.ndarray:
    """(N * (d + 2), d) points in (0, 1): the rows of A, B, AB_1 .. AB_d."""
    from scipy.stats import qmc

    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(zlib.crc32(b"sobol"),)))
    u = qmc.Sobol(d=2 * d, scramble=True, rng=rng).random_base2(int(math.log2(n)))
    a, b = u[:, :d], u[:, d:]
    blocks = [a, b]
    for k in range(d):
        ab = a.copy()
        ab[:, k] = b[:, k]
        blocks.append(ab)
    return np.concatenate(blocks)


@functools.lru_cache(maxsize=8)
def _design(seed: int, n: int, params: tuple) -> np.ndarray:
    u = unit_design(seed, n, len(params))
    return np.column_stack([_ppf(dist, u[:, c]) for c, (_, _, dist) in enumerate(params)])


def design_value(spec: SweepSpec, key: str, s: int):
    """The value of drawn key ``key`` in sample ``s`` of the design (a list for a per-link
    key with one distribution per link)."""
    params = tuple(parameters(spec))
    x = _design(spec.seed, spec.sensitivity.base_samples, params)
    cols = [c for c, (k, _, _) in enumerate(params) if k == key]
    if _per_link(spec.random[key]):
        return [float(x[s, c]) for c in cols]
    return float(x[s, cols[0]])
