"""Scan chaining, keyframes and the rejection fallbacks of regtr_core.inference.odometry."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from regtr_core.inference.odometry import ScanOdometry, apply_twist, relative_motion, twist_between

SEC = 1_000_000_000


def _step(dx=0.1, yaw_deg=2.0):
    t = np.eye(4)
    t[:3, :3] = Rotation.from_euler("z", yaw_deg, degrees=True).as_matrix()
    t[0, 3] = dx
    return t


def test_scan_to_scan_chaining():
    odo = ScanOdometry()
    s0 = odo.initialize(0, "c0")
    assert s0.status == "initial" and np.allclose(s0.pose, np.eye(4))
    expected = np.eye(4)
    for k in range(1, 6):
        st = odo.update(k * SEC, _step(), f"c{k}")
        expected = expected @ _step()
        assert st.status == "chained" and st.keyframe
        assert np.allclose(st.pose, expected)
        assert odo.reference.payload == f"c{k}"
    assert np.allclose(st.twist[0], 0.1) and np.allclose(st.twist[5], np.radians(2.0))


def test_keyframes_only_after_threshold():
    odo = ScanOdometry(keyframe_min_translation=0.25)
    odo.initialize(0, "k0")
    # relative poses are against the keyframe: motion grows 0.1, 0.2, 0.3
    for k in (1, 2):
        st = odo.update(k * SEC, _step(0.1 * k, 0.0), f"c{k}")
        assert not st.keyframe and odo.reference.payload == "k0"
    st = odo.update(3 * SEC, _step(0.3, 0.0), "c3")
    assert st.keyframe and odo.reference.payload == "c3"
    assert np.allclose(st.pose[0, 3], 0.3)
    st = odo.update(4 * SEC, _step(0.1, 0.0), "c4")
    assert np.allclose(st.pose[0, 3], 0.4)
    rot_odo = ScanOdometry(keyframe_min_rotation_deg=5.0)
    rot_odo.initialize(0, "k0")
    assert not rot_odo.update(SEC, _step(1.0, 4.0), "a").keyframe
    assert rot_odo.update(2 * SEC, _step(0.0, 5.5), "b").keyframe


def test_rejection_hold_never_chains():
    odo = ScanOdometry()
    odo.initialize(0, "c0")
    good = odo.update(SEC, _step(), "c1")
    held = odo.reject(2 * SEC)
    assert held.status == "held" and np.allclose(held.pose, good.pose) and np.allclose(held.twist, 0)
    assert odo.reference.payload == "c1"
    nxt = odo.update(3 * SEC, _step(), "c3")
    assert np.allclose(nxt.pose, good.pose @ _step())


def test_rejection_constant_velocity():
    odo = ScanOdometry(fallback="constant_velocity")
    odo.initialize(0, "c0")
    odo.update(SEC, _step(), "c1")
    second = odo.update(2 * SEC, _step(), "c2")
    pred = odo.reject(3 * SEC)
    assert pred.status == "predicted"
    assert np.allclose(pred.pose, second.pose @ _step(), atol=1e-9)
    pred2 = odo.reject(4 * SEC)  # prediction from the last chained scan, not from the prediction
    assert np.allclose(pred2.pose, second.pose @ _step() @ _step(), atol=1e-2)
    assert odo.reference.payload == "c2"


def test_constant_velocity_prediction_of_the_next_relative_pose():
    odo = ScanOdometry(keyframe_min_translation=0.25)
    assert odo.predict(SEC) is None  # nothing yet
    odo.initialize(0, "k0")
    assert odo.predict(SEC) is None  # no velocity before the first chained registration
    first = odo.update(SEC, _step(0.1, 0.0), "c1")  # 0.1 per second, below the keyframe threshold
    assert odo.predict(SEC) is None  # not after the last chained scan
    # against keyframe k0 (identity): the scan at 3 s is predicted 0.3 ahead
    np.testing.assert_allclose(odo.predict(3 * SEC), _step(0.3, 0.0), atol=1e-12)
    np.testing.assert_allclose(odo.predict(3 * SEC), np.linalg.inv(odo.reference.pose) @ apply_twist(
        first.pose, first.twist, 2.0), atol=1e-12)
    odo.reject(2 * SEC)  # a rejection keeps the velocity and the last chained scan
    np.testing.assert_allclose(odo.predict(3 * SEC), _step(0.3, 0.0), atol=1e-12)


def test_a_jump_is_chained_without_measuring_a_velocity_from_it():
    odo = ScanOdometry(keyframe_min_translation=0.25, fallback="constant_velocity")
    odo.initialize(0, "k0")
    odo.update(SEC, _step(0.1, 0.0), "c1")  # 0.1 per second, below the keyframe threshold
    jumped = odo.update(2 * SEC, _step(8.0, 90.0), "c2", jump=True)  # 8 m and 90 deg in a second: a relocalisation
    assert (jumped.status, jumped.keyframe) == ("relocalized", True) and odo.reference.payload == "c2"
    np.testing.assert_allclose(jumped.pose, _step(8.0, 90.0), atol=1e-12)  # chained from k0 like any step
    np.testing.assert_allclose(jumped.twist, [0.1, 0, 0, 0, 0, 0], atol=1e-12)  # the velocity before the jump
    # kept, applied from where the jump put the sensor (in its turned frame): not 8 m per second
    np.testing.assert_allclose(odo.predict(3 * SEC), _step(0.1, 0.0), atol=1e-12)
    predicted = odo.reject(3 * SEC)
    np.testing.assert_allclose(predicted.pose, jumped.pose @ _step(0.1, 0.0), atol=1e-12)
    after = odo.update(4 * SEC, _step(0.4, 0.0), "c4")  # the next step measures the velocity again
    np.testing.assert_allclose(after.twist[0], 0.2)  # 0.4 m in the 2 s since the jump


def test_twist_roundtrip_and_motion():
    tw = twist_between(np.eye(4), _step(0.2, 10.0), 2.0)
    assert np.allclose(apply_twist(np.eye(4), tw, 2.0), _step(0.2, 10.0))
    assert np.allclose(twist_between(np.eye(4), _step(), 0.0), 0)
    trans, rot = relative_motion(_step(0.3, 7.0))
    assert trans == pytest.approx(0.3) and rot == pytest.approx(7.0)


def test_invalid_use():
    with pytest.raises(ValueError):
        ScanOdometry(fallback="magic")
    with pytest.raises(ValueError):
        ScanOdometry(keyframe_min_translation=-1)
    odo = ScanOdometry()
    with pytest.raises(RuntimeError):
        odo.update(0, np.eye(4), None)
    with pytest.raises(RuntimeError):
        odo.reject(0)
    odo.initialize(0, None)
    odo.reset()
    assert odo.reference is None and odo.last is None


def test_covariance_accumulates_with_lever_arm():
    from regtr_core.inference.odometry import chain_covariance
    odo = ScanOdometry()
    odo.initialize(0, None)
    rel_cov = np.diag([1e-4, 1e-4, 1e-4, 1e-6, 1e-6, 1e-6])
    s1 = odo.update(SEC, _step(1.0, 0.0), None, rel_cov)
    assert np.allclose(s1.covariance, rel_cov)
    s2 = odo.update(2 * SEC, _step(1.0, 0.0), None, rel_cov)
    # rotation uncertainty of the first step moves the second position: yaw var * lever^2 on y
    assert s2.covariance[1, 1] == pytest.approx(2e-4 + 1e-6 * 1.0, rel=1e-6)
    assert s2.covariance[5, 5] == pytest.approx(2e-6)
    # Monte-Carlo check of the first-order propagation
    rng = np.random.default_rng(0)
    ref, rel = _step(0.5, 30.0), _step(2.0, 10.0)
    ref_cov = np.diag([1e-4, 2e-4, 3e-4, 1e-4, 2e-4, 3e-4])
    pred = chain_covariance(ref, ref_cov, rel, ref_cov)
    samples = []
    for _ in range(4000):
        e1, e2 = rng.multivariate_normal(np.zeros(6), ref_cov, 2)
        r = ref.copy(); r[:3, :3] = Rotation.from_rotvec(e1[3:]).as_matrix() @ r[:3, :3]; r[:3, 3] += e1[:3]
        q = rel.copy(); q[:3, :3] = Rotation.from_rotvec(e2[3:]).as_matrix() @ q[:3, :3]; q[:3, 3] += e2[:3]
        out = r @ q
        nominal = ref @ rel
        samples.append(np.concatenate([out[:3, 3] - nominal[:3, 3],
                                       Rotation.from_matrix(out[:3, :3] @ nominal[:3, :3].T).as_rotvec()]))
    emp = np.cov(np.array(samples).T)
    assert np.allclose(np.diag(emp), np.diag(pred), rtol=0.15)
