"""Validated parameter presets, each value with its source."""

from __future__ import annotations

from .params import ArmParams, LinkParams


def paper_arm(n_modes: int = 2, damping_ratio: float = 0.0, gravity: float = 0.0) -> ArmParams:
    """The paper's 2-link arm (Xu et al. §6, docs/model.md §2–4 table).

    l = 0.5 m and link mass 0.5 kg (so ρ = 1 kg/m) and EI = 10 N m² for both links
    (paper §6); J_h1 = J_h2 = 0.1 kg m², m_h2 = 1 kg, m_p = 0.1 kg, J_p = 0.0005 kg m²
    (the example of ref. [24]); D1 = 0 and D2 = diag(2 ζ m_link ω) (assumption).
    """
    link = dict(
        length=0.5, mass=0.5, flexural_rigidity=10.0, n_modes=n_modes, damping_ratio=damping_ratio
    )
    return ArmParams(
        links=(
            LinkParams(hub_mass=0.0, hub_inertia=0.1, name="1", **link),
            LinkParams(hub_mass=1.0, hub_inertia=0.1, name="2", **link),
        ),
        payload_mass=0.1,
        payload_inertia=0.0005,
        gravity=gravity,
    )


def deluca_siciliano_arm(
    n_modes: int = 2, damping_ratio: float = 0.0, gravity: float = 0.0
) -> ArmParams:
    """The two-link example of De Luca & Siciliano (1991), ref. [24] of the paper.

    ρ = 0.2 kg/m, EI = 1 N m², l = 0.5 m, J_h1 = J_h2 = 0.1 kg m², m_h2 = 1 kg,
    m_p = 0.1 kg, J_p = 0.0005 kg m².
    """
    link = dict(
        length=0.5,
        linear_density=0.2,
        flexural_rigidity=1.0,
        n_modes=n_modes,
        damping_ratio=damping_ratio,
    )
    return ArmParams(
        links=(
            LinkParams(hub_mass=0.0, hub_inertia=0.1, name="1", **link),
            LinkParams(hub_mass=1.0, hub_inertia=0.1, name="2", **link),
        ),
        payload_mass=0.1,
        payload_inertia=0.0005,
        gravity=gravity,
    )
