"""The planner from Python: boundary conditions of an interception reference."""

import numpy as np
import pytest

import lbic

L1, L2, SHOULDER = 0.40, 0.38, np.array([0.0, 0.0, 1.21])


def _fk(q):
    r = L1 * np.sin(q[1]) + L2 * np.sin(q[1] + q[2])
    return SHOULDER + np.array([np.cos(q[0]) * r, np.sin(q[0]) * r, L1 * np.cos(q[1]) + L2 * np.cos(q[1] + q[2])])


def test_plan_boundary_conditions():
    target, t_hit = [0.65, 0.1, 1.07], 0.8
    ref = lbic.plan(target, t_hit)
    n = len(ref.t_s)
    assert ref.dt_s == pytest.approx(0.01) and ref.t_hit_s == pytest.approx(t_hit)
    for a in (ref.q_rad, ref.q_rel_rad, ref.dq_radps, ref.ddq_radps2, ref.cyl):
        assert a.shape == (n, 3)
    np.testing.assert_allclose(np.diff(ref.t_s), 0.01, atol=1e-12)
    # starts and ends at rest, at rest
    np.testing.assert_allclose(ref.q_rad[0], ref.rest_q_rad, atol=1e-9)
    np.testing.assert_allclose(ref.q_rad[-1], ref.rest_q_rad, atol=1e-6)
    np.testing.assert_allclose(ref.dq_radps[[0, -1]], 0.0, atol=1e-6)
    np.testing.assert_allclose(ref.q_rel_rad, ref.q_rad - ref.rest_q_rad, atol=1e-12)
    # at the hit: the end effector at the target, moving tangentially at 5 m/s
    k = int(round(t_hit / ref.dt_s))
    np.testing.assert_allclose(_fk(ref.q_rad[k]), target, atol=1e-3)
    theta, eta, _ = ref.cyl[k]
    assert eta * ref.dq_radps[k, 0] == pytest.approx(5.0, rel=1e-3)
    # a faster swing
    fast = lbic.plan(target, t_hit, speed=6.0)
    assert fast.cyl[k, 1] * fast.dq_radps[k, 0] == pytest.approx(6.0, rel=1e-3)


def test_unreachable_target_is_an_lbic_error():
    with pytest.raises(lbic.LbicError, match="cannot plan"):
        lbic.plan([3.0, 0.0, 1.2], 0.8)
    with pytest.raises(lbic.LbicError, match="finite"):
        lbic.plan([float("nan"), 0.0, 1.2], 0.8)
    with pytest.raises(lbic.LbicError, match="planner config"):
        lbic.plan([0.65, 0.1, 1.07], 0.8, config={"no_such_field": 1})
