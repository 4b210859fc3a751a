"""Property tests for ``hands_data.kinematics.rotations``.

Every expected value comes from scipy's ``Rotation`` or from matrices built by hand in this
file, never from the function under test. Hypothesis runs derandomised (same examples on every
run) with modest example counts.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation

from hands_data.kinematics.rotations import (
    EULER_ORDERS,
    axis_angle_rotmat,
    euler_to_rotmat,
    euler_to_unitquat,
    rot6d_to_rotmat,
    rotmat_to_euler,
    rotmat_to_rot6d,
    rotmat_to_unitquat,
    unitquat_canonical,
    unitquat_multiply,
    unitquat_to_euler,
    unitquat_to_rotmat,
)

PROPERTY = settings(
    derandomize=True,
    max_examples=25,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)
FEW = settings(PROPERTY, max_examples=10)

BATCH_SHAPES = [(), (5,), (2, 3, 4)]
DTYPES = [np.float32, np.float64]
ATOL = {np.float32: 2e-5, np.float64: 1e-12}
TAIT_BRYAN = [o for o in EULER_ORDERS if len(set(o)) == 3]
PROPER = [o for o in EULER_ORDERS if o[0] == o[2]]
ORDER_KINDS = [(o, e) for o in EULER_ORDERS for e in (False, True)]
ORDER_IDS = [f"{o}-{'extrinsic' if e else 'intrinsic'}" for o, e in ORDER_KINDS]


# --- oracles and helpers -------------------------------------------------------------------
def rx(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def ry(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rz(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


HAND = {"X": rx, "Y": ry, "Z": rz}


def hand_built(angles_deg: np.ndarray, order: str, extrinsic: bool) -> np.ndarray:
    """One rotation from three hand-built elementary matrices (column-vector convention)."""
    m = [HAND[ax](np.deg2rad(float(a))) for ax, a in zip(order, angles_deg, strict=True)]
    return m[2] @ m[1] @ m[0] if extrinsic else m[0] @ m[1] @ m[2]


def scipy_seq(order: str, extrinsic: bool) -> str:
    return order.lower() if extrinsic else order.upper()


def scipy_euler_to_rotmat(angles, order: str, extrinsic: bool, degrees: bool) -> np.ndarray:
    a = np.asarray(angles, dtype=np.float64)
    m = Rotation.from_euler(scipy_seq(order, extrinsic), a.reshape(-1, 3), degrees=degrees)
    return m.as_matrix().reshape(*a.shape[:-1], 3, 3)


def scipy_quat_to_rotmat(q) -> np.ndarray:
    q = np.asarray(q, dtype=np.float64)
    return Rotation.from_quat(q.reshape(-1, 4)).as_matrix().reshape(*q.shape[:-1], 3, 3)


def scipy_rotmat_to_quat(m) -> np.ndarray:
    m = np.asarray(m, dtype=np.float64)
    return Rotation.from_matrix(m.reshape(-1, 3, 3)).as_quat().reshape(*m.shape[:-2], 4)


def assert_unitquat_equal(actual, desired, *, atol: float) -> None:
    """Quaternions ``(..., 4)`` xyzw describe the same rotations: each equals ``q`` or ``-q``.

    The sign is chosen per quaternion (flipping only some components is not an equivalence).
    ``actual`` must be unit; ``desired`` is normalised first.
    """
    a = np.asarray(actual, dtype=np.float64)
    d = np.asarray(desired, dtype=np.float64)
    assert a.shape == d.shape, f"shapes differ: {a.shape} != {d.shape}"
    assert a.shape[-1:] == (4,), f"not quaternions: shape {a.shape}"
    np.testing.assert_allclose(np.linalg.norm(a, axis=-1), 1.0, atol=atol, err_msg="not unit")
    d = d / np.linalg.norm(d, axis=-1, keepdims=True)
    err = np.minimum(np.abs(a - d).max(axis=-1), np.abs(a + d).max(axis=-1))
    worst = float(err.max(initial=0.0))
    assert worst <= atol, f"quaternions differ by {worst:.3g} (up to sign), atol {atol:.3g}"


def assert_proper_rotation(m, *, atol: float) -> None:
    m = np.asarray(m, dtype=np.float64)
    eye = np.broadcast_to(np.eye(3), m.shape)
    np.testing.assert_allclose(
        np.swapaxes(m, -1, -2) @ m, eye, atol=atol, err_msg="not orthonormal"
    )
    np.testing.assert_allclose(np.linalg.det(m), 1.0, atol=atol, err_msg="det is not +1")


def gram_schmidt_oracle(d6: np.ndarray) -> np.ndarray:
    """Gram-Schmidt of the two columns via a QR factorisation (signs fixed to diag(R) > 0)."""
    d6 = np.asarray(d6, dtype=np.float64)
    cols = np.stack([d6[..., 0:3], d6[..., 3:6]], axis=-1)  # (..., 3, 2)
    q, r = np.linalg.qr(cols)
    q = q * np.sign(np.diagonal(r, axis1=-2, axis2=-1))[..., None, :]
    return np.concatenate([q, np.cross(q[..., 0], q[..., 1])[..., None]], axis=-1)


# --- strategies ----------------------------------------------------------------------------
batch_shapes = st.sampled_from(BATCH_SHAPES)


@st.composite
def euler_angles(draw, limit: float = 720.0, shape=None) -> np.ndarray:
    """Degrees, any batch shape, including large angles (periodicity) and exact zeros."""
    shape = draw(batch_shapes) if shape is None else shape
    return draw(arrays(np.float64, (*shape, 3), elements=st.floats(-limit, limit)))


@st.composite
def quaternions(draw, shape=None) -> np.ndarray:
    """Non-unit quaternions xyzw with components in [-1, 1]; zeros and ±1 give 180° turns."""
    shape = draw(batch_shapes) if shape is None else shape
    q = draw(arrays(np.float64, (*shape, 4), elements=st.floats(-1, 1)))
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    q = np.where(n < 0.1, np.array([0.3, -0.2, 0.1, 0.9]), q)  # keep the example, not a filter
    return q


@st.composite
def rotmats(draw, shape=None) -> np.ndarray:
    return scipy_quat_to_rotmat(draw(quaternions(shape=shape)))


# --- the helper itself ---------------------------------------------------------------------
def test_assert_unitquat_equal_accepts_sign_and_rejects_other_rotations() -> None:
    q = np.array([[0.1, -0.5, 0.3, 0.8], [0.0, 0.0, 1.0, 0.0]])
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    assert_unitquat_equal(q, q, atol=1e-12)
    assert_unitquat_equal(q, -q, atol=1e-12)
    assert_unitquat_equal(q, q * np.array([[1.0], [-1.0]]), atol=1e-12)  # per-quaternion sign
    partly_flipped = q * np.array([-1.0, -1.0, 1.0, 1.0])
    with pytest.raises(AssertionError, match="up to sign"):
        assert_unitquat_equal(q, partly_flipped, atol=1e-6)
    with pytest.raises(AssertionError, match="not unit"):
        assert_unitquat_equal(2 * q, q, atol=1e-6)


# --- euler -> rotmat -----------------------------------------------------------------------
@pytest.mark.parametrize(("order", "extrinsic"), ORDER_KINDS, ids=ORDER_IDS)
@PROPERTY
@given(angles=euler_angles(), degrees=st.booleans())
def test_euler_to_rotmat_matches_scipy(order, extrinsic, angles, degrees) -> None:
    a = angles if degrees else np.deg2rad(angles)
    got = euler_to_rotmat(a, order, extrinsic=extrinsic, degrees=degrees)
    assert got.shape == (*angles.shape[:-1], 3, 3)
    assert got.dtype == np.float64
    want = scipy_euler_to_rotmat(a, order, extrinsic, degrees)
    np.testing.assert_allclose(got, want, atol=1e-12)


@pytest.mark.parametrize(("order", "extrinsic"), ORDER_KINDS, ids=ORDER_IDS)
def test_euler_to_rotmat_matches_hand_built_products(order, extrinsic) -> None:
    rng = np.random.default_rng(7)
    angles = rng.uniform(-180, 180, (6, 3))
    got = euler_to_rotmat(angles, order, extrinsic=extrinsic)
    for g, a in zip(got, angles, strict=True):
        np.testing.assert_allclose(g, hand_built(a, order, extrinsic), atol=1e-12)


@PROPERTY
@given(angles=euler_angles(limit=360.0))
def test_bvh_zxy_is_intrinsic_rz_rx_ry(angles) -> None:
    """BVH ``Zrotation Xrotation Yrotation`` with channel values (z, x, y): R = Rz Rx Ry."""
    got = euler_to_rotmat(angles, "ZXY", extrinsic=False)
    flat = angles.reshape(-1, 3)
    want = np.stack([rz(np.deg2rad(z)) @ rx(np.deg2rad(x)) @ ry(np.deg2rad(y)) for z, x, y in flat])
    np.testing.assert_allclose(got.reshape(-1, 3, 3), want, atol=1e-12)


def test_euler_known_matrix_acts_on_column_vectors() -> None:
    # 90 degrees about Z takes +X to +Y when applied to a column vector: R @ e_x = e_y.
    r = euler_to_rotmat([90.0, 0.0, 0.0], "ZXY", extrinsic=False)
    np.testing.assert_allclose(r, [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-15)
    np.testing.assert_allclose(r @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-15)
    # Intrinsic and extrinsic differ: Rz(90) Rx(90) vs Rx(90) Rz(90).
    intr = euler_to_rotmat([90.0, 90.0, 0.0], "ZXY", extrinsic=False)
    extr = euler_to_rotmat([90.0, 90.0, 0.0], "ZXY", extrinsic=True)
    np.testing.assert_allclose(intr, [[0, 0, 1], [1, 0, 0], [0, 1, 0]], atol=1e-15)
    np.testing.assert_allclose(extr, [[0, -1, 0], [0, 0, -1], [1, 0, 0]], atol=1e-15)


def test_euler_order_is_case_insensitive_and_extrinsic_is_only_the_keyword() -> None:
    a = np.array([10.0, -20.0, 30.0])
    np.testing.assert_array_equal(
        euler_to_rotmat(a, "zxy", extrinsic=False), euler_to_rotmat(a, "ZXY", extrinsic=False)
    )
    np.testing.assert_allclose(
        euler_to_rotmat(a, "zxy", extrinsic=False), hand_built(a, "ZXY", False), atol=1e-12
    )


@pytest.mark.parametrize("axis", ["X", "Y", "Z", "x"])
def test_axis_angle_rotmat_matches_hand_built(axis) -> None:
    angles = np.array([[-2.0, 0.0], [0.5, 3.0]])
    got = axis_angle_rotmat(axis, angles)
    assert got.shape == (2, 2, 3, 3)
    want = np.array([[HAND[axis.upper()](a) for a in row] for row in angles])
    np.testing.assert_allclose(got, want, atol=1e-15)


def test_euler_to_rotmat_across_block_boundaries_and_views() -> None:
    """Inputs larger than one internal block, non-contiguous, and integer all agree with scipy."""
    rng = np.random.default_rng(3)
    big = rng.uniform(-360, 360, (3, 4099, 3))
    for order, extrinsic in [("ZXY", False), ("XZX", True)]:
        np.testing.assert_allclose(
            euler_to_rotmat(big, order, extrinsic=extrinsic),
            scipy_euler_to_rotmat(big, order, extrinsic, True),
            atol=1e-12,
        )
    view = np.asfortranarray(big)[:, ::3]
    np.testing.assert_allclose(
        euler_to_rotmat(view, "YXZ", extrinsic=False),
        scipy_euler_to_rotmat(view, "YXZ", False, True),
        atol=1e-12,
    )
    ints = np.array([[90, 0, -45], [180, 30, 270]])
    got = euler_to_rotmat(ints, "XYZ", extrinsic=True)
    assert got.dtype == np.float64
    np.testing.assert_allclose(got, scipy_euler_to_rotmat(ints, "XYZ", True, True), atol=1e-12)
    assert euler_to_rotmat(np.zeros((0, 3)), "XYZ", extrinsic=False).shape == (0, 3, 3)


def test_matrix_conversions_across_block_boundaries() -> None:
    """Batches larger than one internal block agree with scipy everywhere, locked ones too."""
    rng = np.random.default_rng(23)
    m = scipy_quat_to_rotmat(rng.normal(size=(9001, 4)))
    locked = scipy_euler_to_rotmat(
        np.stack([rng.uniform(-170, 170, 9001), np.full(9001, 90.0), np.zeros(9001)], -1),
        "ZXY",
        False,
        True,
    )
    m[1::2] = locked[1::2]
    assert_unitquat_equal(rotmat_to_unitquat(m), scipy_rotmat_to_quat(m), atol=1e-12)
    for extrinsic in (False, True):
        e = rotmat_to_euler(m, "ZXY", extrinsic=extrinsic)
        np.testing.assert_allclose(scipy_euler_to_rotmat(e, "ZXY", extrinsic, True), m, atol=1e-12)
    np.testing.assert_array_equal(rotmat_to_euler(m, "ZXY", extrinsic=False)[1::2, 2], 0.0)


# --- euler <-> rotmat round trips ----------------------------------------------------------
def _euler_ranges_ok(e: np.ndarray, order: str, degrees: bool) -> None:
    half = 180.0 if degrees else np.pi
    slack = 1e-9 * half
    assert np.all(np.abs(e[..., 0]) <= half + slack)
    assert np.all(np.abs(e[..., 2]) <= half + slack)
    if order[0] == order[2]:
        assert np.all((e[..., 1] >= -slack) & (e[..., 1] <= half + slack))
    else:
        assert np.all(np.abs(e[..., 1]) <= half / 2 + slack)


@pytest.mark.parametrize(("order", "extrinsic"), ORDER_KINDS, ids=ORDER_IDS)
@PROPERTY
@given(angles=euler_angles(), degrees=st.booleans())
def test_euler_rotmat_euler_rotmat_round_trip(order, extrinsic, angles, degrees) -> None:
    a = angles if degrees else np.deg2rad(angles)
    m0 = scipy_euler_to_rotmat(a, order, extrinsic, degrees)
    e = rotmat_to_euler(m0, order, extrinsic=extrinsic, degrees=degrees)
    assert e.shape == angles.shape
    _euler_ranges_ok(e, order, degrees)
    np.testing.assert_allclose(scipy_euler_to_rotmat(e, order, extrinsic, degrees), m0, atol=1e-12)
    m1 = euler_to_rotmat(e, order, extrinsic=extrinsic, degrees=degrees)
    np.testing.assert_allclose(m1, m0, atol=1e-12)


@pytest.mark.parametrize(("order", "extrinsic"), ORDER_KINDS, ids=ORDER_IDS)
@FEW
@given(
    outer=arrays(np.float64, (8, 2), elements=st.floats(-180, 180)),
    delta=st.sampled_from([0.0, 1e-15, 1e-12, -1e-9, 1e-7, -2e-7, 1e-5, 1e-3]),
    lock=st.sampled_from([0, 1]),
)
def test_round_trip_near_gimbal_lock(order, extrinsic, outer, delta, lock) -> None:
    """Middle angle at (or a hair from) +-90 (Tait-Bryan) or 0/180 (proper): the angles are not
    unique there, the rotation must still survive the round trip."""
    if order[0] == order[2]:
        middle = (0.0, 180.0)[lock] + (abs(delta) if lock == 0 else -abs(delta))
    else:
        middle = (90.0, -90.0)[lock] + delta
    angles = np.stack([outer[:, 0], np.full(8, middle), outer[:, 1]], axis=-1)
    m0 = scipy_euler_to_rotmat(angles, order, extrinsic, True)
    e = rotmat_to_euler(m0, order, extrinsic=extrinsic)
    assert np.all(np.isfinite(e))
    _euler_ranges_ok(e, order, True)
    m1 = euler_to_rotmat(e, order, extrinsic=extrinsic)
    np.testing.assert_allclose(m1, m0, atol=1e-12)
    np.testing.assert_allclose(scipy_euler_to_rotmat(e, order, extrinsic, True), m0, atol=1e-12)


@pytest.mark.parametrize(("order", "extrinsic"), ORDER_KINDS, ids=ORDER_IDS)
def test_rotmat_to_euler_angles_equal_scipy(order, extrinsic) -> None:
    """Away from gimbal lock the angles are unique in their ranges: they equal scipy's. At exact
    lock both put the free angle into the first one and return 0 as the third."""
    rng = np.random.default_rng(17)
    m = scipy_quat_to_rotmat(rng.normal(size=(300, 4)))
    seq = scipy_seq(order, extrinsic)
    got = rotmat_to_euler(m, order, extrinsic=extrinsic, degrees=False)
    want = Rotation.from_matrix(m).as_euler(seq)
    np.testing.assert_allclose(np.angle(np.exp(1j * (got - want))), 0.0, atol=1e-12)
    middle = 0.0 if order[0] == order[2] else 90.0
    locked = np.stack(
        [rng.uniform(-170, 170, 20), np.full(20, middle), rng.uniform(-170, 170, 20)], -1
    )
    m = scipy_euler_to_rotmat(locked, order, extrinsic, True)
    got = rotmat_to_euler(m, order, extrinsic=extrinsic)
    np.testing.assert_array_equal(got[:, 2], 0.0)
    with pytest.warns(UserWarning, match="[Gg]imbal"):
        want = Rotation.from_matrix(m).as_euler(seq, degrees=True)
    np.testing.assert_allclose(got, want, atol=1e-9)


@pytest.mark.parametrize(("order", "extrinsic"), [("ZXY", False), ("zyz", True), ("XZY", True)])
@FEW
@given(q=quaternions())
def test_unitquat_euler_conversions_match_scipy(order, extrinsic, q) -> None:
    e = unitquat_to_euler(q, order, extrinsic=extrinsic)
    np.testing.assert_allclose(
        scipy_euler_to_rotmat(e, order, extrinsic, True), scipy_quat_to_rotmat(q), atol=1e-10
    )
    got = euler_to_unitquat(e, order, extrinsic=extrinsic)
    assert np.all(got[..., 3] >= 0)
    assert_unitquat_equal(got, q, atol=1e-10)


# --- rotmat <-> unitquat -------------------------------------------------------------------
@PROPERTY
@given(q=quaternions())
def test_rotmat_to_unitquat_matches_scipy_xyzw(q) -> None:
    m = scipy_quat_to_rotmat(q)
    got = rotmat_to_unitquat(m)
    assert got.shape == q.shape
    assert np.all(got[..., 3] >= 0)
    assert_unitquat_equal(got, scipy_rotmat_to_quat(m), atol=1e-12)
    assert_unitquat_equal(got, q, atol=1e-12)


@PROPERTY
@given(q=quaternions())
def test_unitquat_to_rotmat_matches_scipy(q) -> None:
    got = unitquat_to_rotmat(q)  # q is not unit: it is normalised
    assert got.shape == (*q.shape[:-1], 3, 3)
    np.testing.assert_allclose(got, scipy_quat_to_rotmat(q), atol=1e-12)
    assert_unitquat_equal(rotmat_to_unitquat(got), q, atol=1e-12)


def test_unitquat_layout_is_xyzw() -> None:
    s = np.sqrt(0.5)
    q = rotmat_to_unitquat(rz(np.pi / 2))
    np.testing.assert_allclose(q, [0.0, 0.0, s, s], atol=1e-15)  # wxyz would be [s, 0, 0, s]
    np.testing.assert_allclose(unitquat_to_rotmat([s, 0.0, 0.0, s]), rx(np.pi / 2), atol=1e-15)
    np.testing.assert_allclose(rotmat_to_unitquat(np.eye(3)), [0.0, 0.0, 0.0, 1.0])


@pytest.mark.parametrize("axis", ["X", "Y", "Z"])
@pytest.mark.parametrize("angle_deg", [0.0, 10.0, 119.0, 121.0, 170.0, 179.9999, 180.0, -180.0])
def test_rotmat_to_unitquat_every_branch(axis, angle_deg) -> None:
    """Small turns take the w branch; turns near 180 degrees the x, y or z branch."""
    rng = np.random.default_rng(11)
    tilt = Rotation.from_rotvec(rng.normal(scale=1e-3, size=3)).as_matrix()
    m = np.stack([HAND[axis](np.deg2rad(angle_deg)), tilt @ HAND[axis](np.deg2rad(angle_deg))])
    got = rotmat_to_unitquat(m)
    assert np.all(got[..., 3] >= 0)
    assert_unitquat_equal(got, scipy_rotmat_to_quat(m), atol=1e-12)


# --- rotmat <-> rot6d ----------------------------------------------------------------------
def test_rot6d_is_first_two_columns() -> None:
    # Columns (0,1,0) and (-1,0,0); a row layout (PyTorch3D) would give (0,-1,0, 1,0,0).
    m = rz(np.pi / 2)
    np.testing.assert_allclose(rotmat_to_rot6d(m), [0, 1, 0, -1, 0, 0], atol=1e-15)
    generic = scipy_euler_to_rotmat([20.0, -35.0, 50.0], "XYZ", False, True)
    np.testing.assert_array_equal(
        rotmat_to_rot6d(generic), np.concatenate([generic[:, 0], generic[:, 1]])
    )
    assert not np.allclose(rotmat_to_rot6d(generic), np.concatenate([generic[0], generic[1]]))
    np.testing.assert_allclose(rot6d_to_rotmat([0, 1, 0, -1, 0, 0]), m, atol=1e-15)


@PROPERTY
@given(m=rotmats())
def test_rot6d_round_trip(m) -> None:
    d = rotmat_to_rot6d(m)
    assert d.shape == (*m.shape[:-2], 6)
    np.testing.assert_array_equal(d[..., :3], m[..., :, 0])
    np.testing.assert_array_equal(d[..., 3:], m[..., :, 1])
    np.testing.assert_allclose(rot6d_to_rotmat(d), m, atol=1e-12)


@PROPERTY
@given(
    m=rotmats(),
    noise=arrays(np.float64, 6, elements=st.floats(-0.3, 0.3)),
    scale=st.floats(0.01, 100.0),
)
def test_rot6d_decode_of_perturbed_input_is_gram_schmidt(m, noise, scale) -> None:
    d = scale * (rotmat_to_rot6d(m) + noise)
    got = rot6d_to_rotmat(d)
    assert_proper_rotation(got, atol=1e-12)
    np.testing.assert_allclose(got, gram_schmidt_oracle(d), atol=1e-10)


@PROPERTY
@given(d=arrays(np.float64, (7, 6), elements=st.floats(-10, 10)))
def test_rot6d_decode_of_arbitrary_input_is_proper(d) -> None:
    a1, a2 = d[:, :3], d[:, 3:]
    sin = np.linalg.norm(np.cross(a1, a2), axis=-1)
    n1, n2 = np.linalg.norm(a1, axis=-1), np.linalg.norm(a2, axis=-1)
    ok = (n1 > 1e-3) & (n2 > 1e-3) & (sin > 1e-3 * n1 * n2)
    d = d[ok]
    got = rot6d_to_rotmat(d)
    assert_proper_rotation(got, atol=1e-12)
    np.testing.assert_allclose(got, gram_schmidt_oracle(d), atol=1e-9)


@pytest.mark.parametrize("dtype", DTYPES)
def test_rot6d_nearly_parallel_columns_still_orthonormal(dtype) -> None:
    a1 = np.array([1.0, 2.0, 3.0])
    a2 = a1 + np.array([1e-4, -2e-4, 0.5e-4])
    got = rot6d_to_rotmat(np.concatenate([a1, a2]).astype(dtype))
    assert got.dtype == dtype
    assert_proper_rotation(got, atol=ATOL[dtype])


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize(
    ("d6", "message"),
    [
        ([0, 0, 0, 0, 1, 0], "first column has zero length"),
        ([1, 2, 3, 2, 4, 6], "parallel"),
        ([1, 2, 3, -0.5, -1, -1.5], "parallel"),
        ([1, 0, 0, 0, 0, 0], "parallel"),
    ],
)
def test_rot6d_degenerate_raises(d6, message, dtype) -> None:
    batch = np.array([[0, 1, 0, -1, 0, 0], d6], dtype=dtype)
    with pytest.raises(ValueError, match=message):
        rot6d_to_rotmat(batch)


# --- quaternion algebra --------------------------------------------------------------------
@PROPERTY
@given(qa=quaternions(), qb=quaternions())
def test_unitquat_multiply_is_matrix_product(qa, qb) -> None:
    qa = qa / np.linalg.norm(qa, axis=-1, keepdims=True)
    qb = qb / np.linalg.norm(qb, axis=-1, keepdims=True)
    if qa.shape != qb.shape:
        qb = qb.reshape(-1, 4)[0]  # broadcast a single quaternion against the batch
    got = unitquat_multiply(qa, qb)
    assert got.shape == np.broadcast_shapes(qa.shape, qb.shape)
    np.testing.assert_allclose(np.linalg.norm(got, axis=-1), 1.0, atol=1e-12)
    want = scipy_quat_to_rotmat(qa) @ scipy_quat_to_rotmat(qb)
    np.testing.assert_allclose(scipy_quat_to_rotmat(got), want, atol=1e-12)


def test_unitquat_multiply_known_values() -> None:
    s = np.sqrt(0.5)
    qz, qx = [0, 0, s, s], [s, 0, 0, s]
    # Rz(90) after Rx(90) = Rz @ Rx.
    np.testing.assert_allclose(
        unitquat_to_rotmat(unitquat_multiply(qz, qx)), rz(np.pi / 2) @ rx(np.pi / 2), atol=1e-15
    )
    np.testing.assert_allclose(unitquat_multiply(qz, [0, 0, 0, 1]), qz)


@PROPERTY
@given(q=quaternions())
def test_unitquat_canonical_makes_w_non_negative(q) -> None:
    got = unitquat_canonical(q)
    assert got.shape == q.shape
    assert np.all(got[..., 3] >= 0)
    flip = (q[..., 3] < 0)[..., None]
    np.testing.assert_array_equal(got, np.where(flip, -q, q))


def test_unitquat_canonical_flips_all_four_components() -> None:
    np.testing.assert_array_equal(
        unitquat_canonical([0.1, -0.2, 0.3, -0.9]), [-0.1, 0.2, -0.3, 0.9]
    )
    np.testing.assert_array_equal(unitquat_canonical([0.1, -0.2, 0.3, 0.9]), [0.1, -0.2, 0.3, 0.9])


# --- batch shapes and dtypes ---------------------------------------------------------------
@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("shape", BATCH_SHAPES, ids=str)
def test_batch_shapes_and_dtypes(shape, dtype) -> None:
    rng = np.random.default_rng(5)
    atol = ATOL[dtype]
    angles = rng.uniform(-180, 180, (*shape, 3)).astype(dtype)
    q = rng.normal(size=(*shape, 4)).astype(dtype)
    m = scipy_quat_to_rotmat(q).astype(dtype)
    d6 = (rng.normal(size=(*shape, 6))).astype(dtype)

    def check(got, want_shape, want=None, tol=atol):
        assert got.shape == want_shape
        assert got.dtype == dtype, f"dtype {got.dtype}, expected {np.dtype(dtype)}"
        if want is not None:
            np.testing.assert_allclose(got, want, atol=tol)

    for order, extrinsic in [("ZXY", False), ("YZY", True)]:
        check(
            euler_to_rotmat(angles, order, extrinsic=extrinsic),
            (*shape, 3, 3),
            scipy_euler_to_rotmat(angles, order, extrinsic, True),
        )
        check(
            euler_to_rotmat(np.deg2rad(angles), order, extrinsic=extrinsic, degrees=False),
            (*shape, 3, 3),
            scipy_euler_to_rotmat(np.deg2rad(angles), order, extrinsic, False),
        )
        e = rotmat_to_euler(m, order, extrinsic=extrinsic)
        check(e, (*shape, 3))
        np.testing.assert_allclose(scipy_euler_to_rotmat(e, order, extrinsic, True), m, atol=atol)
        eq = euler_to_unitquat(angles, order, extrinsic=extrinsic)
        check(eq, (*shape, 4))
        assert_unitquat_equal(
            eq,
            scipy_rotmat_to_quat(scipy_euler_to_rotmat(angles, order, extrinsic, True)),
            atol=atol,
        )
        check(unitquat_to_euler(q, order, extrinsic=extrinsic), (*shape, 3))

    uq = rotmat_to_unitquat(m)
    check(uq, (*shape, 4))
    assert_unitquat_equal(uq, q, atol=atol)
    check(unitquat_to_rotmat(q), (*shape, 3, 3), scipy_quat_to_rotmat(q))
    check(rotmat_to_rot6d(m), (*shape, 6))
    check(rot6d_to_rotmat(d6), (*shape, 3, 3), gram_schmidt_oracle(d6), tol=10 * atol)
    check(unitquat_canonical(q), (*shape, 4))
    qn = q / np.linalg.norm(q, axis=-1, keepdims=True)
    prod = unitquat_multiply(qn, qn)
    check(prod, (*shape, 4))
    np.testing.assert_allclose(
        scipy_quat_to_rotmat(prod), scipy_quat_to_rotmat(q) @ scipy_quat_to_rotmat(q), atol=atol
    )
    check(axis_angle_rotmat("Y", np.deg2rad(angles[..., 0])), (*shape, 3, 3))


# --- errors --------------------------------------------------------------------------------
@pytest.mark.parametrize("order", ["XYY", "XXY", "ABC", "XY", "XYZX", "", "Zrotation"])
def test_unknown_euler_order_raises(order) -> None:
    with pytest.raises(ValueError, match="Euler order must be one of"):
        euler_to_rotmat([0.0, 0.0, 0.0], order, extrinsic=False)
    with pytest.raises(ValueError, match="Euler order must be one of"):
        rotmat_to_euler(np.eye(3), order, extrinsic=True)
    with pytest.raises(ValueError, match="Euler order must be one of"):
        euler_to_unitquat([0.0, 0.0, 0.0], order, extrinsic=False)
    with pytest.raises(ValueError, match="Euler order must be one of"):
        unitquat_to_euler([0.0, 0.0, 0.0, 1.0], order, extrinsic=False)


def test_non_string_order_raises_value_error() -> None:
    with pytest.raises(ValueError, match="Euler order must be one of"):
        euler_to_rotmat([0.0, 0.0, 0.0], None, extrinsic=False)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (
            lambda: euler_to_rotmat(np.zeros(4), "XYZ", extrinsic=False),
            r"angles must have shape \(\.\.\., 3\)",
        ),
        (
            lambda: euler_to_rotmat(np.zeros((3, 2)), "XYZ", extrinsic=False),
            r"angles must have shape",
        ),
        (lambda: euler_to_unitquat(np.zeros(2), "XYZ", extrinsic=False), r"angles must have shape"),
        (
            lambda: rotmat_to_euler(np.zeros((3, 4)), "XYZ", extrinsic=False),
            r"rotmat must have shape \(\.\.\., 3, 3\)",
        ),
        (lambda: rotmat_to_unitquat(np.zeros((4, 3))), r"rotmat must have shape \(\.\.\., 3, 3\)"),
        (lambda: rotmat_to_unitquat(np.zeros(9)), r"rotmat must have shape"),
        (lambda: rotmat_to_rot6d(np.zeros((2, 6))), r"rotmat must have shape"),
        (lambda: unitquat_to_rotmat(np.zeros(3)), r"quaternions must have shape \(\.\.\., 4\)"),
        (
            lambda: unitquat_to_euler(np.zeros(5), "XYZ", extrinsic=False),
            r"quaternions must have shape",
        ),
        (lambda: unitquat_canonical(np.zeros(3)), r"quaternions must have shape"),
        (lambda: unitquat_multiply(np.zeros(3), np.zeros(4)), r"quaternions must have shape"),
        (lambda: unitquat_multiply(np.zeros(4), np.zeros(5)), r"quaternions must have shape"),
        (lambda: rot6d_to_rotmat(np.zeros((2, 9))), r"rot6d must have shape \(\.\.\., 6\)"),
        (lambda: unitquat_to_rotmat([[0, 0, 0, 1], [0, 0, 0, 0]]), r"non-zero"),
        (lambda: axis_angle_rotmat("W", 0.0), r"axis must be one of"),
    ],
    ids=lambda v: "" if callable(v) else v,
)
def test_bad_input_raises_value_error(call, message) -> None:
    with pytest.raises(ValueError, match=message):
        call()
