"""The paper's controllers and a baseline, as :class:`BuiltinController` instances.

One compiled law (:mod:`flexarm.control._law`) configured by frozen options; every open
choice of docs/model.md §8, §10 is a named, validated option:

========================  =====================================================
option                    values
========================  =====================================================
``input_gain``            ``"io"``: B = H11 + C H21 (eq. 8); ``"rigid"``: B = M11⁻¹
``u_in``                  ``"sampled"`` (held with u_ex) or ``"continuous"``
``adaptation``            ``"euler"`` (forward Euler at Ts) or ``"exact"``
``compensation``          ``"nn"`` (eqs. 22–28), ``"observer"`` (39–42), ``"none"``,
                          ``"model"`` (A of eq. 7 known exactly: an oracle for analysis)
========================  =====================================================
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from .. import _validation as v
from .. import status as st
from ..errors import DimensionError, ParameterError, SingularInputGainError
from ..model import FlexibleArm
from . import _law, _pd
from ._registry import LawSpec, py_init, py_update
from .base import Controller
from .internal import InternalGains, check_sampling
from .rbf import RBFNetwork, grid_levels


def _grid_levels(centers) -> np.ndarray:
    """:func:`grid_levels` as the law stores it: (din, L), or (0, 0) when not a grid."""
    lv = grid_levels(centers)
    return np.zeros((0, 0)) if lv is None else np.ascontiguousarray(lv, dtype=float)


INPUT_GAINS = ("io", "rigid")
UIN_MODES = ("sampled", "continuous")
ADAPTATIONS = ("euler", "exact")
COMPENSATIONS = ("nn", "observer", "none", "model")


@dataclass(frozen=True)
class NNParams:
    """Composite-learning parameters (eqs. 25, 28): β, γ, γ_z, ξ and the RBF network.

    ``gamma_z = 0`` is the paper's "error learning" baseline.
    """

    beta: float = 10.0
    gamma: float = 0.5
    gamma_z: float = 10.0
    xi: float = 0.2
    network: RBFNetwork = field(default_factory=RBFNetwork)

    def __post_init__(self) -> None:
        object.__setattr__(self, "beta", v.positive("NNParams", "beta", self.beta, "1/s"))
        object.__setattr__(
            self, "gamma", v.positive("NNParams", "gamma", self.gamma, "1/s² per unit ϑ e")
        )
        object.__setattr__(
            self, "gamma_z", v.nonnegative("NNParams", "gamma_z", self.gamma_z, "dimensionless")
        )
        object.__setattr__(self, "xi", v.nonnegative("NNParams", "xi", self.xi, "γξ in 1/s"))
        if not isinstance(self.network, RBFNetwork):
            raise TypeError("NNParams.network must be an RBFNetwork")


class CompiledController(Controller):
    """A controller whose law runs inside the compiled closed loop.

    Subclasses set ``arm``, ``sample_period``, ``name``, ``alpha`` (or None), ``data`` (the
    law's registered data, see :mod:`flexarm.control._registry`) and ``law`` (its
    :class:`~flexarm.control._registry.LawSpec`).  ``init_state`` and ``update`` call the
    same compiled law from Python, so a compiled controller also runs on the Python loop.
    """

    arm: FlexibleArm
    data: tuple
    law: LawSpec
    alpha = None

    def _sized(self, what: str, name: str, value, size: int, unit: str) -> np.ndarray:
        """``value`` as a contiguous float vector of ``size`` entries (the compiled law
        reads exactly that many): a named error otherwise."""
        arr = v.float_array(f"{self.name}.{what}", name, value, unit)
        if arr.shape != (size,):
            raise DimensionError(
                f"{self.name}.{what}: {name} must have shape ({size},) ({unit}), got shape "
                f"{arr.shape}"
            )
        return np.ascontiguousarray(arr)

    def init_state(self, t0, q, qdot, ref) -> np.ndarray:
        N = self.arm.N
        q = self._sized("init_state", "q", q, N, "rad, m")
        qdot = self._sized("init_state", "qdot", qdot, N, "rad/s, m/s")
        return py_init(self.data, q, qdot)

    def update(self, t, state, q, qdot, ref):
        n, N = self.arm.n, self.arm.N
        if not isinstance(ref, tuple | list) or len(ref) != 3:
            raise TypeError(f"{self.name}.update: ref must be (y_r, ẏ_r, ÿ_r), got {ref!r}"[:200])
        yr, ydr, yddr = (
            self._sized("update", nm, r, n, unit)
            for nm, r, unit in zip(
                ("y_r", "ẏ_r", "ÿ_r"), ref, ("rad", "rad/s", "rad/s²"), strict=True
            )
        )
        u, _u_ex, _u_in, s_new, diag, status = py_update(
            self.data,
            self.arm.data,
            self._sized("update", "q", q, N, "rad, m"),
            self._sized("update", "qdot", qdot, N, "rad/s, m/s"),
            yr,
            ydr,
            yddr,
            self._sized("update", "state", state, self.law.n_state, "the law's state"),
        )
        if status == st.SINGULAR_B:
            raise SingularInputGainError(
                f"{self.name}: input gain B is singular at t={t:.6g} s, θ={np.asarray(q)[: self.arm.n]}, "
                f"δ={np.asarray(q)[self.arm.n :]}; a smaller alpha keeps B invertible"
            )
        out = self.law.split(self.law.diag_layout, diag[None, :])
        out = {k: a[0] for k, a in out.items()}
        if "B" in out:
            out["B"] = out["B"].reshape(self.arm.n, self.arm.n)
        return u, s_new, out


class BuiltinController(CompiledController):
    """Backstepping output-tracking law with optional NN or observer, plus u_in (eq. 12).

    Parameters
    ----------
    arm : FlexibleArm
        The model used for B (treated as known, docs/model.md §8, §10).
    sample_period : float
        Ts (s).
    alpha : sequence of float
        Output redefinition α, each in (−1, 1) (eq. 4).
    k1, k2 : gain matrices (1/s), symmetric positive definite (scalar, diagonal or matrix).
    compensation : {"nn", "observer", "none"}
    nn : NNParams, for ``compensation="nn"``.
    k_d2 : observer gain (1/s), SPD, for ``compensation="observer"``.
    internal : InternalGains or None (no u_in).
    input_gain, u_in, adaptation : see the module table.
    torque_limit : float, optional saturation of |u_i| (N m); inf = none.
    """

    def __init__(
        self,
        arm: FlexibleArm,
        *,
        sample_period: float,
        alpha,
        k1,
        k2,
        compensation: str = "none",
        nn: NNParams | None = None,
        k_d2=None,
        internal: InternalGains | None = None,
        input_gain: str = "io",
        u_in: str = "sampled",
        adaptation: str = "euler",
        torque_limit: float = np.inf,
        name: str = "",
    ) -> None:
        if not isinstance(arm, FlexibleArm):
            raise TypeError("BuiltinController: arm must be a FlexibleArm")
        who = "BuiltinController"
        self.arm = arm
        n = arm.n
        self.sample_period = v.positive(who, "sample_period", sample_period, "s")
        self.alpha = v.open_interval_vector(who, "alpha", alpha, n, -1.0, 1.0)
        self.k1 = v.gain_matrix(who, "k1", k1, n, "1/s")
        self.k2 = v.gain_matrix(who, "k2", k2, n, "1/s")
        self.compensation = v.choice(who, "compensation", compensation, COMPENSATIONS)
        self.input_gain = v.choice(who, "input_gain", input_gain, INPUT_GAINS)
        self.u_in = v.choice(who, "u_in", u_in, UIN_MODES)
        self.adaptation = v.choice(who, "adaptation", adaptation, ADAPTATIONS)
        torque_limit = v.real(who, "torque_limit", torque_limit, "N·m")
        if torque_limit != np.inf:  # inf (the default) means no saturation
            torque_limit = v.positive(who, "torque_limit", torque_limit, "N·m")
        self.torque_limit = float(torque_limit)
        if internal is not None and not isinstance(internal, InternalGains):
            raise TypeError(
                f"{who}: internal must be an InternalGains or None, got {type(internal).__name__}"
            )
        self.internal = InternalGains.zero(arm) if internal is None else internal
        self.internal.check(arm)
        if self.compensation == "nn":
            self.nn = nn if nn is not None else NNParams(network=RBFNetwork(n=n))
            if not isinstance(self.nn, NNParams):
                raise TypeError(f"{who}: nn must be an NNParams, got {type(self.nn).__name__}")
            if self.nn.network.n != n:
                raise ParameterError(
                    f"{who}: the RBF network is for {self.nn.network.n} links, the arm has {n}"
                )
            if self.adaptation == "euler":
                # forward Euler: x̂2 ← (1 − β Ts) x̂2 + ..., ω̂ ← (1 − γ ξ Ts) ω̂ + ...
                bt = self.nn.beta * self.sample_period
                if bt >= 2.0:
                    raise ParameterError(
                        f"{who}: NNParams.beta*Ts = {bt:.3g} >= 2 (beta = {self.nn.beta:g} 1/s, "
                        f"Ts = {self.sample_period:g} s): the forward-Euler update of x̂2 is "
                        "unstable; lower beta or Ts, or use adaptation='exact'"
                    )
                gxt = self.nn.gamma * self.nn.xi * self.sample_period
                if gxt >= 2.0:
                    raise ParameterError(
                        f"{who}: NNParams.gamma*xi*Ts = {gxt:.3g} >= 2: the forward-Euler "
                        "weight update is unstable; lower gamma*xi or Ts, or use "
                        "adaptation='exact'"
                    )
        else:
            self.nn = None
        if self.compensation == "observer":
            if k_d2 is None:
                raise ParameterError(f"{who}: compensation='observer' needs k_d2 (1/s)")
            self.k_d2 = v.gain_matrix(who, "k_d2", k_d2, n, "1/s")
            lmax = float(np.linalg.eigvalsh(self.k_d2).max())
            if self.adaptation == "euler" and lmax * self.sample_period >= 2.0:
                raise ParameterError(
                    f"{who}: observer gain k_d2*Ts = {lmax * self.sample_period:.3g} >= 2: "
                    "discrete (forward-Euler) observer unstable"
                )
        else:
            self.k_d2 = None
        if self.compensation == "model" and self.input_gain != "io":
            raise ParameterError(
                f"{who}: compensation='model' (A known exactly) needs input_gain='io'"
            )
        self.name = (
            name
            or {
                "nn": "composite" if (self.nn and self.nn.gamma_z > 0) else "error",
                "observer": "observer",
                "none": "backstepping",
                "model": "ideal",
            }[self.compensation]
        )
        check_sampling(arm, self.sample_period, who)
        self.data = self._build()
        self.law = _law.spec(self.data, self.name)

    def _build(self) -> _law.BacksteppingData:
        n = self.arm.n
        C = self.arm.output_matrix(self.alpha)
        if self.nn is not None:
            net = self.nn.network
            centers, scale, inv_b2 = net.centers, np.array(net.scale), 1.0 / net.width**2
            nn_in = _law.NNIN_Y if net.input == "y_ydot" else _law.NNIN_E
            beta, gamma, gz, xi = self.nn.beta, self.nn.gamma, self.nn.gamma_z, self.nn.xi
        else:
            centers, scale, inv_b2, nn_in = np.zeros((0, 2 * n)), np.ones(2 * n), 1.0, 0
            beta = gamma = gz = xi = 0.0
        kd2 = self.k_d2 if self.k_d2 is not None else np.zeros((n, n))
        return _law.BacksteppingData(
            n=n,
            C=C,
            k1=self.k1,
            k2=self.k2,
            input_gain=_law.GAIN_IO if self.input_gain == "io" else _law.GAIN_RIGID,
            use_nn=self.nn is not None,
            beta=float(beta),
            gamma=float(gamma),
            gamma_z=float(gz),
            xi=float(xi),
            centers=np.ascontiguousarray(centers),
            grid_levels=_grid_levels(centers),
            nn_scale=scale,
            inv_b2=float(inv_b2),
            nn_input=nn_in,
            use_dob=self.k_d2 is not None,
            use_model=self.compensation == "model",
            kd2=kd2,
            dob_phi=scipy.linalg.expm(-kd2 * self.sample_period),
            k_delta=np.ascontiguousarray(self.internal.k_delta),
            k_delta_dot=np.ascontiguousarray(self.internal.k_delta_dot),
            uin_continuous=self.u_in == "continuous",
            adapt=_law.ADAPT_EULER if self.adaptation == "euler" else _law.ADAPT_EXACT,
            torque_limit=self.torque_limit,
            Ts=self.sample_period,
        )

    def replace(self, **changes) -> BuiltinController:
        """A copy with some constructor arguments changed (validated again)."""
        kw = dict(
            sample_period=self.sample_period,
            alpha=self.alpha,
            k1=self.k1,
            k2=self.k2,
            compensation=self.compensation,
            nn=self.nn,
            k_d2=self.k_d2,
            internal=self.internal,
            input_gain=self.input_gain,
            u_in=self.u_in,
            adaptation=self.adaptation,
            torque_limit=self.torque_limit,
            name=self.name,
        )
        kw.update(changes)
        arm = kw.pop("arm", self.arm)
        return type(self)(arm, **kw)

    def __repr__(self) -> str:
        return (
            f"BuiltinController({self.name!r}, compensation={self.compensation!r}, Ts={self.sample_period}, "
            f"alpha={self.alpha.tolist()}, input_gain={self.input_gain!r}, u_in={self.u_in!r})"
        )


class JointPD(CompiledController):
    """Baseline ``u = k_p(y_r − θ) + k_d(ẏ_r − θ̇)`` on the joint angles (+ optional u_in)."""

    def __init__(
        self,
        arm: FlexibleArm,
        *,
        sample_period: float,
        kp,
        kd,
        internal=None,
        torque_limit: float = np.inf,
        name: str = "joint_pd",
        alpha=None,
        u_in: str = "sampled",
    ) -> None:
        if not isinstance(arm, FlexibleArm):
            raise TypeError("JointPD: arm must be a FlexibleArm")
        who = "JointPD"
        n = arm.n
        self.arm = arm
        self.sample_period = v.positive(who, "sample_period", sample_period, "s")
        check_sampling(arm, self.sample_period, who)
        self.kp = v.gain_matrix(who, "kp", kp, n, "N·m/rad")
        self.kd = v.gain_matrix(who, "kd", kd, n, "N·m·s/rad")
        self.alpha = (
            None if alpha is None else v.open_interval_vector(who, "alpha", alpha, n, -1.0, 1.0)
        )
        self.u_in = v.choice(who, "u_in", u_in, UIN_MODES)
        if torque_limit != np.inf:
            torque_limit = v.positive(who, "torque_limit", torque_limit, "N·m")
        self.torque_limit = float(torque_limit)
        self.internal = InternalGains.zero(arm) if internal is None else internal
        self.internal.check(arm)
        self.name = name
        self.data = _pd.JointPDData(
            n=n,
            kp=self.kp,
            kd=self.kd,
            k_delta=np.ascontiguousarray(self.internal.k_delta),
            k_delta_dot=np.ascontiguousarray(self.internal.k_delta_dot),
            uin_continuous=self.u_in == "continuous",
            torque_limit=self.torque_limit,
            Ts=self.sample_period,
        )
        self.law = _pd.io_spec(name, n)

    def replace(self, **changes):
        kw = dict(
            sample_period=self.sample_period,
            kp=self.kp,
            kd=self.kd,
            internal=self.internal,
            torque_limit=self.torque_limit,
            name=self.name,
            alpha=self.alpha,
            u_in=self.u_in,
        )
        kw.update(changes)
        arm = kw.pop("arm", self.arm)
        return JointPD(arm, **kw)

    def __repr__(self) -> str:
        return f"JointPD({self.name!r}, Ts={self.sample_period}, kp={self.kp.tolist()}, kd={self.kd.tolist()})"


class ExternalTorque(CompiledController):
    """The torque is set from outside at each step: ``ClosedLoop.step(n, u=...)``.

    For reinforcement learning and open-loop studies: ``u`` (N m, shape (n,)) is held over
    the samples of that step and clipped to ``|u_i| <= torque_limit``.  Starts at zero.
    """

    def __init__(
        self,
        arm: FlexibleArm,
        *,
        sample_period: float,
        torque_limit: float = np.inf,
        name: str = "external",
    ) -> None:
        if not isinstance(arm, FlexibleArm):
            raise TypeError("ExternalTorque: arm must be a FlexibleArm")
        who = "ExternalTorque"
        n, N = arm.n, arm.N
        self.arm = arm
        self.sample_period = v.positive(who, "sample_period", sample_period, "s")
        if torque_limit != np.inf:
            torque_limit = v.positive(who, "torque_limit", torque_limit, "N·m")
        self.torque_limit = float(torque_limit)
        self.name = name
        self.data = _pd.ExternalTorqueData(
            n=n,
            u_cmd=np.zeros(n),
            k_delta=np.zeros((n, N - n)),
            k_delta_dot=np.zeros((n, N - n)),
            uin_continuous=False,
            torque_limit=self.torque_limit,
            Ts=self.sample_period,
        )
        self.law = _pd.io_spec(name, n)

    def set_torque(self, u) -> None:
        """Set the torque held from the next sample on (N m, shape (n,))."""
        self.data.u_cmd[:] = v.vector("ExternalTorque", "u", u, self.arm.n, "N·m")

    def __repr__(self) -> str:
        return f"ExternalTorque({self.name!r}, Ts={self.sample_period}, torque_limit={self.torque_limit})"


# ------------------------------------------------------------------ factories
def composite_learning(arm, *, nn: NNParams | None = None, **kw) -> BuiltinController:
    """Backstepping with composite learning (eqs. 22–28)."""
    nn = nn if nn is not None else NNParams(network=RBFNetwork(n=arm.n))
    return BuiltinController(arm, compensation="nn", nn=nn, name=kw.pop("name", "composite"), **kw)


def error_learning(arm, *, nn: NNParams | None = None, **kw) -> BuiltinController:
    """The paper's baseline: the same law with γ_z = 0 (no prediction error)."""
    nn = nn if nn is not None else NNParams(network=RBFNetwork(n=arm.n))
    nn = dataclasses.replace(nn, gamma_z=0.0)
    return BuiltinController(arm, compensation="nn", nn=nn, name=kw.pop("name", "error"), **kw)


def observer_control(arm, *, k_d2, **kw) -> BuiltinController:
    """Backstepping with the disturbance observer (eqs. 39–42)."""
    return BuiltinController(
        arm, compensation="observer", k_d2=k_d2, name=kw.pop("name", "observer"), **kw
    )


def no_observer(arm, **kw) -> BuiltinController:
    """The same backstepping law without the observer (D̂ ≡ 0)."""
    kw.pop("k_d2", None)
    return BuiltinController(arm, compensation="none", name=kw.pop("name", "no_observer"), **kw)
