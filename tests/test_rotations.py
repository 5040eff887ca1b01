"""Batched rotation conversions (wxyz quaternions, 6D = first two columns, intrinsic euler xyz)."""

import math

import numpy as np
import pytest
import torch

from hetskills_runtime.character import rotations as R

N = 512
PI = math.pi


def close(actual, expected, atol=1e-7, rtol=0.0):
    """numpy's assert_allclose on tensors (torch.testing's first call costs ~1.5 s of imports)."""
    a = actual.detach().cpu().numpy() if isinstance(actual, torch.Tensor) else np.asarray(actual)
    e = expected.detach().cpu().numpy() if isinstance(expected, torch.Tensor) else np.asarray(expected)
    assert a.shape == e.shape, f"shape {a.shape} != {e.shape}"
    np.testing.assert_allclose(a, e, atol=atol, rtol=rtol)


@pytest.fixture
def gen():
    return torch.Generator().manual_seed(1234)


def rand_quat(gen, n=N):
    q = torch.randn(n, 4, generator=gen, dtype=torch.float64)
    return q / q.norm(dim=-1, keepdim=True)


def rand_vec(gen, n=N):
    return torch.randn(n, 3, generator=gen, dtype=torch.float64)


def rand_axis(gen, n=N):
    v = rand_vec(gen, n)
    return v / v.norm(dim=-1, keepdim=True)


def same_rotation(a, b, atol=1e-9):
    """Quaternions equal up to sign."""
    dots = (a * b).sum(-1).abs()
    close(dots, torch.ones_like(dots), atol=atol)


def rx(a):
    c, s = math.cos(a), math.sin(a)
    return torch.tensor([[1, 0, 0], [0, c, -s], [0, s, c]], dtype=torch.float64)


def ry(a):
    c, s = math.cos(a), math.sin(a)
    return torch.tensor([[c, 0, s], [0, 1, 0], [-s, 0, c]], dtype=torch.float64)


def rz(a):
    c, s = math.cos(a), math.sin(a)
    return torch.tensor([[c, -s, 0], [s, c, 0], [0, 0, 1]], dtype=torch.float64)


# --- matrices ---------------------------------------------------------------------------


def test_quat_matrix_round_trip_up_to_sign(gen):
    q = rand_quat(gen)
    back = R.matrix_to_quat(R.quat_to_matrix(q))
    same_rotation(back, q)
    assert (back[:, 0] >= 0).all(), "matrix_to_quat must return w >= 0"
    close(back.norm(dim=-1), torch.ones(N, dtype=torch.float64), atol=1e-12)


def test_quat_to_matrix_is_orthonormal_with_det_one(gen):
    m = R.quat_to_matrix(rand_quat(gen))
    eye = torch.eye(3, dtype=torch.float64).expand(N, 3, 3)
    close(m @ m.transpose(-1, -2), eye, atol=1e-12)
    close(torch.linalg.det(m), torch.ones(N, dtype=torch.float64), atol=1e-12)


def test_quat_to_matrix_known_values():
    # 90 degrees about z maps x -> y.
    q = torch.tensor([math.cos(PI / 4), 0, 0, math.sin(PI / 4)], dtype=torch.float64)
    close(R.quat_to_matrix(q), rz(PI / 2), atol=1e-12)
    # Non-unit input is normalised first.
    close(R.quat_to_matrix(3.0 * q), rz(PI / 2), atol=1e-12)


def test_quat_mul_matches_matrix_product(gen):
    a, b = rand_quat(gen), rand_quat(gen)
    close(
        R.quat_to_matrix(R.quat_mul(a, b)), R.quat_to_matrix(a) @ R.quat_to_matrix(b), atol=1e-12
    )


def test_quat_rotate_matches_matrix_times_vector(gen):
    q, v = rand_quat(gen), rand_vec(gen)
    expected = (R.quat_to_matrix(q) @ v.unsqueeze(-1)).squeeze(-1)
    close(R.quat_rotate(q, v), expected, atol=1e-12)
    close(R.quat_rotate_inverse(q, R.quat_rotate(q, v)), v, atol=1e-12)


