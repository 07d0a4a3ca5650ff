"""`FlexibleArmEnv`: one flexible arm as a Gymnasium environment (the agent is the controller)."""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium
import numpy as np
from gymnasium import spaces

from .. import _validation as v
from ..errors import DimensionError, ParameterError
from ..status import Reason, Status
from . import _kernels as gk
from ._task import COMPONENTS, Task


def divergence_message(status: int, component: int, t: float, names, error_limit=0.0) -> str:
    """The simulator's divergence reason, with the time and the state component."""
    if status == gk.ST_ERROR_LIMIT:
        return (
            f"tracking error of joint {component + 1} exceeded error_limit = {error_limit:g} rad "
            f"at t={t:.6g} s"
        )
    st = Reason(status)
    where = names[component] if 0 <= component < len(names) else (st.component or "x")
    return (
        f"diverged in the control period ending at t={t:.6g} s in component {where}: {st.message}"
    )


ACTION_UNIT = "dimensionless: torque / torque_limit"


def check_action(owner: str, action, shape: tuple[int, ...]) -> np.ndarray:
    """``action`` as a C-contiguous float64 array of exactly ``shape``, or a named error.

    The shape rule is that of :meth:`gymnasium.spaces.Box.contains`: the shape must equal
    the action space's, so ``(1, 2)`` or ``(2, 1)`` for a ``(2,)`` space is refused (no
    flattening, no broadcasting).  The dtype rule is stricter than ``Box.contains`` on what
    is not a number and looser on precision: real numbers only (an array of float or integer
    dtype, or a list / tuple of real numbers); strings (numeric ones too, which
    ``Box.contains`` would cast), complex numbers, booleans, None and object arrays are
    refused with a TypeError, while float64 and integer arrays are accepted as float32 ones
    are (``Box.contains`` refuses them because they do not cast safely to float32).  Every
    entry must be finite; values outside [-1, 1] are clipped, as documented, not refused.
    """
    want = tuple(int(d) for d in shape)
    what = f"the action space Box(-1, 1, {want}, float32)"
    if isinstance(action, np.ndarray):
        kind = action.dtype.kind
        if kind not in "fiu":
            raise TypeError(
                f"{owner}: action must be an array of real numbers ({ACTION_UNIT}) for {what}, "
                f"got an array of dtype {action.dtype}"
            )
        a = action.astype(np.float64)
    else:
        a = v.float_array(owner, "action", action, ACTION_UNIT, f"real numbers for {what}")
    if a.shape != want:
        raise DimensionError(
            f"{owner}: action must have shape {want} for {what}, got shape {a.shape}"
        )
    if not np.all(np.isfinite(a)):
        raise ParameterError(
            f"{owner}: action must be finite ({ACTION_UNIT}), got {a.tolist()!r}"[:300]
        )
    return np.ascontiguousarray(a)


