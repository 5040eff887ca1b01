"""The ``mujoco_warp`` backend (on Warp's CPU device) against the reference ``mujoco`` backend.

Skipped when MuJoCo Warp is not installed (``pip install 'hetskills[warp]'``). The first
run on a machine compiles Warp's kernels for the CPU (about 80 s on 2 cores, the whole
module about 90 s; they are cached in Warp's kernel cache, ``~/.cache/warp``, after which
the module takes about 10 s), hence the ``slow`` mark.
"""

from __future__ import annotations

import math
import time

import pytest

pytest.importorskip("mujoco_warp")

import torch  # noqa: E402

from hetskills_runtime.character.skeleton import NUM_DOFS  # noqa: E402
from hetskills_runtime.sim.backend import HumanoidState, make_backend  # noqa: E402
from hetskills_runtime.sim.model import SimModel  # noqa: E402
from hetskills_runtime.sim.mujoco_backend import MujocoBackend  # noqa: E402
from hetskills_runtime.sim.warp_backend import WarpBackend  # noqa: E402

pytestmark = pytest.mark.slow

N = 2
STEPS = 30


@pytest.fixture(scope="module")
def sim_model() -> SimModel:
    return SimModel()


@pytest.fixture(scope="module")
def warp_backend(sim_model):
    start = time.perf_counter()
    backend = make_backend("mujoco_warp", sim_model, N, device="cpu")
    print(f"\nWarpBackend construction: {time.perf_counter() - start:.1f} s")
    assert isinstance(backend, WarpBackend) and backend.name == "mujoco_warp"
    yield backend
    backend.close()


def _standing_state(model: SimModel, num: int, seed: int = 0) -> tuple[HumanoidState, torch.Generator]:
    g = torch.Generator().manual_seed(seed)
    state = HumanoidState(
        root_pos=torch.tensor([[0.0, 0.0, model.standing_height]] * num),
        root_rot=torch.tensor([[1.0, 0.0, 0.0, 0.0]] * num),
        root_vel=torch.zeros(num, 3),
        root_angvel=torch.zeros(num, 3),
        hinge_pos=0.05 * (2 * torch.rand(num, NUM_DOFS, generator=g) - 1),
        hinge_vel=0.2 * (2 * torch.rand(num, NUM_DOFS, generator=g) - 1),
    )
    return state, g


def test_parity_with_cpu_backend(sim_model, warp_backend):
    """Same start, same PD targets, 30 control steps (1 s): Warp tracks the CPU backend.

    Both integrate the same model (implicitfast, Newton solver, same iterations and
    tolerances); the differences are float32 (Warp) vs float64 (MuJoCo C) arithmetic and
    the solver's convergence at float32 precision. Errors stay at rounding level until
    the first contact changes (step ~11), then grow with each contact event.

    Measured on this machine (2-core x86 CPU, mujoco 4.0.1, mujoco-warp 4.0.0, warp 1.19):
    body position 0.051 mm, hinge angle 4.3e-5 rad, actuator force 0.083 N, per-body
    contact force 1.8 N (forces up to ~1.5 kN), joint power 2.1e-4 relative, body
    velocity 1.5 mm/s, identical contact sets. Tolerances below are ~3x those maxima:
    the trajectories are deterministic here, and the margin covers a different CPU's
    float32 rounding (e.g. FMA use in Warp's LLVM kernels) without hiding a real bug
    (a wrong index or packing convention shows up as centimetres and radians).
    """
    state, g = _standing_state(sim_model, N)
    phase = 2 * math.pi * torch.rand(N, NUM_DOFS, generator=g)
    freq = 0.5 + torch.rand(N, NUM_DOFS, generator=g)  # Hz
    cpu = MujocoBackend(sim_model, N)
    ids = torch.arange(N)
    a = cpu.reset(ids, state)
    b = warp_backend.reset(ids, state)
    assert (a.body_pos - b.body_pos).abs().max() < 1e-5
    for name in a.__dataclass_fields__:
        va, vb = getattr(a, name), getattr(b, name)
        assert va.shape == vb.shape and va.dtype == vb.dtype, name

    tol = {"body_pos": 1.5e-4, "hinge_pos": 1.5e-4, "actuator_force": 0.25, "contact_force": 5.0}
    worst = dict.fromkeys(tol, 0.0)
    worst_power = 0.0
    dt = sim_model.config.control_dt
    start = time.perf_counter()
    for k in range(STEPS):
        t = (k + 1) * dt
        targets = state.hinge_pos + 0.3 * (torch.sin(2 * math.pi * freq * t + phase) - torch.sin(phase))
        a = cpu.step(targets)
        b = warp_backend.step(targets)
        assert not a.faulted.any() and not b.faulted.any()
        torch.testing.assert_close(b.time, a.time, rtol=0, atol=1e-5)
        for name in tol:
            err = (getattr(a, name) - getattr(b, name)).abs().max().item()
            worst[name] = max(worst[name], err)
            assert err < tol[name], f"step {k}: {name} differs by {err:.3g} (tolerance {tol[name]})"
        power_err = ((a.joint_power - b.joint_power).abs() / a.joint_power.clamp_min(1.0)).max().item()
        worst_power = max(worst_power, power_err)
        assert power_err < 1e-3, f"step {k}: joint power differs by {power_err:.3g} relative"
    elapsed = time.perf_counter() - start
    print(f"\nmeasured max |warp - mujoco| over {STEPS} steps: " + ", ".join(f"{k} {v:.3g}" for k, v in worst.items())
          + f", joint_power {worst_power:.3g} (relative); {STEPS} steps of both backends in {elapsed:.1f} s")
    cpu.close()


def test_nan_targets_fault_one_env(sim_model, warp_backend):
    state, _ = _standing_state(sim_model, N, seed=1)
    before = warp_backend.reset(torch.arange(N), state)
    targets = state.hinge_pos.clone()
    targets[0, 5] = float("nan")
    out = warp_backend.step(targets)
    assert out.faulted.tolist() == [True, False]
    assert torch.isfinite(out.body_pos).all() and torch.isfinite(out.hinge_pos).all()
    assert torch.allclose(out.time, torch.full((N,), sim_model.config.control_dt), atol=1e-5)  # both stepped
    assert (out.body_pos[1] - before.body_pos[1]).abs().max() > 1e-4  # env 1 moved on
    out = warp_backend.step(state.hinge_pos)
    assert not out.faulted.any()
    assert torch.isfinite(out.body_pos).all()


def test_exploding_state_is_reset(sim_model, warp_backend):
    state, _ = _standing_state(sim_model, N, seed=2)
    state.hinge_vel[1] = 5e3  # rad/s: beyond MAX_QVEL after the step
    before = warp_backend.reset(torch.arange(N), state)
    out = warp_backend.step(state.hinge_pos)
    assert out.faulted.tolist() == [False, True]
    # env 1 is back in its reset state, env 0 carried on
    torch.testing.assert_close(out.body_pos[1], before.body_pos[1])
    assert out.time[1] == 0.0 and out.time[0] > 0.0


def test_bad_shapes(warp_backend):
    from hetskills_runtime.sim.backend import SimInputError

    with pytest.raises(SimInputError):
        warp_backend.step(torch.zeros(N + 1, NUM_DOFS))


def test_missing_package_message(sim_model, monkeypatch):
    import hetskills_runtime.sim.warp_backend as wb

    monkeypatch.setattr(wb, "mjw", None)
    with pytest.raises(ImportError, match=r"pip install 'hetskills\[warp\]'"):
        wb.WarpBackend(sim_model, 1)