def test_functions_accept_leading_batch_shapes(gen):
    q = rand_quat(gen, 24).reshape(2, 3, 4, 4)
    assert R.quat_to_matrix(q).shape == (2, 3, 4, 3, 3)
    assert R.matrix_to_quat(R.quat_to_matrix(q)).shape == (2, 3, 4, 4)
    assert R.quat_to_6d(q).shape == (2, 3, 4, 6)
    assert R.quat_to_axis_angle(q).shape == (2, 3, 4, 3)
    same_rotation(R.matrix_to_quat(R.quat_to_matrix(q)), q)


@pytest.mark.parametrize(
    "axis",
    [(1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0), (0.3, -0.5, 0.8), (-1.0, 1.0, 1.0)],
    ids=["x", "y", "z", "arbitrary", "diagonal"],
)
def test_matrix_to_quat_at_180_degrees(axis):
    n = torch.tensor(axis, dtype=torch.float64)
    n = n / n.norm()
    # R = 2 n n^T - I: rotation by exactly pi about n.
    m = 2.0 * torch.outer(n, n) - torch.eye(3, dtype=torch.float64)
    q = R.matrix_to_quat(m)
    assert abs(q[0].item()) < 1e-12
    same_rotation(q, torch.cat([torch.zeros(1, dtype=torch.float64), n]), atol=1e-12)
    close(R.quat_to_matrix(q), m, atol=1e-12)


def test_matrix_to_quat_near_180_degrees(gen):
    axis = rand_axis(gen, 64)
    angle = torch.full((64,), PI - 1e-7, dtype=torch.float64)
    q = R.quat_from_axis_and_angle(axis, angle)
    same_rotation(R.matrix_to_quat(R.quat_to_matrix(q)), q, atol=1e-12)


# --- axis-angle --------------------------------------------------------------------------


def test_axis_angle_round_trip_random(gen):
    axis = rand_axis(gen)
    angle = torch.rand(N, generator=gen, dtype=torch.float64) * (PI - 1e-3)
    aa = axis * angle[:, None]
    q = R.axis_angle_to_quat(aa)
    close(q.norm(dim=-1), torch.ones(N, dtype=torch.float64), atol=1e-12)
    close(R.quat_angle(q), angle, atol=1e-9)
    close(R.quat_to_axis_angle(q), aa, atol=1e-9)
    # Same rotation as the matrix built from Rodrigues' formula.
    k = torch.zeros(N, 3, 3, dtype=torch.float64)
    k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -axis[:, 2], axis[:, 1], -axis[:, 0]
    k = k - k.transpose(-1, -2)
    s, c = torch.sin(angle)[:, None, None], torch.cos(angle)[:, None, None]
    rod = torch.eye(3, dtype=torch.float64) + s * k + (1 - c) * (k @ k)
    close(R.axis_angle_to_matrix(aa), rod, atol=1e-12)


@pytest.mark.parametrize("angle", [0.0, 1e-12, 1e-9, 1e-7, 1e-6, 2e-6, 1e-4])
def test_axis_angle_round_trip_near_zero(angle):
    axis = torch.tensor([0.48, -0.6, 0.64], dtype=torch.float64)
    aa = axis * angle
    q = R.axis_angle_to_quat(aa)
    assert torch.isfinite(q).all()
    close(q.norm(), torch.tensor(1.0, dtype=torch.float64), atol=1e-12)
    close(q[1:], axis * math.sin(angle / 2), atol=1e-15, rtol=1e-9)
    back = R.quat_to_axis_angle(q)
    assert torch.isfinite(back).all()
    close(back, aa, atol=1e-15, rtol=1e-8)


@pytest.mark.parametrize("delta", [1e-3, 1e-6, 1e-9])
def test_axis_angle_round_trip_near_pi(gen, delta):
    axis = rand_axis(gen, 64)
    angle = PI - delta
    aa = axis * angle
    back = R.quat_to_axis_angle(R.axis_angle_to_quat(aa))
    close(back, aa, atol=1e-8)


