"""Frozen, validated parameters of a planar flexible-link arm (SI units).

``LinkParams`` describes one Euler-Bernoulli link and the hub (motor) at its root joint;
``ArmParams`` chains links and adds the payload at the tip of the last link.
Derived quantities (mode shapes, tip loads, K2) live in :mod:`flexarm.model.modes` and
are computed from these objects, never stored beside them.  Use
:func:`dataclasses.replace` to change a field; the result is validated again.
"""

from __future__ import annotations

import dataclasses
import numbers
import warnings
from dataclasses import dataclass, field

import numpy as np

from .. import _validation as v
from ..errors import ParameterError

#: Gravitational accelerations above this (m/s²) draw a warning: about 10 g, far beyond any
#: planet's surface but Jupiter's (24.8 m/s²); usually a unit slip (cm/s² for m/s²).
GRAVITY_WARN = 100.0

#: Largest number of assumed modes per link.  The scaled shape evaluation stays exact
#: well beyond (checked to 10 modes), but mode 6 of a link is already at
#: hundreds of Hz for the paper's arm, where the fixed-step simulation would need
#: sub-millisecond steps; beyond it the model is not what the toolkit is validated for.
MAX_MODES = 6


@dataclass(frozen=True)
class LinkParams:
    """One flexible link and the hub at its root joint.

    Parameters
    ----------
    length : float
        Link length l_i (m).
    flexural_rigidity : float
        EI_i (N m^2).
    mass : float, optional
        Link mass (kg).  Give either ``mass`` or ``linear_density``.
    linear_density : float, optional
        rho_i (kg/m); ``mass = linear_density * length``.
    hub_mass : float
        m_hi (kg), hub mass at the root joint of this link (joint i).
    hub_inertia : float
        J_hi (kg m^2), hub inertia at joint i, rotating with this link's root frame.
    n_modes : int
        Number of assumed modes m_i (0 = rigid link), at most ``MAX_MODES``.
    damping_ratio : float
        Modal damping ratio zeta (dimensionless); D2 = diag(2 zeta m_link omega_ij).
    joint_damping : float
        Viscous joint friction d_i (N m s/rad), the diagonal of D1 (default 0).
    """

    length: float
    flexural_rigidity: float
    mass: float | None = None
    linear_density: float | None = None
    hub_mass: float = 0.0
    hub_inertia: float = 0.0
    n_modes: int = 2
    damping_ratio: float = 0.0
    joint_damping: float = 0.0
    name: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        who = f"LinkParams{f'[{self.name}]' if self.name else ''}"
        set_ = object.__setattr__
        set_(self, "length", v.positive(who, "length", self.length, "m"))
        set_(self, "flexural_rigidity", v.positive(who, "EI", self.flexural_rigidity, "N·m²"))
        if (self.mass is None) == (self.linear_density is None):
            if self.mass is not None and self.linear_density is not None:
                m = v.positive(who, "mass", self.mass, "kg")
                r = v.positive(who, "rho", self.linear_density, "kg/m")
                if abs(m - r * self.length) > 1e-12 * m:
                    raise ParameterError(
                        f"{who}: mass ({m} kg) and linear_density*length "
                        f"({r * self.length} kg) disagree; give only one"
                    )
            else:
                raise ParameterError(
                    f"{who}: give exactly one of mass (kg) or linear_density (kg/m)"
                )
        if self.mass is not None:
            m = v.positive(who, "mass", self.mass, "kg")
            set_(self, "mass", m)
            set_(self, "linear_density", m / self.length)
        else:
            r = v.positive(who, "rho", self.linear_density, "kg/m")
            set_(self, "linear_density", r)
            set_(self, "mass", r * self.length)
        set_(self, "hub_mass", v.nonnegative(who, "hub_mass", self.hub_mass, "kg"))
        set_(self, "hub_inertia", v.nonnegative(who, "hub_inertia", self.hub_inertia, "kg·m²"))
        set_(self, "n_modes", v.integer(who, "n_modes", self.n_modes, 0, MAX_MODES))
        set_(
            self,
            "damping_ratio",
            v.nonnegative(
                who,
                "damping_ratio",
                self.damping_ratio,
                "dimensionless",
                "negative damping injects energy",
            ),
        )
        set_(
            self,
            "joint_damping",
            v.nonnegative(
                who,
                "joint_damping",
                self.joint_damping,
                "N·m·s/rad",
                "negative damping injects energy",
            ),
        )

    @property
    def EI(self) -> float:
        """Flexural rigidity EI (N m^2)."""
        return self.flexural_rigidity

    @property
    def rho(self) -> float:
        """Linear density rho (kg/m)."""
        return float(self.linear_density)  # type: ignore[arg-type]


