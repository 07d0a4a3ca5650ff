"""Internal-dynamics stabilisation ``u_in = k_δ δ + k_δ̇ δ̇`` (paper eq. 13)."""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from .. import _validation as v
from ..model import FlexibleArm

#: The paper's printed gains (§6) for 2 links with 2 modes each.  Note k_δ̇ = 2√k_δ:
#: pole placement for a bare double integrator δ̈ = u_in, not for the arm.
PRINTED_K_DELTA = ((0.1, 0.1, 0.0, 0.0), (0.0, 0.0, 10.0, 10.0))
PRINTED_K_DELTA_DOT = ((0.6325, 0.6325, 0.0, 0.0), (0.0, 0.0, 6.3246, 6.3246))


@dataclass(frozen=True)
class InternalGains:
    """Gains of eq. (13): k_delta and k_delta_dot, each (n, N−n) (N m per m, N m s per m)."""

    k_delta: np.ndarray
    k_delta_dot: np.ndarray
    source: str = "given"

    def __post_init__(self) -> None:
        kd = v.float_array("InternalGains", "k_delta", self.k_delta, "N·m per m", "a matrix")
        kdd = v.float_array(
            "InternalGains", "k_delta_dot", self.k_delta_dot, "N·m·s per m", "a matrix"
        )
        if kd.ndim != 2 or kd.shape != kdd.shape:
            raise v.DimensionError(
                f"InternalGains: k_delta {kd.shape} and k_delta_dot {kdd.shape} must be equal 2-D shapes"
            )
        for name, k in (("k_delta", kd), ("k_delta_dot", kdd)):
            if not np.all(np.isfinite(k)):
                raise v.ParameterError(f"InternalGains.{name} must be finite, got {k}")
        object.__setattr__(self, "k_delta", kd)
        object.__setattr__(self, "k_delta_dot", kdd)

    def check(self, arm: FlexibleArm) -> None:
        shape = (arm.n, arm.N - arm.n)
        if self.k_delta.shape != shape:
            raise v.DimensionError(
                f"InternalGains: gains must have shape {shape} for this arm, got {self.k_delta.shape}"
            )

    @classmethod
    def zero(cls, arm: FlexibleArm) -> InternalGains:
        z = np.zeros((arm.n, arm.N - arm.n))
        return cls(z, z.copy(), "none")

    @classmethod
    def printed(cls) -> InternalGains:
        """The paper's §6 gains (2 links, 2 modes per link)."""
        return cls(np.array(PRINTED_K_DELTA), np.array(PRINTED_K_DELTA_DOT), "printed (paper §6)")


#: A sampled controller needs a sampling frequency of at least this multiple of the
#: fastest flexible mode it feeds back on (Nyquist: 2).
SAMPLING_MARGIN = 2.0


def check_sampling(arm: FlexibleArm, sample_period: float, who: str) -> None:
    """Warn when 1/Ts is below twice the fastest free flexible mode of ``arm``.

    The built-in laws feed back θ, θ̇ and (through y = θ + Cδ and u_in) the modal
    coordinates, and every free-joint flexible mode moves the joints, so every retained
    mode is in the loop.  Below the Nyquist rate the sampled loop cannot see the mode (it
    aliases onto a slower one) and cannot damp it.
    """
    if arm.N == arm.n:
        return
    f = arm.natural_frequencies(joints="free")
    f_max = float(f.max())
    fs = 1.0 / sample_period
    if fs < SAMPLING_MARGIN * f_max:
        warnings.warn(
            f"{who}: sampling frequency {fs:.4g} Hz (Ts = {sample_period:g} s) is below "
            f"{SAMPLING_MARGIN:g}x the fastest flexible mode in the loop ({f_max:.4g} Hz, "
            f"free joints; Nyquist frequency {fs / 2:.4g} Hz): the sampled controller cannot "
            f"resolve it; use Ts <= {1.0 / (SAMPLING_MARGIN * f_max):.3g} s or fewer modes",
            UserWarning,
            stacklevel=4,
        )


def internal_model(arm: FlexibleArm, theta=None):
    """Linearised internal dynamics of eq. (11) at q = (θ, 0) with u = u_in:
    ``ψ̇ = A_ψ ψ + B_ψ u_in``, ψ = [δ, δ̇], A_ψ = [[0, I], [−H22 K2, −H22 D2]], B_ψ = [0; H21].
    """
    n, N = arm.n, arm.N
    theta = np.zeros(n) if theta is None else np.asarray(theta, dtype=float)
    M = arm.mass_matrix(np.concatenate([theta, np.zeros(N - n)]))
    H = np.linalg.inv(M)
    nd = N - n
    K2 = arm.stiffness_matrix()[n:, n:]
    D2 = arm.damping_matrix()[n:, n:]
    A = np.block([[np.zeros((nd, nd)), np.eye(nd)], [-H[n:, n:] @ K2, -H[n:, n:] @ D2]])
    B = np.vstack([np.zeros((nd, n)), H[n:, :n]])
    return A, B


def place_internal_poles(
    arm: FlexibleArm, poles=None, damping_ratio: float = 0.5, theta=None
) -> InternalGains:
    """Real pole assignment on the linearised internal dynamics (eq. 11, u_ex = 0).

    ``poles``: 2(N−n) desired closed-loop poles (1/s).  By default every open-loop pair
    ±jω of A_ψ is moved to ω(−ζ ± j√(1−ζ²)) with ζ = ``damping_ratio``, i.e. the
    frequencies are kept and damping is added.  Uses ``scipy.signal.place_poles``;
    u_in = K ψ with K = −(place_poles gain), split into k_δ and k_δ̇.
    """
    from scipy.signal import place_poles

    A, B = internal_model(arm, theta)
    nd = arm.N - arm.n
    if poles is None:
        z = v.positive("place_internal_poles", "damping_ratio", damping_ratio, "dimensionless")
        if z >= 1.0:
            raise v.ParameterError(f"place_internal_poles.damping_ratio must be < 1, got {z}")
        ol = np.linalg.eigvals(A)
        w = np.sort(np.abs(ol.imag[ol.imag > 0]))
        if w.size != nd:
            w = np.sort(np.sqrt(np.abs(np.linalg.eigvals(A[nd:, :nd]))))
        poles = np.concatenate(
            [w * (-z + 1j * np.sqrt(1 - z * z)), w * (-z - 1j * np.sqrt(1 - z * z))]
        )
    poles = np.asarray(poles, dtype=complex)
    if poles.shape != (2 * nd,):
        raise v.DimensionError(f"place_internal_poles: need {2 * nd} poles, got {poles.shape}")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = place_poles(A, B, poles)
    K = -res.gain_matrix
    achieved = np.sort_complex(np.linalg.eigvals(A + B @ K))
    note = f"; place_poles: {caught[0].message}" if caught else ""
    return InternalGains(
        K[:, :nd],
        K[:, nd:],
        f"pole placement on the linearised internal dynamics, achieved poles {np.round(achieved, 2).tolist()}{note}",
    )
