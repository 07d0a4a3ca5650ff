"""check_gains: the linearised sampled-data loop as a setup-time guard (guide §3.9 row 27)."""

import numpy as np
import pytest

from flexarm.errors import UnstableClosedLoopError
from flexarm.experiments.analysis import check_gains
from flexarm.experiments.runner import build
from flexarm.experiments.scenario import load_scenario


def _observer(name, **ov):
    setup = build(load_scenario(name, ov))
    return setup.arm, setup.controllers["observer"]


def test_literal_gains_rejected_with_the_spectral_radius():
    arm, ctrl = _observer("paper-case2")
    with pytest.raises(UnstableClosedLoopError, match=r"spectral radius 1\.\d+ >= 1 at Ts=0\.01 s"):
        check_gains(arm, ctrl, theta2_grid=[0.0, np.pi])


def test_feasible_gains_pass_and_report_rho():
    arm, ctrl = _observer("feasible-case2")
    rho = check_gains(arm, ctrl, theta2_grid=[0.0, np.pi])
    assert 0.99 < rho < 1.0


def test_sampling_too_slow_for_the_feasible_gains():
    # the same law at Ts = 5 ms: the analysis of the tuned scenarios found rho > 1
    arm, ctrl = _observer("feasible-case2", **{"sim.sample_period": 0.005})
    with pytest.raises(UnstableClosedLoopError, match=r"Ts=0\.005 s"):
        check_gains(arm, ctrl, theta2_grid=[0.0])
