import numpy as np
import pytest

from b2h_robot.skeleton import rotations as R


def _random_aa(rng, shape, max_angle=np.pi):
    axis = rng.normal(size=shape + (3,))
    axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
    ang = rng.uniform(0, max_angle, size=shape + (1,))
    return axis * ang


@pytest.mark.parametrize("shape", [(), (5,), (4, 3), (2, 3, 7)])
def test_round_trips_any_batch_shape(shape):
    rng = np.random.default_rng(0)
    aa = _random_aa(rng, shape, max_angle=np.pi - 1e-3)
    m = R.aa_to_matrix(aa)
    assert m.shape == shape + (3, 3)
    np.testing.assert_allclose(m @ np.swapaxes(m, -1, -2), np.broadcast_to(np.eye(3), m.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(m), 1.0, atol=1e-12)
    np.testing.assert_allclose(R.matrix_to_aa(m), aa, atol=1e-9)
    np.testing.assert_allclose(R.quat_to_aa(R.aa_to_quat(aa)), aa, atol=1e-9)
    np.testing.assert_allclose(R.quat_to_matrix(R.matrix_to_quat(m)), m, atol=1e-12)
    np.testing.assert_allclose(R.sixd_to_matrix(R.matrix_to_6d(m)), m, atol=1e-12)
    np.testing.assert_allclose(R.sixd_to_aa(R.aa_to_6d(aa)), aa, atol=1e-9)


def test_identity():
    np.testing.assert_allclose(R.aa_to_matrix(np.zeros(3)), np.eye(3))
    np.testing.assert_allclose(R.aa_to_quat(np.zeros(3)), [0, 0, 0, 1])
    np.testing.assert_allclose(R.matrix_to_aa(np.eye(3)), np.zeros(3))
    np.testing.assert_allclose(R.matrix_to_6d(np.eye(3)), [1, 0, 0, 0, 1, 0])


def test_known_rotation_about_z():
    m = R.aa_to_matrix(np.array([0, 0, np.pi / 2]))
    np.testing.assert_allclose(m @ [1, 0, 0], [0, 1, 0], atol=1e-12)
    q = R.aa_to_quat(np.array([0, 0, np.pi / 2]))
    np.testing.assert_allclose(q, [0, 0, np.sin(np.pi / 4), np.cos(np.pi / 4)], atol=1e-12)


@pytest.mark.parametrize("angle", [0.0, 1e-12, 1e-9, 1e-6, 1e-4, 1e-3])
def test_tiny_angles(angle):
    aa = np.array([angle, -angle / 2, angle / 3])
    np.testing.assert_allclose(R.matrix_to_aa(R.aa_to_matrix(aa)), aa, atol=1e-12)
    np.testing.assert_allclose(R.quat_to_aa(R.aa_to_quat(aa)), aa, atol=1e-12)


@pytest.mark.parametrize("eps", [0.0, 1e-9, 1e-6, 1e-3])
def test_angles_near_pi(eps):
    axis = np.array([0.3, -0.5, 0.8])
    axis /= np.linalg.norm(axis)
    aa = axis * (np.pi - eps)
    back = R.matrix_to_aa(R.aa_to_matrix(aa))
    # at exactly pi, +axis and -axis are the same rotation
    np.testing.assert_allclose(R.aa_to_matrix(back), R.aa_to_matrix(aa), atol=1e-9)
    assert abs(np.linalg.norm(back) - (np.pi - eps)) < 1e-6


@pytest.mark.parametrize("order", ["XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"])
def test_euler_round_trip(order):
    rng = np.random.default_rng(1)
    ang = rng.uniform(-1.4, 1.4, size=(50, 3))
    m = R.euler_to_matrix(ang, order)
    np.testing.assert_allclose(R.matrix_to_euler(m, order), ang, atol=1e-9)


def test_euler_composes_intrinsically():
    ang = np.radians([30.0, 20.0, 10.0])
    m = R.euler_to_matrix(ang, "ZXY")
    expect = R.axis_rotation("Z", ang[0]) @ R.axis_rotation("X", ang[1]) @ R.axis_rotation("Y", ang[2])
    np.testing.assert_allclose(m, expect)


def test_sixd_accepts_non_orthonormal_input():
    m = R.sixd_to_matrix(np.array([2.0, 0, 0, 0.5, 3.0, 0]))
    np.testing.assert_allclose(m, np.eye(3), atol=1e-12)


def test_quat_multiply_matches_matrices():
    rng = np.random.default_rng(2)
    a, b = _random_aa(rng, (10,)), _random_aa(rng, (10,))
    q = R.quat_multiply(R.aa_to_quat(a), R.aa_to_quat(b))
    np.testing.assert_allclose(R.quat_to_matrix(q), R.aa_to_matrix(a) @ R.aa_to_matrix(b), atol=1e-12)


def test_slerp_endpoints_and_midpoint():
    a = np.array([0, 0, 0.0])
    b = np.array([0, 0, 1.0])
    np.testing.assert_allclose(R.aa_slerp(a, b, 0.0), a, atol=1e-12)
    np.testing.assert_allclose(R.aa_slerp(a, b, 1.0), b, atol=1e-12)
    np.testing.assert_allclose(R.aa_slerp(a, b, 0.5), [0, 0, 0.5], atol=1e-12)


@pytest.mark.parametrize(
    "fn,arg",
    [
        (R.aa_to_matrix, np.array([np.nan, 0, 0])),
        (R.matrix_to_aa, np.full((3, 3), np.inf)),
        (R.quat_to_aa, np.array([0, 0, np.nan, 1])),
        (R.sixd_to_matrix, np.array([1, 0, 0, 0, np.nan, 0])),
        (R.euler_to_matrix, (np.array([np.nan, 0, 0]), "XYZ")),
    ],
)
def test_non_finite_rejected(fn, arg):
    args = arg if isinstance(arg, tuple) else (arg,)
    with pytest.raises(ValueError, match="non-finite"):
        fn(*args)


def test_wrong_shape_rejected():
    with pytest.raises(ValueError, match="expected shape"):
        R.aa_to_matrix(np.zeros((4, 2)))
    with pytest.raises(ValueError, match="parallel"):
        R.sixd_to_matrix(np.array([1.0, 0, 0, 2.0, 0, 0]))


# -- the unchecked hot-path conversions against the public composition they replace -----------------


def _near_pi_sixd(rng, n):
    """6D of rotations within 1e-3 rad of pi about random axes and about each coordinate axis
    (matrix_to_quat's branches 0, 1 and 2: the largest diagonal term is not the trace)."""
    axes = np.concatenate([np.eye(3), rng.normal(size=(n - 3, 3))])
    axes /= np.linalg.norm(axes, axis=-1, keepdims=True)
    aa = axes * (np.pi - rng.uniform(0.0, 1e-3, (n, 1)))
    return R.matrix_to_6d(R.aa_to_matrix(aa))


@pytest.mark.parametrize("kind", ["random", "small", "near_pi", "mixed", "identity"])
def test_sixd_to_quat_is_matrix_to_quat_of_sixd_to_matrix_bit_for_bit(kind):
    rng = np.random.default_rng(7)
    d6 = {
        "random": lambda: rng.normal(size=(6, 2, 16, 6)),  # every branch, not orthonormal
        "small": lambda: np.tile([1.0, 0, 0, 0, 1, 0], (6, 2, 16, 1)) + rng.normal(0, 0.1, (6, 2, 16, 6)),
        "near_pi": lambda: _near_pi_sixd(rng, 192),
        "mixed": lambda: np.concatenate([np.tile([1.0, 0, 0, 0, 1, 0], (191, 1)), _near_pi_sixd(rng, 3)[:1]]),
        "identity": lambda: np.tile([1.0, 0, 0, 0, 1, 0], (5, 1)),
    }[kind]()
    want = R.matrix_to_quat(R.sixd_to_matrix(d6))
    for got in (R.sixd_to_quat(d6), R.finite_sixd_to_quat(np.asarray(d6, dtype=np.float64))):
        assert got.shape == d6.shape[:-1] + (4,) and got.flags.c_contiguous
        assert np.array_equal(got.view(np.uint64), want.view(np.uint64))
    d32 = np.asarray(d6, dtype=np.float32)  # the network's output widens exactly, as in the public function
    want32 = R.sixd_to_quat(d32)
    assert np.array_equal(R.finite_sixd_to_quat(d32).view(np.uint64), want32.view(np.uint64))
    assert np.all(want[..., 3] >= 0)
    if kind == "identity":
        assert np.array_equal(want, np.tile([0.0, 0, 0, 1], (5, 1)))


def test_sixd_to_quat_keeps_its_errors():
    with pytest.raises(ValueError, match=r"d6: 1 non-finite value\(s\)"):
        R.sixd_to_quat(np.array([1.0, 0, 0, 0, np.nan, 0]))
    with pytest.raises(ValueError, match="d6: expected shape"):
        R.sixd_to_quat(np.zeros((2, 5)))
    for fn in (R.sixd_to_quat, R.finite_sixd_to_quat):
        with pytest.raises(ValueError, match="first column has zero length"):
            fn(np.array([[0.0, 0, 0, 0, 1, 0]]))
        with pytest.raises(ValueError, match="parallel"):
            fn(np.array([[1.0, 0, 0, 2, 0, 0]]))


@pytest.mark.parametrize("scale", [1e-6, 0.3, 3.0, 10.0])
def test_finite_aa_to_matrix_is_the_rodrigues_formula_bit_for_bit(scale):
    rng = np.random.default_rng(3)
    aa = rng.normal(0, scale, (32, 6, 3))
    aa[0] = 0.0
    # the formula written out with the skew matrix assigned entry by entry
    k = np.zeros(aa.shape[:-1] + (3, 3))
    k[..., 0, 1], k[..., 0, 2], k[..., 1, 0] = -aa[..., 2], aa[..., 1], aa[..., 2]
    k[..., 1, 2], k[..., 2, 0], k[..., 2, 1] = -aa[..., 0], -aa[..., 1], aa[..., 0]
    theta = np.linalg.norm(aa, axis=-1)[..., None, None]
    small = theta < 1e-4
    th = np.where(small, 1.0, theta)
    a = np.where(small, 1.0 - theta**2 / 6.0, np.sin(th) / th)
    b = np.where(small, 0.5 - theta**2 / 24.0, (1.0 - np.cos(th)) / th**2)
    want = np.eye(3) + a * k + b * (k @ k)
    got = R.finite_aa_to_matrix(aa)
    assert np.array_equal(got, want)
    assert np.array_equal(R.aa_to_matrix(aa), got)
    np.testing.assert_allclose(got, R.quat_to_matrix(R.aa_to_quat(aa)), atol=1e-12)


def _awkward_quats(rng, n):
    """Unit quaternions with w < 0, tiny and near-pi angles, and the identity among random ones."""
    q = rng.normal(size=(n, 4))
    q[0] = [0.0, 0.0, 0.0, 1.0]
    q[1] = [1e-9, -2e-9, 0.0, 1.0]
    q[2] = [0.3, -0.2, 0.1, -0.9]
    q[3] = [1.0, 1e-9, 0.0, 1e-12]
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def test_python_float_conversions_agree_with_the_vectorised_hot_path():
    # the node's per-tick arm path (six rotations) runs these in Python floats: same formulas, same branches
    rng = np.random.default_rng(7)
    q = _awkward_quats(rng, 64)
    aa = np.array(R.unit_quats_to_aa_floats(q.tolist()))
    np.testing.assert_allclose(aa, R.unit_quat_to_aa(q), rtol=0, atol=1e-14)
    vecs = np.concatenate([rng.normal(size=(60, 3)) * 1.5, [[0, 0, 0], [1e-8, 0, 0], [0, 3.1, 0.2], [4.0, 0, 0]]])
    qq = np.array(R.finite_aa_to_quats_floats(vecs.tolist()))
    np.testing.assert_allclose(qq, R.finite_aa_to_quat(vecs), rtol=0, atol=1e-15)
    assert (qq[:, 3] >= 0).all()


@pytest.mark.parametrize("t", [0.0, 0.25, 0.5, 1.0])
def test_python_float_slerp_agrees_with_the_vectorised_hot_path(t):
    rng = np.random.default_rng(11)
    q0 = _awkward_quats(rng, 64)
    q1 = _awkward_quats(rng, 64)
    q1[5] = q0[5]  # the same rotation: the linear branch
    q1[6] = -q0[6]  # the same rotation with the other sign: the short way round
    q1[7] = q0[7] + 1e-9  # nearly the same
    q1 /= np.linalg.norm(q1, axis=-1, keepdims=True)
    got = np.array(R.unit_quats_slerp_floats(q0.tolist(), q1.tolist(), t))
    np.testing.assert_allclose(got, R.unit_quat_slerp(q0, q1, t), rtol=0, atol=1e-14)
    np.testing.assert_allclose(np.linalg.norm(got, axis=-1), 1.0, atol=1e-15)


def _slerp_plain(q0, q1, t):
    # the formula unit_quat_slerp computes with fewer numpy calls (its code before 2026-12-18)
    dot = np.add.reduce(q0 * q1, axis=-1, keepdims=True)
    neg = dot < 0
    if neg.any():
        q1 = np.where(neg, -q1, q1)
        dot = np.abs(dot)
    omega = np.arccos(np.minimum(dot, 1.0))
    so = np.sin(omega)
    lin = so < 1e-6
    if lin.any():
        w0 = np.where(lin, 1.0 - t, np.sin((1.0 - t) * omega) / np.where(lin, 1.0, so))
        w1 = np.where(lin, t, np.sin(t * omega) / np.where(lin, 1.0, so))
    else:
        w0 = np.sin((1.0 - t) * omega) / so
        w1 = np.sin(t * omega) / so
    out = w0 * q0 + w1 * q1
    out = out / np.sqrt(np.add.reduce(out * out, axis=-1, keepdims=True))
    neg = out[..., 3:4] < 0
    return np.where(neg, -out, out) if neg.any() else out


def _quat_to_aa_plain(q):
    q = np.where(q[..., 3:4] < 0, -q, q)
    v = q[..., :3]
    s = np.sqrt(np.add.reduce(v * v, axis=-1, keepdims=True))
    angle = 2.0 * np.arctan2(s, q[..., 3:4])
    small = s < 1e-6
    if not small.any():
        return v * (angle / s)
    return v * np.where(small, 2.0 / np.maximum(q[..., 3:4], 1e-8), angle / np.where(small, 1.0, s))


@pytest.mark.parametrize("case", ["random", "same_sign", "one_linear", "all_positive_w"])
def test_hot_path_slerp_and_quat_to_aa_are_the_plain_formulas_bit_for_bit(case):
    rng = np.random.default_rng(3)
    q0 = rng.normal(size=(2, 16, 4))
    q1 = q0 + rng.normal(scale=0.3, size=q0.shape)
    if case == "one_linear":
        q1[1, 3] = q0[1, 3]
    q0 /= np.linalg.norm(q0, axis=-1, keepdims=True)
    q1 /= np.linalg.norm(q1, axis=-1, keepdims=True)
    if case in ("same_sign", "all_positive_w"):
        q1 = np.where(np.sum(q0 * q1, axis=-1, keepdims=True) < 0, -q1, q1)
    if case == "all_positive_w":
        q0 = np.where(q0[..., 3:4] < 0, -q0, q0)
    for t in (0.0, 0.3, 0.5, 1.0):
        assert np.array_equal(R.unit_quat_slerp(q0, q1, t), _slerp_plain(q0, q1, t))
    ta = rng.uniform(size=(2, 1, 1))
    assert np.array_equal(R.unit_quat_slerp(q0, q1, ta), _slerp_plain(q0, q1, ta))
    qs = np.concatenate([q0, [[[0.0, 0.0, 0.0, 1.0]] * 16]]) if case == "one_linear" else q0
    assert np.array_equal(R.unit_quat_to_aa(qs), _quat_to_aa_plain(qs))
    assert R.unit_quat_slerp(q0[:0], q1[:0], 0.5).shape == (0, 16, 4)
    assert R.unit_quat_to_aa(q0[:0]).shape == (0, 16, 3)


def test_unit_quaternion_matrix_by_products_is_quat_to_matrix():
    rng = np.random.default_rng(9)
    q = _awkward_quats(rng, 200).reshape(50, 4, 4)
    got = R.finite_unit_quat_to_matrix(q)
    assert got.shape == (50, 4, 3, 3)
    np.testing.assert_allclose(got, R.quat_to_matrix(q), rtol=0, atol=2e-15)
    np.testing.assert_allclose(got @ np.swapaxes(got, -1, -2), np.broadcast_to(np.eye(3), got.shape), atol=1e-14)