def test_axis_angle_at_exactly_pi_is_same_rotation():
    axis = torch.tensor([0.0, 0.6, 0.8], dtype=torch.float64)
    q = R.axis_angle_to_quat(axis * PI)
    back = R.quat_to_axis_angle(q)
    close(back.norm(), torch.tensor(PI, dtype=torch.float64), atol=1e-9)
    # +pi and -pi about the axis are the same rotation.
    assert abs(abs(float(back @ axis)) - PI) < 1e-9


def test_quat_to_axis_angle_canonicalises_sign(gen):
    q = rand_quat(gen)
    close(R.quat_to_axis_angle(-q), R.quat_to_axis_angle(q), atol=1e-12)
    assert (R.quat_to_axis_angle(q).norm(dim=-1) <= PI + 1e-12).all()


# --- 6D ----------------------------------------------------------------------------------


def test_6d_layout_is_first_two_columns(gen):
    m = R.quat_to_matrix(rand_quat(gen, 8))
    d6 = R.matrix_to_6d(m)
    close(d6[:, :3], m[:, :, 0])
    close(d6[:, 3:], m[:, :, 1])


def test_6d_round_trip(gen):
    q = rand_quat(gen)
    m = R.quat_to_matrix(q)
    close(R.rot6d_to_matrix(R.matrix_to_6d(m)), m, atol=1e-12)
    same_rotation(R.rot6d_to_quat(R.quat_to_6d(q)), q)


def test_rot6d_to_matrix_of_arbitrary_6_vectors_is_a_rotation(gen):
    d6 = 3.0 * torch.randn(N, 6, generator=gen, dtype=torch.float64)
    m = R.rot6d_to_matrix(d6)
    eye = torch.eye(3, dtype=torch.float64).expand(N, 3, 3)
    close(m @ m.transpose(-1, -2), eye, atol=1e-12)
    close(torch.linalg.det(m), torch.ones(N, dtype=torch.float64), atol=1e-12)
    # Gram-Schmidt: the first column is the normalised first 3-vector, the second lies in
    # the plane of the two stored vectors on the side of the second.
    a1, a2 = d6[:, :3], d6[:, 3:]
    close(m[:, :, 0], a1 / a1.norm(dim=-1, keepdim=True), atol=1e-12)
    assert ((m[:, :, 1] * a2).sum(-1) > 0).all()
    normal = torch.cross(a1, a2, dim=-1)
    close((m[:, :, 1] * normal).sum(-1), torch.zeros(N, dtype=torch.float64), atol=1e-9)


# --- euler -------------------------------------------------------------------------------


def test_euler_xyz_to_quat_equals_rx_ry_rz(gen):
    angles = (torch.rand(64, 3, generator=gen, dtype=torch.float64) * 2 - 1) * PI
    q = R.euler_xyz_to_quat(angles)
    for i in range(64):
        a, b, c = angles[i].tolist()
        close(R.quat_to_matrix(q[i]), rx(a) @ ry(b) @ rz(c), atol=1e-12)


def test_euler_xyz_round_trip(gen):
    angles = (torch.rand(N, 3, generator=gen, dtype=torch.float64) * 2 - 1) * torch.tensor([PI, PI / 2 - 1e-3, PI])
    back = R.quat_to_euler_xyz(R.euler_xyz_to_quat(angles))
    close(back, angles, atol=1e-9)


# --- slerp, angle ------------------------------------------------------------------------


def test_slerp_endpoints_and_midpoint(gen):
    a, b = rand_quat(gen), rand_quat(gen)
    same_rotation(R.quat_slerp(a, b, torch.zeros(N, 1, dtype=torch.float64)), a)
    same_rotation(R.quat_slerp(a, b, torch.ones(N, 1, dtype=torch.float64)), b)
    mid = R.quat_slerp(a, b, torch.full((N, 1), 0.5, dtype=torch.float64))
    rel = R.quat_angle(R.quat_mul(b, R.quat_conjugate(a)))
    close(R.quat_angle(R.quat_mul(mid, R.quat_conjugate(a))), rel / 2, atol=1e-9)
    close(R.quat_angle(R.quat_mul(b, R.quat_conjugate(mid))), rel / 2, atol=1e-9)


