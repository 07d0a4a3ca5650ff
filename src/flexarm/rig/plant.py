"""The compiled plant of a :class:`RigParams`: arm data, sensor rows, drive and friction arrays."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..model import FlexibleArm
from ..model import _kernels as kn
from .presets import RigParams


class Plant(NamedTuple):
    arm: FlexibleArm
    ad: kn.ArmData
    c_sg: np.ndarray  # (n, N) strain-gauge reading (L/3)·w''(0) per mode coordinate
    c_tip: np.ndarray  # (n, N) w(L)/L per mode coordinate
    ktg: np.ndarray
    k_tau: np.ndarray
    i_max: np.ndarray
    fc: np.ndarray
    fs: np.ndarray  # stiction (breakaway) level, >= fc
    quantum: np.ndarray
    vs: float
    use_sg: bool
    # LuGre hub friction (``friction_model == "lugre"``; else False and zeros)
    lugre: bool = False
    sigma0: np.ndarray | None = None  # (n,) N m/rad, 0: no friction on the joint
    sigma1: np.ndarray | None = None  # (n,) N m s/rad
    stribeck_velocity: float = 0.01  # rad/s
    minv_diag: np.ndarray | None = None  # (n,) (M⁻¹)_jj at q = 0, 1/(kg m²)
    current_offset: np.ndarray | None = None  # (n,) A, the drive's current offset (None: 0)


def sensor_rows(arm: FlexibleArm) -> tuple[np.ndarray, np.ndarray]:
    """(c_sg, c_tip): the deflection readings as linear maps of q.

    The rig calibrates the root strain ε = (t/2) w''(0) to an angle by θ_t = (2/3)(L/t) ε,
    i.e. θ_t = (L/3) w''(0): exact for a static tip force (w(L) = F L³/3EI, w''(0) = F L/EI),
    not for a tip moment (w(L)/L = M L/2EI against (L/3) w''(0) = M L/3EI).
    """
    n, N = arm.n, arm.N
    c_sg = np.zeros((n, N))
    c_tip = np.zeros((n, N))
    for i, md in enumerate(arm.modes):
        if md.n_modes == 0:
            continue
        L = arm.params.links[i].length
        sl = arm.delta_slice(i)
        c_sg[i, sl] = L / 3.0 * md.shapes(np.array([0.0]), derivative=2)[:, 0]
        c_tip[i, sl] = md.tip_value / L
    return c_sg, c_tip


def build_plant(p: RigParams) -> Plant:
    """The compiled plant of ``p``.

    The arm uses the model's ``"first_order"`` inertia (its fast compiled form, 5x cheaper;
    second-order terms are (w/L)² ~ 1e-3 of M at the rig's deflections), except with a
    housing inertia: that is added to the constant part of M on the gradient of link 1's
    tip angle, which needs the ``"full"`` (generic) form.
    """
    arm = FlexibleArm(p.arm, inertia="full" if p.housing_inertia > 0.0 else "first_order")
    ad = arm.data
    if p.housing_inertia > 0.0:
        a = np.zeros(arm.N)
        a[0] = 1.0
        a[arm.delta_slice(0)] = arm.modes[0].tip_slope
        ad = ad._replace(m_rot=ad.m_rot + p.housing_inertia * np.outer(a, a))
    c_sg, c_tip = sensor_rows(arm)
    f = np.asarray
    lugre = p.friction_model == "lugre"
    if lugre:
        has = (f(p.coulomb, float) > 0) | (f(p.stiction, float) > 0)
        s0 = np.where(has, f(p.bristle_stiffness, float), 0.0)
        s1 = np.where(has, f(p.bristle_damping, float), 0.0)
        minv = np.diag(np.linalg.inv(kn.mass_matrix(np.zeros(arm.N), ad)))[: arm.n].copy()
    else:
        s0 = s1 = minv = np.zeros(arm.n)
    return Plant(
        arm,
        ad,
        c_sg,
        c_tip,
        f(p.torque_constant, float),
        f(p.torque_factor, float),
        f(p.current_limit, float),
        f(p.coulomb, float),
        np.maximum(f(p.stiction, float), f(p.coulomb, float)),
        f(p.encoder_quantum, float),
        float(p.stick_velocity),
        p.deflection_sensor == "strain",
        lugre,
        s0,
        s1,
        float(p.stribeck_velocity),
        minv,
        f(p.current_offset, float),
    )


def natural_frequencies(p: RigParams, joints: str = "locked") -> np.ndarray:
    """Undamped flexible-mode frequencies (Hz) of the plant (housing inertia included)."""
    import scipy.linalg

    pl = build_plant(p)
    N, n = pl.arm.N, pl.arm.n
    M = kn.mass_matrix(np.zeros(N), pl.ad)
    K = np.diag(pl.ad.K)
    if joints == "locked":
        w2 = scipy.linalg.eigh(K[n:, n:], M[n:, n:], eigvals_only=True)
    else:
        w2 = scipy.linalg.eigh(K, M, eigvals_only=True)[n:]
    return np.sqrt(np.clip(w2, 0.0, None)) / (2 * np.pi)
