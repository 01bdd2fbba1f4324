"""The plants from Python: determinism per seed, refused commands, set A against its
transfer functions simulated here with numpy."""

import numpy as np
import pytest

import lbic


def _inputs(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    u = np.zeros((n, 4))
    u[:, 0] = 1500.0 * np.sin(np.linspace(0.0, 6.0, n)) + 300.0 * rng.standard_normal(n)
    u[:, 1] = np.clip(800.0 * rng.standard_normal(n), -1500.0, 1500.0)  # inside -6700..1800
    u[:, 2] = 600.0 * np.cos(np.linspace(0.0, 9.0, n))
    return u


def test_arm_sim_observation_shapes_and_units():
    arm = lbic.ArmSim(seed=0)
    o = arm.reset()
    assert o.t_ns == 0
    assert o.q_rad.shape == (4,) and o.dq_radps.shape == (4,) and o.pressures.shape == (4, 2)
    np.testing.assert_allclose(o.q_rad, arm.rest_q_rad, atol=1e-2)
    o = arm.step([500.0, 0.0, 0.0, 0.0])
    assert o.t_ns == 10_000_000 and o.t_s == pytest.approx(0.01)
    assert np.all(np.isfinite(o.q_rad)) and np.all(o.pressures > 0)
    assert arm.stats()["steps"] >= 1
    assert "sim" in arm.name


def test_arm_sim_is_deterministic_per_seed():
    u = _inputs(150, 1)

    def trace(seed):
        arm = lbic.ArmSim(seed=seed)
        arm.reset()
        return arm.run(u)

    a, b, c = trace(3), trace(3), trace(4)
    for k in ("t_ns", "q_rad", "dq_radps", "pressures"):
        np.testing.assert_array_equal(a[k], b[k])
    assert a["q_rad"].shape == (150, 4) and a["pressures"].shape == (150, 4, 2)
    assert not np.array_equal(a["q_rad"], c["q_rad"])
    # run() is step() in a loop
    arm = lbic.ArmSim(seed=3)
    arm.reset()
    q = np.array([arm.step(row).q_rad for row in u])
    np.testing.assert_array_equal(q, a["q_rad"])
    # the arm moved
    assert np.ptp(a["q_rad"][:, 0]) > 0.05


def test_nan_is_refused_with_lbic_error_and_changes_nothing():
    arm = lbic.ArmSim(seed=0)
    arm.reset()
    before = arm.step([100.0, 0.0, 0.0, 0.0])
    with pytest.raises(lbic.LbicError, match="DoF1"):
        arm.step([0.0, float("nan"), 0.0, 0.0])
    assert arm.stats()["refused"] == 1
    after = arm.step([100.0, 0.0, 0.0, 0.0])
    assert after.t_ns == before.t_ns + 10_000_000
    with pytest.raises(lbic.LbicError, match="row 2"):
        arm.run(np.array([[0.0] * 4, [0.0] * 4, [np.inf, 0, 0, 0]]))
    with pytest.raises(lbic.LbicError, match="shape"):
        arm.step([1.0, 2.0])
    assert issubclass(lbic.LbicError, Exception)


def _simulate(tf: lbic.TransferFunction, u: np.ndarray) -> np.ndarray:
    """y[k] (the output after step k, i.e. y_{k+1}) of
    y_k = -sum a_i y_{k-i} + sum_j b_j u_{k-1-nd-j}, from rest."""
    n = len(u)
    y = np.zeros(n + 1)
    a, b, nd = tf.den, tf.num, tf.delay
    for k in range(1, n + 1):
        acc = 0.0
        for i in range(1, len(a)):
            if k - i >= 0:
                acc -= a[i] * y[k - i]
        for j in range(len(b)):
            m = k - 1 - nd - j
            if m >= 0:
                acc += b[j] * u[m]
        y[k] = acc
    return y[1:]


@pytest.mark.parametrize("model_set", ["A", "B"])
def test_transfer_function_plant_matches_its_difference_equation(model_set):
    plant = lbic.TfPlant(model_set, seed=0, noise_std_rad=[0.0] * 4)
    rest = plant.reset().q_rad
    np.testing.assert_array_equal(rest, plant.rest_q_rad)
    u = _inputs(300, 2)
    out = plant.run(u)
    assert "dq_radps" not in out  # a transfer-function plant measures angles only
    assert plant.stats()["clipped"] == [0, 0, 0, 0]
    tfs = plant.models
    assert len(tfs) == 4 and all(t.den[0] == 1.0 for t in tfs)
    for d in range(4):
        np.testing.assert_allclose(out["q_rad"][:, d] - rest[d], _simulate(tfs[d], u[:, d]), rtol=1e-9, atol=1e-12)


def test_set_a_noise_is_seeded():
    u = _inputs(50, 3)

    def q(seed):
        p = lbic.TfPlant("A", seed=seed)
        p.reset()
        return p.run(u)["q_rad"]

    np.testing.assert_array_equal(q(5), q(5))
    diff = q(5) - q(6)
    assert 0 < np.std(diff) < 1e-3  # default noise 1e-4 rad per DoF
    with pytest.raises(lbic.LbicError, match="unknown"):
        lbic.TfPlant("C")
    with pytest.raises(lbic.LbicError, match="noise_std_rad"):
        lbic.TfPlant("A", noise_std_rad=[-1.0, 0.0, 0.0, 0.0])