def test_slerp_takes_the_short_way_with_flipped_sign(gen):
    a, b = rand_quat(gen), rand_quat(gen)
    t = torch.full((N, 1), 0.3, dtype=torch.float64)
    same_rotation(R.quat_slerp(a, -b, t), R.quat_slerp(a, b, t))
    mid = R.quat_slerp(a, -b, torch.full((N, 1), 0.5, dtype=torch.float64))
    rel = R.quat_angle(R.quat_mul(b, R.quat_conjugate(a)))
    assert (rel <= PI + 1e-12).all()
    close(R.quat_angle(R.quat_mul(mid, R.quat_conjugate(a))), rel / 2, atol=1e-9)


def test_slerp_follows_constant_axis_rotation():
    axis = torch.tensor([0.0, 0.6, 0.8], dtype=torch.float64)
    a = R.quat_from_axis_and_angle(axis, torch.tensor(0.2, dtype=torch.float64))
    b = R.quat_from_axis_and_angle(axis, torch.tensor(1.4, dtype=torch.float64))
    for t in (0.0, 0.25, 0.5, 0.9, 1.0):
        expected = R.quat_from_axis_and_angle(axis, torch.tensor(0.2 + 1.2 * t, dtype=torch.float64))
        same_rotation(R.quat_slerp(a, b, torch.tensor([t], dtype=torch.float64)), expected, atol=1e-12)


def test_slerp_of_nearly_equal_quaternions_is_finite(gen):
    a = rand_quat(gen, 16)
    b = R.quat_normalize(a + 1e-10)
    out = R.quat_slerp(a, b, torch.full((16, 1), 0.5, dtype=torch.float64))
    assert torch.isfinite(out).all()
    same_rotation(out, a, atol=1e-9)


def test_quat_angle(gen):
    axis = rand_axis(gen)
    angle = torch.rand(N, generator=gen, dtype=torch.float64) * PI
    q = R.quat_from_axis_and_angle(axis, angle)
    close(R.quat_angle(q), angle, atol=1e-9)
    close(R.quat_angle(-q), angle, atol=1e-9)
    # Angles beyond pi come back as 2 pi - angle.
    q_big = R.quat_from_axis_and_angle(axis, angle + PI)
    close(R.quat_angle(q_big), PI - angle, atol=1e-9)
    # Matches the matrix trace: cos(theta) = (tr R - 1) / 2.
    tr = R.quat_to_matrix(q).diagonal(dim1=-2, dim2=-1).sum(-1)
    close(torch.cos(R.quat_angle(q)), (tr - 1) / 2, atol=1e-9)


# --- heading -----------------------------------------------------------------------------


def test_heading_angle_of_pure_yaw(gen):
    yaw = (torch.rand(N, generator=gen, dtype=torch.float64) * 2 - 1) * (PI - 1e-6)
    z = torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64).expand(N, 3)
    q = R.quat_from_axis_and_angle(z, yaw)
    close(R.heading_angle(q), yaw, atol=1e-9)
    same_rotation(R.heading_quat(q), q)


def test_heading_quat_removes_pitch_and_roll(gen):
    yaw = (torch.rand(N, generator=gen, dtype=torch.float64) * 2 - 1) * (PI - 1e-6)
    pitch = (torch.rand(N, generator=gen, dtype=torch.float64) * 2 - 1) * 1.2
    roll = (torch.rand(N, generator=gen, dtype=torch.float64) * 2 - 1) * 1.2
    # World yaw after pitch (about y) and roll (about x): q = qz(yaw) qy(pitch) qx(roll).
    zyx = R.quat_mul(
        R.quat_mul(R.euler_xyz_to_quat(torch.stack([0 * yaw, 0 * yaw, yaw], -1)), R.euler_xyz_to_quat(torch.stack([0 * yaw, pitch, 0 * yaw], -1))),
        R.euler_xyz_to_quat(torch.stack([roll, 0 * yaw, 0 * yaw], -1)),
    )
    close(R.heading_angle(zyx), yaw, atol=1e-9)
    h = R.heading_quat(zyx)
    # A rotation about world z only...
    close(h[:, 1:3], torch.zeros(N, 2, dtype=torch.float64), atol=1e-12)
    same_rotation(h, R.euler_xyz_to_quat(torch.stack([0 * yaw, 0 * yaw, yaw], -1)))
    # ...with the same heading...
    close(R.heading_angle(h), R.heading_angle(zyx), atol=1e-9)
    # ...and removing it leaves the forward axis in the x-z half plane (heading 0).
    rest = R.quat_mul(R.quat_conjugate(h), zyx)
    close(R.heading_angle(rest), torch.zeros(N, dtype=torch.float64), atol=1e-9)