class FlexibleArmEnv(gymnasium.Env):
    """A planar flexible-link arm driven by joint torques (flexarm's validated model).

    The action ``a`` in ``Box(-1, 1, (n,))`` is clipped and scaled to the torque
    ``u = a * torque_limit`` (N m), held over one control period (zero-order hold) and
    integrated by the fixed-step RK4 sub-steps of :func:`flexarm.simulate`.  The action
    must have exactly the space's shape and hold finite real numbers (see
    :func:`check_action`).  The observation, the reward and ``info`` are described in
    docs/gym.md.

    Parameters
    ----------
    task : {"regulation", "tracking"}
        Reach a constant target (``flexarm/FlexibleArm-v0``) or follow the paper's
        reference ``y_r = -A cos(2π f t)`` on every joint (``flexarm/FlexibleArmTracking-v0``).
    arm : ArmParams or {"paper", "deluca_siciliano"}
        The arm; a preset is built with ``n_modes`` (default 2) and ``damping_ratio``
        (default 0.02, the spec's feasible configuration).
    n_modes, damping_ratio : optional
        Override the modes per link / the modal damping ratio of every link.
    sample_period : float
        Ts (s), default 0.01 (the paper's sampling period); the control period of the agent.
        ``control_period`` is its deprecated name.
    dt : float, optional
        RK4 step (s) dividing Ts; default the largest step <= 1 ms that does.
    t_final : float
        T (s), default 5.0, an integer multiple of Ts; the episode is truncated after
        T / Ts steps.  ``episode_length`` is its deprecated name.
    torque_limit : float or (n,) array
        N m at |a| = 1 (positive).
    disturbance : SinusoidalDisturbance, dict of its fields, "paper" or None
        Joint disturbance torque f_d(t) (eq. 1).
    reference : SinusoidalReference or dict(amplitude=A rad, frequency=f Hz), tracking only
        Default ``A = 0.1 rad, f = 1 Hz`` (the feasible (docs/reproduction.md) case-2 reference).
    target : float or (n,), regulation only
        Fixed target joint angles (rad); default drawn each reset from
        ``U(-target_range, target_range)`` per joint.
    initial_noise : float
        Half-width (rad) of a uniform perturbation of θ(0) drawn at each reset (default 0).
    reward_weights : RewardWeights or dict
        Weights of the reward components.
    params : dict name -> value
        Exact parameters of the arm for every episode (the format of ``options["params"]``).
    randomize : dict name -> [low, high]
        Parameter ranges drawn at every reset (``options["randomize"]`` adds or overrides).
    max_state : float
        |x_i| above this ends the episode as diverged (``terminated``).
    error_limit : float, optional
        |θ_i − y_r,i| above this (rad) ends the episode (``terminated``, status
        ``"error_limit"``); default off.
    render_mode : {None, "rgb_array", "human"}
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["human", "rgb_array"], "render_fps": 30}

    def __init__(self, *, render_mode: str | None = None, **kwargs) -> None:
        self.task = Task(**kwargs)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ParameterError(
                f"FlexibleArmEnv: unknown render_mode {render_mode!r}; valid: None, "
                + ", ".join(self.metadata["render_modes"])
            )
        self.render_mode = render_mode
        n = self.task.n
        self.action_space = spaces.Box(-1.0, 1.0, (n,), dtype=np.float32)
        high = self.task.obs_high
        self.observation_space = spaces.Box(-high, high, dtype=np.float32)
        N = self.task.N
        self._x = np.zeros(2 * N)
        self._a_prev = np.zeros(n)
        self._obs = np.zeros(self.task.n_obs)
        self._comps = np.zeros(len(COMPONENTS))
        self._tips = np.zeros((n, 2))
        self._k = 0
        self._done = True
        self._status = Status.OK
        self._message = "ok"
        self.episode = None
        self._renderer = None

    # ------------------------------------------------------------ properties
    @property
    def arm(self):
        """The FlexibleArm of the current episode."""
        return None if self.episode is None else self.episode.arm

    @property
    def params(self):
        """The ArmParams of the current episode (after randomisation and overrides)."""
        return None if self.episode is None else self.episode.params

    @property
    def time(self) -> float:
        return self._k * self.task.sample_period

    @property
    def state(self) -> np.ndarray:
        """x = [q, q̇] (copy)."""
        return self._x.copy()

    # ------------------------------------------------------------ api
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        ep = self.task.new_episode(self.np_random, options)
        self.episode = ep
        self._x[:] = ep.x0
        self._a_prev[:] = 0.0
        self._k = 0
        self._done = False
        self._status = Status.OK
        self._message = "ok"
        self._comps[:] = 0.0
        gk.observe(ep.arm.data, ep.rd, self._x, 0, 0.0, self._a_prev, self._obs)
        gk.tip_positions(ep.arm.data, self._x, self._tips)
        if self.render_mode == "human":
            self.render()
        return self._obs.astype(np.float32), self._info()

    def step(self, action):
        if self._done:
            raise RuntimeError(
                "FlexibleArmEnv.step: the episode has ended (or was never started); call reset()"
            )
        a = check_action("FlexibleArmEnv.step", action, self.action_space.shape)
        ep = self.episode
        t = self.task
        st, comp = gk.env_step(
            ep.arm.data,
            ep.dd,
            ep.rd,
            self._x,
            self._k,
            t.sample_period,
            t.nsub,
            a,
            self._a_prev,
            t.torque_limit,
            t.max_state,
            t.error_limit,
            t.n_steps,
            t.w,
            self._obs,
            self._comps,
            self._tips,
        )
        self._k += 1
        terminated = st != 0
        truncated = (not terminated) and self._k >= t.n_steps
        if terminated:
            self._status = Status.ERROR_LIMIT if st == gk.ST_ERROR_LIMIT else Status.DIVERGED
            self._message = divergence_message(
                int(st), int(comp), self.time, _state_names(ep.arm), t.error_limit
            )
        self._done = terminated or truncated
        c = self._comps
        reward = float(c[0]) + float(c[1]) + float(c[2]) + float(c[3]) + float(c[4])
        if self.render_mode == "human":
            self.render()
        return self._obs.astype(np.float32), reward, terminated, truncated, self._info()

    def _info(self) -> dict:
        N = self.task.N
        return {
            "time": self.time,
            "q": self._x[:N].copy(),
            "qdot": self._x[N:].copy(),
            "tip_positions": self._tips.copy(),
            "reward_components": {
                name: float(c) for name, c in zip(COMPONENTS, self._comps, strict=True)
            },
            "status": self._status,
            "message": self._message,
        }

    def render(self):
        if self.render_mode is None:
            gymnasium.logger.warn(
                "FlexibleArmEnv.render: no render_mode was given at construction "
                "(gymnasium.make(..., render_mode='rgb_array'))"
            )
            return None
        from ._render import ArmRenderer

        if self._renderer is None:
            self._renderer = ArmRenderer(self.render_mode, self.metadata["render_fps"])
        ref = self.episode.reference(self.time)[0] if self.episode is not None else None
        return self._renderer.draw(self.arm, self._x[: self.task.N], self.time, ref)

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def _state_names(arm) -> tuple[str, ...]:
    names = arm.coordinate_names
    return tuple(names) + tuple(f"{c}_dot" for c in names)
