"""Gymnasium environments of the flexible arm (needs the ``gym`` extra: gymnasium).

``import flexarm.gym`` registers

* ``flexarm/FlexibleArm-v0``: regulation to a target joint configuration;
* ``flexarm/FlexibleArmTracking-v0``: tracking of the paper's reference
  ``y_r = -A cos(2π f t)`` on every joint;

both with a native vector entry point (``gymnasium.make_vec(...,
vectorization_mode="vector_entry_point")``).  See docs/gym.md.
"""

from __future__ import annotations

try:
    import gymnasium
except ImportError as exc:  # pragma: no cover - depends on the installation
    raise ImportError("flexarm.gym needs gymnasium: pip install 'flexarm[gym]'") from exc

from ._task import COMPONENTS, PARAM_NAMES, RewardWeights
from .env import FlexibleArmEnv
from .vector import FlexibleArmVectorEnv

ENV_IDS = ("flexarm/FlexibleArm-v0", "flexarm/FlexibleArmTracking-v0")


def _register() -> None:
    for env_id, task in zip(ENV_IDS, ("regulation", "tracking"), strict=True):
        if env_id in gymnasium.registry:
            continue
        gymnasium.register(
            id=env_id,
            entry_point="flexarm.gym.env:FlexibleArmEnv",
            vector_entry_point="flexarm.gym.vector:FlexibleArmVectorEnv",
            kwargs={"task": task},
        )


_register()

__all__ = [
    "COMPONENTS",
    "ENV_IDS",
    "PARAM_NAMES",
    "FlexibleArmEnv",
    "FlexibleArmVectorEnv",
    "RewardWeights",
]