def test_heading_of_heading_quat_equals_heading_random(gen):
    q = rand_quat(gen)
    close(R.heading_angle(R.heading_quat(q)), R.heading_angle(q), atol=1e-9)


# --- angular velocity, mean -------------------------------------------------------------


def test_angular_velocity_of_constant_rate(gen):
    dt = 1.0 / 30.0
    omega = rand_vec(gen, 64) * 3.0  # rad/s, world frame; |omega| dt well below pi
    q0 = rand_quat(gen, 64)
    step = R.axis_angle_to_quat(omega * dt)
    q1 = R.quat_mul(step, q0)  # world-frame rotation applied on the left
    close(R.quat_to_angular_velocity(q0, q1, dt), omega, atol=1e-9)
    # Sign of either quaternion does not matter.
    close(R.quat_to_angular_velocity(-q0, q1, dt), omega, atol=1e-9)
    # Over several steps the rate is the same.
    q = q0
    for _ in range(5):
        q_next = R.quat_mul(step, q)
        close(R.quat_to_angular_velocity(q, q_next, dt), omega, atol=1e-8)
        q = q_next


def test_quat_mean_of_noisy_copies_with_sign_flips(gen):
    q = rand_quat(gen, 1)[0]
    k = 200
    noise = R.axis_angle_to_quat(0.05 * rand_vec(gen, k))
    copies = R.quat_mul(noise, q.expand(k, 4))
    signs = torch.where(torch.rand(k, 1, generator=gen) < 0.5, -1.0, 1.0).to(torch.float64)
    assert (signs < 0).any() and (signs > 0).any()
    mean = R.quat_mean(copies * signs)
    assert mean.shape == (4,)
    close(mean.norm(), torch.tensor(1.0, dtype=torch.float64), atol=1e-12)
    assert mean[0] >= 0
    err = R.quat_angle(R.quat_mul(mean, R.quat_conjugate(q)))
    assert err < 0.02, f"mean is {float(err):.4f} rad from the true rotation"


def test_quat_mean_along_other_dim(gen):
    a = rand_quat(gen, 3)
    # (3 rotations, 5 exact copies each with alternating signs), averaged along dim 1.
    stack = a[:, None, :] * torch.tensor([1.0, -1.0, 1.0, -1.0, -1.0], dtype=torch.float64)[None, :, None]
    mean = R.quat_mean(stack, dim=1)
    assert mean.shape == (3, 4)
    same_rotation(mean, a, atol=1e-12)


def test_quat_positive_w_and_conjugate(gen):
    q = rand_quat(gen)
    p = R.quat_positive_w(q)
    assert (p[:, 0] >= 0).all()
    same_rotation(p, q)
    ident = R.quat_mul(q, R.quat_conjugate(q))
    close(ident, torch.tensor([1.0, 0, 0, 0], dtype=torch.float64).expand(N, 4), atol=1e-12)


def test_float32_inputs_stay_float32():
    q = torch.tensor([[0.9, 0.1, -0.3, 0.2]], dtype=torch.float32)
    assert R.quat_to_matrix(q).dtype == torch.float32
    assert R.heading_quat(q).dtype == torch.float32
    assert R.matrix_to_quat(R.quat_to_matrix(q)).dtype == torch.float32
    np.testing.assert_allclose(
        R.quat_to_matrix(q).numpy(), R.quat_to_matrix(q.double()).numpy(), atol=1e-6
    )
