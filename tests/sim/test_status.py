"""One status vocabulary: flexarm.Status is a str enum that every result carries."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

import flexarm
from flexarm.sim import ClosedLoop, SimulationResult
from flexarm.status import RUN_STATUSES, SWEEP_STATUSES, Reason, Status


def test_status_is_a_str_with_one_word_each():
    assert [s.value for s in Status] == ["ok", "diverged", "error_limit", "invalid", "error"]
    for s in Status:
        assert isinstance(s, str) and s == s.value and str(s) == s.value
        assert f"{s}" == s.value and json.dumps(s) == f'"{s.value}"'
        assert Status(s.value) is s and hash(s) == hash(s.value)
    assert set(RUN_STATUSES) < set(SWEEP_STATUSES) <= set(Status)
    assert flexarm.Status is Status and flexarm.Reason is Reason
    with pytest.raises(ValueError, match=r"status must be one of 'ok', 'diverged'.*got 'fine'"):
        Status.of("fine")


def test_reasons_map_onto_the_two_run_statuses():
    assert Reason.OK.status is Status.OK
    assert {r.status for r in Reason if r != Reason.OK} == {Status.DIVERGED}


def test_the_old_reason_names_warn_and_still_resolve():
    with pytest.warns(DeprecationWarning, match=r"flexarm.status.Reason.MASS_NOT_PD"):
        old = Status.MASS_NOT_PD
    assert old is Reason.MASS_NOT_PD
    with pytest.raises(AttributeError, match="NOT_A_REASON"):
        Status.NOT_A_REASON  # noqa: B018
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert Status.OK == "ok"  # no warning for the members


def _loop(rigid2, max_state=1e6):
    from flexarm.control import ExternalTorque

    ctl = ExternalTorque(rigid2, sample_period=0.01)
    return ClosedLoop(rigid2, ctl, x0=np.zeros(2 * rigid2.N), max_state=max_state)


def test_results_carry_the_enum_and_files_the_word(rigid2, tmp_path):
    ok = _loop(rigid2).run(0.05)
    assert ok.status is Status.OK and ok.success
    lp = _loop(rigid2, max_state=10.0)
    lp.step(500, u=[2.0, -2.0])
    bad = lp.result()
    assert bad.status is Status.DIVERGED and not bad.success
    assert "diverged at t=" in bad.message and "max_state" in bad.message
    path = tmp_path / "r.npz"
    bad.save(path)
    back = SimulationResult.load(path)
    assert back.status is Status.DIVERGED and back.message == bad.message
    # a word given by hand is converted; anything else is refused
    names = ("time", "q", "qdot", "y", "y_ref", "ydot_ref", "u", "u_ex", "u_in", "f_d")
    kw = {k: getattr(ok, k) for k in names}
    assert SimulationResult(**kw, status="ok").status is Status.OK
    with pytest.raises(ValueError, match="must be 'ok' or 'diverged', got 'invalid'"):
        SimulationResult(**kw, status="invalid")


def test_closed_loop_step_returns_the_status(rigid2):
    lp = _loop(rigid2, max_state=10.0)
    assert lp.step(1, u=[2.0, -2.0]) is Status.OK and lp.status is Status.OK
    while lp.step(10, u=[2.0, -2.0]) is Status.OK:
        assert lp.time < 5.0
    assert lp.status is Status.DIVERGED and lp.status == "diverged"
    assert np.all(np.isfinite(lp.result().q))
