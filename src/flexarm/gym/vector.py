"""`FlexibleArmVectorEnv`: many flexible-arm environments stepped in one compiled call."""

from __future__ import annotations

import itertools
from concurrent.futures import ThreadPoolExecutor
from typing import Any, ClassVar

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space
from numba import typed

from .. import _validation as v
from ..errors import ParameterError
from ..status import Status
from . import _kernels as gk
from ._task import COMPONENTS, Task
from .env import _state_names, check_action, divergence_message


class FlexibleArmVectorEnv(gymnasium.vector.VectorEnv):
    """``num_envs`` copies of :class:`FlexibleArmEnv` (same keyword arguments).

    Every step advances all sub-environments in one compiled call (numba, over a typed
    list of the arms' data: each sub-environment can have its own parameters, drawn by
    its own generator at its resets).  Autoreset is Gymnasium's ``NEXT_STEP`` mode: the
    step after a sub-environment terminated or truncated resets it (reward 0, the new
    episode's first observation).  Results are bitwise those of the same environments
    in a :class:`gymnasium.vector.SyncVectorEnv`.

    ``env_params``: a list of ``num_envs`` dicts, the ``params`` of each sub-environment
    (sub-environment i is then ``FlexibleArmEnv(params=env_params[i], **kwargs)``, for every
    one of its episodes, autoresets included).

    ``workers`` > 1 splits the sub-environments over that many threads (the compiled
    step releases the GIL); results do not depend on it.
    """

    metadata: ClassVar[dict[str, Any]] = {"autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self, num_envs: int = 1, *, workers: int = 1, env_params=None, render_mode=None, **kwargs
    ):
        self.num_envs = v.integer("FlexibleArmVectorEnv", "num_envs", num_envs, 1)
        self.workers = v.integer("FlexibleArmVectorEnv", "workers", workers, 1)
        if render_mode is not None:
            raise ParameterError(
                "FlexibleArmVectorEnv: render_mode is not supported; render a FlexibleArmEnv"
            )
        self.render_mode = None
        self.task = t = Task(**kwargs)
        B, n, N = self.num_envs, t.n, t.N
        if env_params is None:
            self._tasks = [t] * B
        else:
            env_params = list(env_params)
            if len(env_params) != B or "params" in kwargs:
                raise ParameterError(
                    f"FlexibleArmVectorEnv: env_params must be a list of num_envs={B} dicts "
                    f"(and replaces params), got {len(env_params)}"
                )
            self._tasks = [Task(**kwargs, params=p) for p in env_params]
        self.single_action_space = spaces.Box(-1.0, 1.0, (n,), dtype=np.float32)
        high = t.obs_high
        self.single_observation_space = spaces.Box(-high, high, dtype=np.float32)
        self.action_space = batch_space(self.single_action_space, B)
        self.observation_space = batch_space(self.single_observation_space, B)
        self._X = np.zeros((B, 2 * N))
        self._K = np.zeros(B, dtype=np.int64)
        self._Aprev = np.zeros((B, n))
        self._OBS = np.zeros((B, t.n_obs))
        self._COMPS = np.zeros((B, len(COMPONENTS)))
        self._TIPS = np.zeros((B, n, 2))
        self._ST = np.zeros(B, dtype=np.int64)
        self._COMP = np.zeros(B, dtype=np.int64)
        self._rewards = np.zeros(B)
        self._status = np.full(B, Status.OK, dtype=object)
        self._message = np.full(B, "ok", dtype=object)
        self._autoreset = np.zeros(B, dtype=bool)
        self._rngs: list[np.random.Generator | None] = [None] * B
        self.episodes: list = [None] * B
        base = t.new_episode(np.random.default_rng(0), None)
        self._ads = typed.List([base.arm.data] * B)
        self._dds = typed.List([base.dd] * B)
        self._rds = typed.List([base.rd] * B)
        self._pool = ThreadPoolExecutor(self.workers) if self.workers > 1 else None
        self._started = False

    # --------------------------------------------------------------- helpers
    @property
    def params(self) -> list:
        """ArmParams of every sub-environment's current episode."""
        return [None if e is None else e.params for e in self.episodes]

    def _reset_one(self, i: int, options) -> None:
        ep = self._tasks[i].new_episode(self._rngs[i], options)
        self.episodes[i] = ep
        self._ads[i] = ep.arm.data
        self._dds[i] = ep.dd
        self._rds[i] = ep.rd
        self._X[i] = ep.x0
        self._Aprev[i] = 0.0
        self._K[i] = 0
        self._COMPS[i] = 0.0
        self._status[i] = Status.OK
        self._message[i] = "ok"
        gk.observe(ep.arm.data, ep.rd, self._X[i], 0, 0.0, self._Aprev[i], self._OBS[i])
        gk.tip_positions(ep.arm.data, self._X[i], self._TIPS[i])

    def _infos(self) -> dict:
        N = self.task.N
        B = self.num_envs
        yes = np.ones(B, dtype=bool)
        comps = {}
        for j, name in enumerate(COMPONENTS):
            comps[name] = self._COMPS[:, j].copy()
            comps[f"_{name}"] = yes.copy()
        return {
            "time": self._K * self.task.sample_period,
            "_time": yes.copy(),
            "q": self._X[:, :N].copy(),
            "_q": yes.copy(),
            "qdot": self._X[:, N:].copy(),
            "_qdot": yes.copy(),
            "tip_positions": self._TIPS.copy(),
            "_tip_positions": yes.copy(),
            "reward_components": comps,
            "_reward_components": yes.copy(),
            "status": self._status.copy(),
            "_status": yes.copy(),
            "message": self._message.copy(),
            "_message": yes.copy(),
        }

    # ------------------------------------------------------------------- api
    def reset(self, *, seed=None, options: dict | None = None):
        if seed is None or isinstance(seed, int):
            super().reset(seed=seed)
        B = self.num_envs
        if seed is None:
            seeds = [None] * B
        elif isinstance(seed, int | np.integer):
            seeds = [int(seed) + i for i in range(B)]
        else:
            seeds = list(seed)
            if len(seeds) != B:
                raise ParameterError(
                    f"FlexibleArmVectorEnv.reset: seed list must have num_envs={B} entries, "
                    f"got {len(seeds)}"
                )
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if mask is None:
            mask = np.ones(B, dtype=bool)
        else:
            mask = np.asarray(mask)
            if mask.shape != (B,) or mask.dtype != np.bool_ or not mask.any():
                raise ParameterError(
                    f"FlexibleArmVectorEnv.reset: options['reset_mask'] must be a bool array of "
                    f"shape ({B},) with at least one True"
                )
        for i in np.flatnonzero(mask):
            if seeds[i] is not None or self._rngs[i] is None:
                self._rngs[i] = seeding.np_random(seeds[i])[0]
            self._reset_one(int(i), options)
        self._autoreset[mask] = False
        self._started = True
        return self._OBS.astype(np.float32), self._infos()

    def step(self, actions):
        if not self._started:
            raise RuntimeError("FlexibleArmVectorEnv.step: call reset() first")
        t = self.task
        B = self.num_envs
        # the batched space is Box(-1, 1, (num_envs, n)): one row per sub-environment
        A = check_action("FlexibleArmVectorEnv.step", actions, self.action_space.shape)
        resetting = self._autoreset.copy()
        stepping = ~resetting
        for i in np.flatnonzero(resetting):
            self._reset_one(int(i), None)
        self._ST[:] = 0
        args = (
            self._ads,
            self._dds,
            self._rds,
            self._X,
            self._K,
            t.sample_period,
            t.nsub,
            A,
            self._Aprev,
            t.torque_limit,
            t.max_state,
            t.error_limit,
            t.n_steps,
            t.w,
            stepping,
        )
        outs = (self._OBS, self._COMPS, self._TIPS, self._ST, self._COMP)
        if self._pool is None or B < 2:
            gk.batch_step(*args, 0, B, *outs)
        else:
            edges = np.linspace(0, B, min(self.workers, B) + 1).astype(int)
            futs = [
                self._pool.submit(gk.batch_step, *args, int(lo), int(hi), *outs)
                for lo, hi in itertools.pairwise(edges)
            ]
            for f in futs:
                f.result()
        self._K[stepping] += 1
        terminated = stepping & (self._ST != 0)
        truncated = stepping & ~terminated & (self._K >= t.n_steps)
        c = self._COMPS
        rewards = c[:, 0] + c[:, 1] + c[:, 2] + c[:, 3] + c[:, 4]
        rewards[resetting] = 0.0
        for i in np.flatnonzero(terminated):
            ep = self.episodes[i]
            err = self._ST[i] == gk.ST_ERROR_LIMIT
            self._status[i] = Status.ERROR_LIMIT if err else Status.DIVERGED
            self._message[i] = divergence_message(
                int(self._ST[i]),
                int(self._COMP[i]),
                float(self._K[i] * t.sample_period),
                _state_names(ep.arm),
                t.error_limit,
            )
        self._autoreset = terminated | truncated
        return self._OBS.astype(np.float32), rewards, terminated, truncated, self._infos()

    def close_extras(self, **kwargs):
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None