@dataclass(frozen=True)
class ArmParams:
    """A planar serial chain of flexible links.

    Parameters
    ----------
    links : sequence of LinkParams
        Link 1 (at the base) first; at least one.
    payload_mass : float
        m_p (kg), point mass at the tip of the last link.
    payload_inertia : float
        J_p (kg m^2), rotating with the tip frame of the last link (slope included).
    gravity : float
        Gravitational acceleration g >= 0 (m/s^2) along -y of the base frame; 0 (default)
        is the paper's horizontal arm.  Negative values are refused (rotate the base angle
        instead); values above ``GRAVITY_WARN`` (100 m/s²) draw a warning.
    """

    links: tuple[LinkParams, ...]
    payload_mass: float = 0.0
    payload_inertia: float = 0.0
    gravity: float = 0.0

    def __post_init__(self) -> None:
        links = self.links
        if isinstance(links, LinkParams):
            links = (links,)
        if isinstance(links, str) or not hasattr(links, "__iter__"):
            raise TypeError("ArmParams.links must be a sequence of LinkParams")
        links = tuple(links)
        if len(links) < 1:
            raise ParameterError("ArmParams.n_links must be an integer >= 1, got 0")
        for i, link in enumerate(links):
            if not isinstance(link, LinkParams):
                raise TypeError(
                    f"ArmParams.links[{i}] must be a LinkParams, got {type(link).__name__}"
                )
        object.__setattr__(self, "links", links)
        object.__setattr__(
            self,
            "payload_mass",
            v.nonnegative("ArmParams", "payload_mass", self.payload_mass, "kg"),
        )
        object.__setattr__(
            self,
            "payload_inertia",
            v.nonnegative("ArmParams", "payload_inertia", self.payload_inertia, "kg·m²"),
        )
        g = v.nonnegative(
            "ArmParams",
            "gravity",
            self.gravity,
            "m/s²",
            "g is the magnitude of gravity along -y of the base frame; rotate the base "
            "angle to point it elsewhere",
        )
        if g > GRAVITY_WARN:
            warnings.warn(
                f"ArmParams.gravity = {g:g} m/s² is {g / 9.80665:.3g} g; the static deflection "
                "under it is far outside the small-deflection model (is the unit m/s²?)",
                UserWarning,
                stacklevel=3,
            )
        object.__setattr__(self, "gravity", g)

    @classmethod
    def uniform(
        cls,
        n_links: int,
        *,
        length: float | list[float],
        flexural_rigidity: float | list[float],
        mass: float | list[float] | None = None,
        linear_density: float | list[float] | None = None,
        hub_mass: float | list[float] = 0.0,
        hub_inertia: float | list[float] = 0.0,
        n_modes: int | list[int] = 2,
        damping_ratio: float | list[float] = 0.0,
        joint_damping: float | list[float] = 0.0,
        payload_mass: float = 0.0,
        payload_inertia: float = 0.0,
        gravity: float = 0.0,
    ) -> ArmParams:
        """Build an arm from per-link values, each a scalar (same for all links) or a list.

        Example: ``ArmParams.uniform(3, length=0.5, mass=0.5, flexural_rigidity=10.0)``.
        """
        n = v.integer("ArmParams", "n_links", n_links, 1)

        def per_link(name, value):
            if (
                value is None
                or isinstance(value, numbers.Number)
                or (isinstance(value, np.ndarray) and value.ndim == 0)
            ):
                return [value] * n  # scalars (and bad scalars) are checked by LinkParams
            if isinstance(value, str | bytes):
                raise TypeError(
                    f"ArmParams.{name}: expected a number or a list of {n} numbers "
                    f"(one per link), got str {value!r}"
                )
            try:
                value = list(value)
            except TypeError:
                raise TypeError(
                    f"ArmParams.{name}: expected a number or a list of {n} numbers "
                    f"(one per link), got {type(value).__name__}"
                ) from None
            if len(value) != n:
                raise ParameterError(
                    f"ArmParams.{name}: expected {n} entries (one per link), got {len(value)}"
                )
            return value

        cols = {
            "length": per_link("length", length),
            "flexural_rigidity": per_link("flexural_rigidity", flexural_rigidity),
            "mass": per_link("mass", mass),
            "linear_density": per_link("linear_density", linear_density),
            "hub_mass": per_link("hub_mass", hub_mass),
            "hub_inertia": per_link("hub_inertia", hub_inertia),
            "n_modes": per_link("n_modes", n_modes),
            "damping_ratio": per_link("damping_ratio", damping_ratio),
            "joint_damping": per_link("joint_damping", joint_damping),
        }
        links = tuple(
            LinkParams(name=str(i + 1), **{k: col[i] for k, col in cols.items()}) for i in range(n)
        )
        return cls(
            links, payload_mass=payload_mass, payload_inertia=payload_inertia, gravity=gravity
        )

    @property
    def n_links(self) -> int:
        """Number of links n."""
        return len(self.links)

    @property
    def n_modes(self) -> tuple[int, ...]:
        """Modes per link (m_1, ..., m_n)."""
        return tuple(link.n_modes for link in self.links)

    def with_modes(self, n_modes: int) -> ArmParams:
        """The same arm with ``n_modes`` assumed modes on every link."""
        return dataclasses.replace(
            self, links=tuple(dataclasses.replace(lk, n_modes=n_modes) for lk in self.links)
        )

    def with_damping_ratio(self, zeta: float) -> ArmParams:
        """The same arm with modal damping ratio ``zeta`` on every link."""
        return dataclasses.replace(
            self, links=tuple(dataclasses.replace(lk, damping_ratio=zeta) for lk in self.links)
        )
