"""General (non-degenerate) test arms and random states (docs/verification.md).

Per-link values differ from link to link (index mix-ups then change results), none is 0 or 1,
hubs and payload are non-zero.  Link 1 is the guide's L = 0.7 m, ρ = 0.42 kg/m,
EI = 3.1 N·m²; link 2 has L = 0.45 m.
"""

from __future__ import annotations

from functools import cache, lru_cache

import numpy as np

import flexarm

LENGTH = (0.7, 0.45, 0.38)  # m
RHO = (0.42, 0.36, 0.27)  # kg/m
EI = (3.1, 2.3, 1.3)  # N·m²
HUB_MASS = (0.29, 0.23, 0.17)  # kg (hub 1 sits at the fixed base)
HUB_INERTIA = (0.037, 0.011, 0.0063)  # kg·m²
DAMPING_RATIO = (0.037, 0.021, 0.052)  # dimensionless
JOINT_DAMPING = (0.013, 0.0081, 0.0047)  # N·m·s/rad
PAYLOAD_MASS = 0.083  # kg
PAYLOAD_INERTIA = 0.0021  # kg·m²
GRAVITY = 9.81  # m/s²


def general_params(n: int, m, *, gravity: float = 0.0, damped: bool = False, **over):
    """ArmParams of the general n-link arm with m modes per link (an int or a list)."""
    kw = dict(
        length=list(LENGTH[:n]),
        linear_density=list(RHO[:n]),
        flexural_rigidity=list(EI[:n]),
        hub_mass=list(HUB_MASS[:n]),
        hub_inertia=list(HUB_INERTIA[:n]),
        n_modes=m,
        damping_ratio=list(DAMPING_RATIO[:n]) if damped else 0.0,
        joint_damping=list(JOINT_DAMPING[:n]) if damped else 0.0,
        payload_mass=PAYLOAD_MASS,
        payload_inertia=PAYLOAD_INERTIA,
        gravity=gravity,
    )
    kw.update(over)
    return flexarm.ArmParams.uniform(n, **kw)


@cache
def general_arm(
    n: int, m: int, inertia: str = "first_order", gravity: float = 0.0, damped: bool = False
) -> flexarm.FlexibleArm:
    """A cached FlexibleArm of :func:`general_params` (FlexibleArm is immutable in use)."""
    return flexarm.FlexibleArm(
        general_params(n, m, gravity=gravity, damped=damped), inertia=inertia
    )


@lru_cache(maxsize=128)
def _deflection_grid(arm, n_points: int = 41):
    """Per link: mode shapes and slopes on a grid, shapes (m, n_points)."""
    out = []
    for md, lk in zip(arm.modes, arm.params.links, strict=True):
        x = np.linspace(0.0, lk.length, n_points)
        out.append((md.shapes(x), md.shapes(x, 1)))
    return out


def random_state(
    arm, rng, *, max_deflection: float = 0.1, max_slope: float | None = 0.2, theta_rate: float = 2.0
):
    """(q, q̇): θ ~ U(−π, π); each link's δ scaled to a small deflection.

    δ_i = s u / peak, u ~ U(−1, 1)^m, s ~ U(0, 1), with ``peak`` chosen so that
    max_x |w_i(x)| ≤ max_deflection · l_i (the guide's 10 %) and, unless ``max_slope`` is
    None, max_x |w_i'(x)| ≤ max_slope (rad).  The slope bound (default 0.2 rad, about 1.5 times
    the slope of a first-mode shape with a 10 % tip deflection) keeps higher-mode mixtures in
    the small-deflection range of the first-order model.  Rates: θ̇ ~ U(−2, 2) rad/s; δ̇_i
    drawn the same way with both bounds multiplied by ω_i1 (the link's first clamped-mass
    frequency, rad/s).
    """
    grids = _deflection_grid(arm)
    q = np.zeros(arm.N)
    qd = np.zeros(arm.N)
    q[: arm.n] = rng.uniform(-np.pi, np.pi, arm.n)
    qd[: arm.n] = rng.uniform(-theta_rate, theta_rate, arm.n)
    for i, (md, lk, (shape, slope)) in enumerate(
        zip(arm.modes, arm.params.links, grids, strict=True)
    ):
        if md.n_modes == 0:
            continue
        sl = arm.delta_slice(i)
        for target, scale in ((q, 1.0), (qd, md.omega[0])):
            u = rng.uniform(-1.0, 1.0, md.n_modes)
            factor = max_deflection * lk.length / np.abs(u @ shape).max()
            if max_slope is not None:
                factor = min(factor, max_slope / np.abs(u @ slope).max())
            target[sl] = rng.uniform(0.0, 1.0) * scale * factor * u
    return q, qd


def assert_not_degenerate(params) -> None:
    """Reject parameter sets with all-zero or all-one physical values (docs/verification.md L7.31)."""
    vals = [params.payload_mass, params.payload_inertia]
    for lk in params.links:
        vals += [lk.length, lk.rho, lk.EI, lk.hub_inertia]
    vals = np.array(vals)
    assert not np.all(vals == 0.0), "degenerate test parameters: all zero"
    assert not np.all(vals == 1.0), "degenerate test parameters: all one"
    assert np.count_nonzero(vals == 1.0) <= 1, f"too many unit parameters: {vals}"


def coordinate_steps(arm, scale: float = 1e-2) -> np.ndarray:
    """Finite-difference steps per coordinate: ``scale`` rad for joints; for δ_ij,
    scale / max(|φ_ij'(l_i)|, 1/l_i), so that the step moves the tip slope by at most
    ``scale`` rad and the tip by at most ``scale`` l_i."""
    h = np.full(arm.N, scale)
    for i, md in enumerate(arm.modes):
        lk = arm.params.links[i]
        h[arm.delta_slice(i)] = scale / np.maximum(np.abs(md.tip_slope), 1.0 / lk.length)
    return h


def path_rate(arm, qd, *, gravity: bool = False) -> float:
    """Rate (1/s) at which the trigonometric arguments of M (and of U_g if ``gravity``) change
    along q + t q̇: M depends on θ_2..θ_n and on the tip slopes φ_i'(l_i)ᵀδ_i of the links
    i < n through sines and cosines, and polynomially (degree ≤ 2) on δ; U_g also on θ_1.
    Floored at 1e-3 1/s."""
    r = float(np.abs(qd[(0 if gravity else 1) : arm.n]).sum())
    for i, md in enumerate(arm.modes[:-1]):
        r += abs(float(md.tip_slope @ qd[arm.delta_slice(i)]))
    return max(r, 1e-3)


def coordinate_lengths(arm) -> np.ndarray:
    """A length per coordinate: 1 (rad) for joints, l_i (m) for link i's modes."""
    out = np.ones(arm.N)
    for i, lk in enumerate(arm.params.links):
        out[arm.delta_slice(i)] = lk.length
    return out
