"""The robustness tests: what each seeded draw changes in the plant (never in the design).

Every controller is designed once on the nominal arm (the paper arm, 2 modes per link,
ζ = 0.02) and Ts = 1 ms; a draw changes only the plant or the effects between the law and
the plant (:mod:`flexarm.sim.effects`).  Draw ``j`` of test ``name`` uses
``numpy.random.default_rng([seed, test index, j])``: the same plant for every controller
and task, and the same whatever the worker count.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ..model.params import ArmParams
from ..sim.effects import Actuator, Friction, PlantEffects, Sensor, TorqueDisturbance


@dataclass(frozen=True)
class Draw:
    """One plant: its parameters (None: the nominal arm) and effects (None: none).

    ``pulses``: torque pulses placed in each task's own evaluation window, as
    (fraction of the window after its start, duration s, amplitude N m per joint); a task
    gets them as a :class:`TorqueDisturbance` from :meth:`effects_for`."""

    params: ArmParams | None = None
    effects: PlantEffects | None = None
    label: str = ""
    pulses: tuple = ()

    def effects_for(self, window: tuple[float, float]) -> PlantEffects | None:
        """The plant effects of this draw in a task whose evaluation window is ``window`` (s)."""
        if not self.pulses:
            return self.effects
        a, b = window
        pulses = tuple((a + f * (b - a), dur, amp) for f, dur, amp in self.pulses)
        base = self.effects if self.effects is not None else PlantEffects()
        return dataclasses.replace(base, disturbance=TorqueDisturbance(pulses=pulses))


@dataclass(frozen=True)
class RobustnessTest:
    name: str
    description: str
    deterministic: bool = False  # one run says all: samples = 1

    def draw(self, nominal: ArmParams, rng: np.random.Generator, seed: int) -> Draw:
        return _DRAWS[self.name](nominal, rng, seed)


def _links(nominal: ArmParams, **per_link):
    return tuple(
        dataclasses.replace(lk, **{k: v[i] for k, v in per_link.items()})
        for i, lk in enumerate(nominal.links)
    )


#: the `model` test's ranges: payload and EI as factors of the nominal, the damping ratio
PAYLOAD_FACTOR = (0.5, 1.5)
EI_FACTOR = (0.8, 1.2)
DAMPING_RATIO = (0.005, 0.05)


def model_params(nominal: ArmParams, pay_f: float, ei_f, zeta) -> ArmParams:
    """The nominal arm with its payload times ``pay_f``, EI per link times ``ei_f`` and the
    modal damping ratio per link ``zeta``."""
    ei = [lk.flexural_rigidity * f for lk, f in zip(nominal.links, ei_f, strict=True)]
    return dataclasses.replace(
        nominal,
        links=_links(nominal, flexural_rigidity=ei, damping_ratio=list(zeta)),
        payload_mass=nominal.payload_mass * pay_f,
    )


def _model(nominal, rng, seed):
    n = len(nominal.links)
    pay_f = rng.uniform(*PAYLOAD_FACTOR)
    ei_f = rng.uniform(*EI_FACTOR, n)
    zeta = rng.uniform(*DAMPING_RATIO, n)
    p = model_params(nominal, pay_f, ei_f, zeta)
    pay = p.payload_mass
    ei = [lk.flexural_rigidity for lk in p.links]
    return Draw(
        p,
        None,
        f"payload {pay:.4g} kg, EI {np.round(ei, 3).tolist()}, zeta {np.round(zeta, 4).tolist()}",
    )


def _unmodelled(nominal, rng, seed):
    n = len(nominal.links)
    zeta = rng.uniform(0.005, 0.05, n)
    p = dataclasses.replace(
        nominal, links=_links(nominal, n_modes=[3] * n, damping_ratio=list(zeta))
    )
    return Draw(p, None, f"3 modes per link, zeta {np.round(zeta, 4).tolist()}")


SENSOR_NOISE = dict(angle_noise_std=1e-3, rate_noise_std=0.05, deflection_noise_std=2e-4)
TORQUE_NOISE = 0.1  # N m
TORQUE_LIMIT = (1.0, 4.0)  # N m
DELAY_SAMPLES = (1, 5)  # of Ts = 1 ms


def _seed(rng) -> int:
    return int(rng.integers(0, 2**31 - 1))


def _sensor(nominal, rng, seed):
    return Draw(None, PlantEffects(sensor=Sensor(**SENSOR_NOISE), seed=_seed(rng)), "noise seed")


def _torque(nominal, rng, seed):
    eff = PlantEffects(actuator=Actuator(noise_std=TORQUE_NOISE), seed=_seed(rng))
    return Draw(None, eff, "noise seed")


def _saturation(nominal, rng, seed):
    lim = float(rng.uniform(*TORQUE_LIMIT))
    return Draw(None, PlantEffects(actuator=Actuator(torque_limit=lim)), f"limit {lim:.3f} N m")


def _delay(nominal, rng, seed, Ts=1e-3):
    k = int(rng.integers(DELAY_SAMPLES[0], DELAY_SAMPLES[1] + 1))
    return Draw(None, PlantEffects(actuator=Actuator(delay=k * Ts)), f"delay {k} ms")


#: perturbation: two pulses, the first in the first quarter of the window, the second
#: in its middle; each on both joints, of a random sign per joint
PULSE_AT = ((0.05, 0.25), (0.5, 0.75))  # fraction of the evaluation window
PULSE_DURATION = (0.02, 0.05)  # s
PULSE_AMPLITUDE = (0.5, 1.5)  # N m (magnitude)


def _perturbation(nominal, rng, seed):
    n = len(nominal.links)
    pulses = []
    for lo, hi in PULSE_AT:
        f = float(rng.uniform(lo, hi))
        dur = float(rng.uniform(*PULSE_DURATION))
        amp = rng.uniform(*PULSE_AMPLITUDE, n) * rng.choice((-1.0, 1.0), n)
        pulses.append((f, dur, tuple(float(x) for x in amp)))
    label = "; ".join(
        f"at {f:.3f} of the window, {1e3 * dur:.1f} ms, {np.round(amp, 3).tolist()} N m"
        for f, dur, amp in pulses
    )
    return Draw(None, None, label, tuple(pulses))


#: friction: Karnopp joint friction on every joint, Coulomb level per joint (N m) and the
#: stiction as a factor of it (a joint at rest holds up to F_s, then slips against F_c)
FRICTION_COULOMB = (0.05, 0.3)  # N m
STICTION_FACTOR = (1.0, 1.5)


def _friction(nominal, rng, seed):
    n = len(nominal.links)
    fc = rng.uniform(*FRICTION_COULOMB, n)
    fs = fc * rng.uniform(*STICTION_FACTOR, n)
    eff = PlantEffects(
        friction=Friction(coulomb=tuple(float(x) for x in fc), stiction=tuple(float(x) for x in fs))
    )
    label = f"Coulomb {np.round(fc, 3).tolist()} N m, stiction {np.round(fs, 3).tolist()} N m"
    return Draw(None, eff, label)


def _nominal(nominal, rng, seed):
    return Draw(None, None, "nominal")


_DRAWS = {
    "nominal": _nominal,
    "model": _model,
    "unmodelled": _unmodelled,
    "sensor_noise": _sensor,
    "torque_noise": _torque,
    "saturation": _saturation,
    "delay": _delay,
    "perturbation": _perturbation,
    "friction": _friction,
}

TESTS: dict[str, RobustnessTest] = {
    t.name: t
    for t in (
        RobustnessTest("nominal", "the design arm itself, no effects (deterministic: 1 run)", True),
        RobustnessTest(
            "model",
            "plant payload x U(0.5, 1.5), EI per link x U(0.8, 1.2), modal damping ratio per "
            "link U(0.005, 0.05); the controller stays designed on the nominal arm",
        ),
        RobustnessTest(
            "unmodelled",
            "plant with 3 modes per link (controllers designed on 2: spillover), modal "
            "damping ratio per link U(0.005, 0.05)",
        ),
        RobustnessTest(
            "sensor_noise",
            "white noise on the law's measurements: angles 1e-3 rad, rates 0.05 rad/s, "
            "modal deflections 2e-4 m (std), a new seed per draw",
        ),
        RobustnessTest(
            "torque_noise",
            f"white noise on the joint torques, std {TORQUE_NOISE} N m, a new seed per draw",
        ),
        RobustnessTest(
            "saturation",
            f"joint torque limit U{TORQUE_LIMIT} N m (both joints)",
        ),
        RobustnessTest(
            "delay",
            "actuator delay of 1-5 ms (whole samples at Ts = 1 ms, uniform)",
        ),
        RobustnessTest(
            "perturbation",
            f"two rectangular joint-torque pulses in the task's evaluation window (at "
            f"U{PULSE_AT[0]} and U{PULSE_AT[1]} of it), {1e3 * PULSE_DURATION[0]:.0f}-"
            f"{1e3 * PULSE_DURATION[1]:.0f} ms long, U{PULSE_AMPLITUDE} N m of a random sign "
            f"on each joint (flexarm.sim.TorqueDisturbance)",
        ),
        RobustnessTest(
            "friction",
            f"Karnopp joint friction on every joint: Coulomb U{FRICTION_COULOMB} N m per "
            f"joint, stiction U{STICTION_FACTOR} x Coulomb (flexarm.sim.effects.Friction; "
            f"viscous friction stays the arm's joint damping)",
        ),
    )
}

#: Tests of the issue that the benchmark leaves out, with the reason (none left).
LEFT_OUT: dict[str, str] = {}


def rng_for(seed: int, test: str, j: int) -> np.random.Generator:
    return np.random.default_rng([int(seed), list(TESTS).index(test), int(j)])
