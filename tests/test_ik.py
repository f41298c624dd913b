"""ArmIK: reaches reachable poses within limits, flags unreachable ones, never raises."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from gulim_console.kinematics.ik import ArmIK, IKConfig


@pytest.fixture(scope="module", params=["r", "l"])
def ik(request) -> ArmIK:
    return ArmIK(request.param)


def _random_walk(ik: ArmIK, seed: int, steps: int = 200) -> Iterator[np.ndarray]:
    """TCP poses along a random joint walk of 5 mrad steps from the posture (reachable)."""
    rng = np.random.default_rng(seed)
    q = ik.posture.copy()
    for _ in range(steps):
        q = np.clip(q + rng.normal(0, 0.005, 7), ik.q_min, ik.q_max)
        yield ik.fk(q)


def test_tracking_small_steps_converges_in_one_or_two_iterations(ik: ArmIK) -> None:
    q_sol = ik.posture.copy()
    for T in _random_walk(ik, seed=3):
        r = ik.solve(T, q_sol, "track")
        assert r.ok and r.iterations <= 2
        assert np.linalg.norm(ik.fk(r.q)[:3, 3] - T[:3, 3]) < 1e-4
        assert np.all(r.q >= ik.q_min) and np.all(r.q <= ik.q_max)
        q_sol = r.q


def test_global_solves_random_reachable_poses(ik: ArmIK) -> None:
    rng = np.random.default_rng(5)
    mid = 0.5 * (ik.q_min + ik.q_max)
    ok = [ik.solve(ik.fk(rng.uniform(ik.q_min, ik.q_max)), mid, "global").ok for _ in range(40)]
    assert sum(ok) >= 38


def test_unreachable_or_non_finite_target_is_flagged_not_raised(ik: ArmIK) -> None:
    T = np.eye(4)
    T[:3, 3] = [3.0, 0.0, 0.0]
    r = ik.solve(T, ik.posture, "global")
    assert not r.ok and np.all(np.isfinite(r.q))
    r = ik.solve(np.full((4, 4), np.nan), np.full(7, np.nan))
    assert not r.ok and np.all(np.isfinite(r.q))


def test_jacobian_matches_finite_differences_of_the_tcp(ik: ArmIK) -> None:
    q = ik.posture
    J = ik.jacobian(q)
    for j in range(7):
        dq = np.zeros(7)
        dq[j] = 1e-6
        v = (ik.tcp_position(q + dq) - ik.tcp_position(q - dq)) / 2e-6
        assert np.allclose(J[:3, j], v, atol=1e-6)


def _pose_errors(ik: ArmIK, q: np.ndarray, T: np.ndarray) -> tuple[float, float]:
    """Position error [m] and rotation angle [rad] between ``fk(q)`` and ``T``."""
    Tq = ik.fk(q)
    c = (np.trace(Tq[:3, :3].T @ T[:3, :3]) - 1.0) / 2.0
    return float(np.linalg.norm(Tq[:3, 3] - T[:3, 3])), float(np.arccos(np.clip(c, -1.0, 1.0)))


@pytest.mark.parametrize("tol", [None, 1e-5])
def test_ok_means_within_both_tolerances_of_the_target(ik: ArmIK, tol: float | None) -> None:
    solver = ik if tol is None else ArmIK(ik.side, config=IKConfig(pos_tol_m=tol, rot_tol_rad=tol))
    c = solver.config
    rng = np.random.default_rng(11)
    mid = 0.5 * (ik.q_min + ik.q_max)
    for _ in range(100):
        T = ik.fk(rng.uniform(ik.q_min, ik.q_max))
        r = solver.solve(T, mid, "global")
        assert r.ok
        dp, dr = _pose_errors(ik, r.q, T)
        assert dp <= c.pos_tol_m and dr <= c.rot_tol_rad
        # (arccos resolves angles only to ~1e-8 rad)
        assert r.error == pytest.approx(dp + c.rot_weight_m * dr, rel=1e-2, abs=1e-7)
        assert np.all(r.q >= ik.q_min) and np.all(r.q <= ik.q_max)


def test_global_solves_every_random_reachable_pose(ik: ArmIK) -> None:
    rng = np.random.default_rng(21)
    mid = 0.5 * (ik.q_min + ik.q_max)
    for _ in range(300):
        assert ik.solve(ik.fk(rng.uniform(ik.q_min, ik.q_max)), mid, "global").ok


def test_global_solves_poses_whose_joints_are_near_their_limits(ik: ArmIK) -> None:
    rng = np.random.default_rng(22)
    mid = 0.5 * (ik.q_min + ik.q_max)
    span = ik.q_max - ik.q_min
    for _ in range(60):
        u = rng.uniform(0.0, 1.0, 7)
        near = rng.random(7) < 0.4
        u[near] = np.where(rng.random(near.sum()) < 0.5, 0.01, 0.99)
        T = ik.fk(ik.q_min + u * span)
        r = ik.solve(T, mid, "global")
        assert r.ok
        assert np.all(r.q >= ik.q_min) and np.all(r.q <= ik.q_max)


def test_global_keeps_a_seed_that_already_solves_the_target(ik: ArmIK) -> None:
    rng = np.random.default_rng(23)
    q = rng.uniform(0.8 * ik.q_min, 0.8 * ik.q_max)
    r = ik.solve(ik.fk(q), q + 0.01, "global")
    assert r.ok and r.iterations <= 3
    assert np.abs(r.q - q).max() < 0.1


def test_solve_does_not_depend_on_earlier_calls(ik: ArmIK) -> None:
    rng = np.random.default_rng(24)
    mid = 0.5 * (ik.q_min + ik.q_max)
    T1, T2 = (ik.fk(rng.uniform(ik.q_min, ik.q_max)) for _ in range(2))
    first = ik.solve(T1, mid, "global")
    ik.solve(T2, mid, "global")
    ik.solve(T2, ik.posture, "track")
    again = ik.solve(T1, mid, "global")
    assert np.array_equal(first.q, again.q) and first.iterations == again.iterations


def test_tracking_at_tight_tolerance_converges_in_two_iterations(ik: ArmIK) -> None:
    tight = ArmIK(ik.side, config=IKConfig(pos_tol_m=1e-5, rot_tol_rad=1e-5))
    q_sol = ik.posture.copy()
    for T in _random_walk(ik, seed=25):
        r = tight.solve(T, q_sol, "track")
        assert r.ok and r.iterations <= 2
        dp, dr = _pose_errors(ik, r.q, T)
        assert dp <= 1e-5 and dr <= 1e-5
        q_sol = r.q


def test_posture_task_draws_the_elbow_home_while_the_tip_tracks(ik: ArmIK) -> None:
    # Start away from the posture along the null space (the elbow swings, the tip does not
    # move to first order), then track a slow circle: with the posture task the solution
    # comes back towards the posture, without it stays away, and the tip tracks either way.
    J = ik.jacobian(ik.posture)
    null = np.linalg.svd(J)[2][-1]
    q0 = ik.posture + 0.4 * null
    no_posture = ArmIK(ik.side, config=IKConfig(posture_gain=0.0))
    p0 = ik.fk(q0)
    dist = {}
    for name, solver in (("posture", ik), ("none", no_posture)):
        q = q0.copy()
        for k in range(300):
            T = p0.copy()
            T[:3, 3] += 0.02 * np.array([np.cos(k / 20) - 1.0, np.sin(k / 20), 0.0])
            r = solver.solve(T, q, "track")
            assert r.ok
            q = r.q
        dist[name] = float(np.linalg.norm(q - ik.posture))
    assert dist["posture"] < 0.6 * dist["none"]


def test_slightly_non_orthonormal_rotation_is_projected_and_reflection_refused(
    ik: ArmIK,
) -> None:
    q = ik.posture
    T = ik.fk(q)
    skewed = T.copy()
    skewed[:3, :3] *= 1.0 + 1e-6  # e.g. an unnormalised quaternion upstream
    r = ik.solve(skewed, q + 0.01, "track")
    assert r.ok
    assert _pose_errors(ik, r.q, T)[0] <= ik.config.pos_tol_m
    mirrored = T.copy()
    mirrored[:3, 2] *= -1.0
    r = ik.solve(mirrored, q, "global")
    assert not r.ok and np.all(np.isfinite(r.q))


def test_unreachable_target_in_tracking_returns_the_closest_within_limits(ik: ArmIK) -> None:
    T = ik.fk(ik.posture)
    T[:3, 3] += [1.5, 0.0, 0.0]
    r = ik.solve(T, ik.posture, "track")
    assert not r.ok and np.all(np.isfinite(r.q))
    assert np.all(r.q >= ik.q_min) and np.all(r.q <= ik.q_max)
    d_seed = np.linalg.norm(ik.fk(ik.posture)[:3, 3] - T[:3, 3])
    assert np.linalg.norm(ik.fk(r.q)[:3, 3] - T[:3, 3]) < d_seed


def test_bad_seed_falls_back_to_the_posture(ik: ArmIK) -> None:
    T = ik.fk(ik.posture)
    for seed in (np.full(7, np.nan), np.zeros(5), [np.inf] * 7):
        r = ik.solve(T, seed, "track")  # type: ignore[arg-type]
        assert r.ok and np.allclose(r.q, ik.posture, atol=1e-3)
