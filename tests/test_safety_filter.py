"""The safety filter keeps every target within position, speed and acceleration limits."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gulim_console.kinematics.ik import ArmIK
from gulim_console.robot import dh
from gulim_console.safety import codes
from gulim_console.safety import filter as safety
from gulim_console.safety.codes import SafetyCode

CFG = safety.SafetyConfig()
DT = 0.004
TOL = 1e-9


@pytest.fixture(scope="module")
def ik() -> ArmIK:
    return ArmIK("r")


_IK: dict[str, ArmIK] = {}


def _ik() -> ArmIK:
    if "r" not in _IK:
        _IK["r"] = ArmIK("r")
    return _IK["r"]


anything = st.floats(allow_nan=True, allow_infinity=True, width=64)
joint_vec = st.lists(st.one_of(anything, st.floats(-6.0, 6.0)), min_size=7, max_size=7).map(
    np.array
)


def _within(kin: ArmIK, q: np.ndarray, v: np.ndarray, v_prev: np.ndarray) -> None:
    assert np.all(np.isfinite(q)) and np.all(np.isfinite(v))
    assert np.all(q >= kin.q_min + CFG.joint_margin_rad - TOL)
    assert np.all(q <= kin.q_max - CFG.joint_margin_rad + TOL)
    v_max = np.minimum(kin.v_max * CFG.joint_speed_fraction, CFG.max_joint_speed_rad_s)
    assert np.all(np.abs(v) <= v_max + TOL)
    assert np.all(np.abs(v - v_prev) <= CFG.max_joint_accel_rad_s2 * DT + 1e-7)


@settings(max_examples=40, deadline=None)
@given(goals=st.lists(joint_vec, min_size=1, max_size=25), halts=st.lists(st.booleans()))
def test_output_stays_within_limits_for_any_goal_sequence(goals, halts) -> None:
    kin = _ik()
    state = safety.start(np.array(dh.Q_HOME_RAD["r"]))
    for k, goal in enumerate(goals):
        halt = halts[k] if k < len(halts) else False
        res = safety.apply(state, goal, DT, CFG, kin, halt=halt)
        _within(kin, res.state.q_rad, res.state.v_rad_s, state.v_rad_s)
        state = res.state


@settings(max_examples=30, deadline=None)
@given(side=st.sampled_from([0, 1]), joint=st.integers(0, 6))
def test_a_joint_driven_at_its_limit_brakes_before_it(side: int, joint: int) -> None:
    kin = _ik()
    state = safety.start(np.array(dh.Q_HOME_RAD["r"]))
    goal = np.array(dh.Q_HOME_RAD["r"])
    goal[joint] = (kin.q_max if side else kin.q_min)[joint] + (1.0 if side else -1.0)
    cfg = safety.SafetyConfig(
        max_tcp_speed_m_s=100.0,
        max_relative_target_rad=10.0,
        singularity_lower=float("inf"),
        singularity_hard=float("inf"),
    )
    for _ in range(2000):
        res = safety.apply(state, goal, DT, cfg, kin)
        _within(kin, res.state.q_rad, res.state.v_rad_s, state.v_rad_s)
        state = res.state
    bound = kin.q_max - cfg.joint_margin_rad if side else kin.q_min + cfg.joint_margin_rad
    assert abs(state.q_rad[joint] - bound[joint]) < 1e-3  # it gets there, and no further
    assert SafetyCode.JOINT_POSITION_LIMIT in res.flags


def test_non_finite_goal_holds_and_is_flagged(ik: ArmIK) -> None:
    q0 = np.array(dh.Q_HOME_RAD["r"])
    res = safety.apply(safety.start(q0), np.full(7, np.nan), DT, CFG, ik)
    assert np.array_equal(res.state.q_rad, q0)
    assert SafetyCode.NON_FINITE_INPUT in res.flags
    res = safety.apply(safety.start(q0), q0 + 0.1, float("nan"), CFG, ik)
    assert np.array_equal(res.state.q_rad, q0) and np.all(res.state.v_rad_s == 0)


def test_tcp_speed_is_capped(ik: ArmIK) -> None:
    q0 = np.array(dh.Q_HOME_RAD["r"])
    goal = q0 + 0.3  # far: the joints alone would allow a fast TCP
    cfg = safety.SafetyConfig(max_relative_target_rad=10.0)
    state = safety.start(q0)
    speeds, flagged = [], False
    for _ in range(200):
        res = safety.apply(state, goal, DT, cfg, ik)
        p0, p1 = ik.tcp_position(state.q_rad), ik.tcp_position(res.state.q_rad)
        speeds.append(float(np.linalg.norm(p1 - p0)) / DT)
        flagged |= SafetyCode.TCP_SPEED_LIMIT in res.flags
        state = res.state
    assert flagged
    assert max(speeds) <= cfg.max_tcp_speed_m_s * 1.02  # linearised scaling, 2 % slack


def test_halt_brakes_smoothly_to_rest(ik: ArmIK) -> None:
    q0 = np.array(dh.Q_HOME_RAD["r"])
    state = safety.SafetyState(q0, np.full(7, 0.8))  # moving
    for _ in range(100):
        res = safety.apply(state, q0 + 1.0, DT, CFG, ik, halt=True)
        assert np.all(
            np.abs(res.state.v_rad_s - state.v_rad_s) <= CFG.max_joint_accel_rad_s2 * DT + 1e-9
        )
        state = res.state
    assert np.allclose(state.v_rad_s, 0.0)


def test_large_goal_jump_is_clamped_and_reported(ik: ArmIK) -> None:
    q0 = np.array(dh.Q_HOME_RAD["r"])
    res = safety.apply(safety.start(q0), q0 + 1.0, DT, CFG, ik)
    assert SafetyCode.STEP_CLAMP in res.flags


def test_approaching_singularity_slows_then_stops_but_leaving_is_free(ik: ArmIK) -> None:
    from gulim_console.safety import singularity

    assert singularity.scale(10.0, 12.0, 60.0, 200.0) == 1.0
    assert 0.0 < singularity.scale(100.0, 110.0, 60.0, 200.0) < 1.0
    assert singularity.scale(250.0, 260.0, 60.0, 200.0) == 0.0
    assert singularity.scale(250.0, 240.0, 60.0, 200.0) == 1.0  # moving away
    # Through the filter: with a low hard bound the home pose counts as singular.
    cfg = safety.SafetyConfig(
        singularity_lower=1.0, singularity_hard=2.0, max_joint_accel_rad_s2=1e3
    )
    q0 = np.array(dh.Q_HOME_RAD["r"])
    k0 = singularity.condition_number(ik.jacobian(q0))
    for d in (0.001, -0.001):
        for j in range(7):
            goal = q0.copy()
            goal[j] += d
            k1 = singularity.condition_number(ik.jacobian(goal))
            if abs(k1 - k0) <= 1e-12 * k0:
                # Joints 1 and 7 leave kappa as it is (the first turns the whole arm, the
                # last spins the tool about its axis): rounding alone picks the sign.
                continue
            res = safety.apply(safety.start(q0), goal, DT, cfg, ik)
            if k1 > k0:
                assert SafetyCode.HALT_FOR_SINGULARITY in res.flags
                assert np.array_equal(res.state.q_rad, q0)
            else:
                assert not res.flags & SafetyCode.HALT_FOR_SINGULARITY


def test_codes_have_names() -> None:
    flags = SafetyCode.TCP_SPEED_LIMIT | SafetyCode.ESTOP_HALT
    assert codes.names(flags) == ("TCP_SPEED_LIMIT", "ESTOP_HALT")
    assert codes.names(0) == ()


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-3.0, 3.0), min_size=7, max_size=7))
def test_condition_number_equals_the_singular_value_ratio(q: list[float]) -> None:
    # Computed from the eigenvalues of J Jᵀ; it must agree with the SVD wherever it can
    # matter (the thresholds are 60 and 200).
    from gulim_console.safety import singularity

    J = _ik().jacobian(np.array(q))
    s = np.linalg.svd(J, compute_uv=False)
    kappa_svd = s[0] / s[-1]
    kappa = singularity.condition_number(J)
    if kappa_svd < 1e4:
        assert kappa == pytest.approx(kappa_svd, rel=1e-8)
    else:
        assert kappa > 1e3


def test_condition_number_is_infinite_for_a_rank_deficient_or_bad_jacobian() -> None:
    from gulim_console.safety import singularity

    J = _ik().jacobian(np.array(dh.Q_HOME_RAD["r"]))
    J[5] = 0.0
    assert singularity.condition_number(J) == np.inf
    J[0, 0] = np.nan
    assert singularity.condition_number(J) == np.inf


def test_an_arm_at_rest_on_its_goal_stays_exactly_there_with_its_clearances(ik: ArmIK) -> None:
    from gulim_console.safety import collision

    model = collision.CollisionModel()
    q = np.array(dh.Q_HOME_RAD["r"])
    around = collision.Surroundings(model, "r", np.array(dh.Q_HOME_RAD["l"]))
    first = safety.apply(safety.start(q), q, DT, CFG, ik, surroundings=around)
    assert first.flags == SafetyCode.NONE
    np.testing.assert_array_equal(first.state.q_rad, q)
    assert not first.state.v_rad_s.any()
    assert np.isfinite(first.condition_number)
    # The other arm moves closer while this one rests: the clearance follows it.
    near = collision.Surroundings(model, "r", np.array(dh.Q_HOME_RAD["l"]) + 0.3)
    again = safety.apply(first.state, q, DT, CFG, ik, surroundings=near)
    assert again.clearance == model.clearance("r", q, near.q_other_rad, CFG.table_top_z_m)
    assert again.clearance != first.clearance
    assert again.condition_number == first.condition_number


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_the_cached_tcp_and_condition_number_are_those_of_the_last_target(seed: int) -> None:
    # The filter keeps the TCP position and kappa of each target for the next cycle's
    # checks; after any run of goals (near and far, halts, at rest) they must be exactly
    # what the kinematics gives at that target.
    from gulim_console.safety import singularity

    ik = _ik()
    rng = np.random.default_rng(seed)
    state = safety.start(np.array(dh.Q_HOME_RAD["r"]))
    goal = state.q_rad
    for _ in range(40):
        r = rng.uniform()
        if r < 0.3:
            goal = state.q_rad + rng.normal(0.0, 0.5, 7)
        elif r < 0.4:
            goal = state.q_rad.copy()
        res = safety.apply(state, goal, DT, CFG, ik, halt=bool(rng.uniform() < 0.1))
        state = res.state
        assert state.tcp_m is not None
        np.testing.assert_array_equal(state.tcp_m, ik.tcp_position(state.q_rad))
        assert state.kappa == singularity.condition_number(ik.jacobian(state.q_rad))
