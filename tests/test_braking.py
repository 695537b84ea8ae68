"""The arm's drive brakes within its acceleration bound before a position limit and stops at it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mpcvs.robots.joints import braking_speed, drive_velocity
from mpcvs.world.plant import Plant
from mpcvs.sim.harness import simulate
from mpcvs.sim.loader import load_scenario
from mpcvs.registry import make_controller

PANDA = Path(__file__).resolve().parents[1] / "problems" / "panda-eye-in-hand-joint-limit.toml"
TOL = 1e-9


def test_the_braking_speed_is_the_staircase_that_ends_at_the_limit() -> None:
    """V(a dt^2 m (m+1) / 2) = m a dt for whole m (the staircase m a dt, ..., a dt covers d); V is
    the invariant bound V(d - dt V(d)) = V(d) - a dt; it tends to sqrt(2 a d) as dt -> 0; the last
    period never crosses (V dt <= d); no limit (d = inf) gives inf."""
    a, dt = 12.5, 0.05
    for m in range(1, 30):
        d = a * dt * dt * m * (m + 1) / 2
        assert braking_speed(np.array([d]), np.array([a]), dt)[0] == pytest.approx(m * a * dt, rel=1e-12)
    d = np.linspace(0.0, 3.0, 301)
    v = braking_speed(d, np.full_like(d, a), dt)
    assert (v * dt <= d + 1e-15).all() and (np.diff(v) > 0).all()
    big = d > a * dt * dt
    np.testing.assert_allclose(braking_speed(d - dt * v, np.full_like(d, a), dt)[big], v[big] - a * dt,
                               rtol=1e-9, atol=1e-12)
    fine = braking_speed(np.array([0.3]), np.array([a]), 1e-5)[0]
    assert fine == pytest.approx(np.sqrt(2 * a * 0.3), rel=1e-4)
    assert braking_speed(np.array([np.inf]), np.array([a]), dt)[0] == np.inf
    assert braking_speed(np.array([0.2]), np.array([np.inf]), dt)[0] == pytest.approx(0.2 / dt)
    assert braking_speed(np.array([-0.1]), np.array([a]), dt)[0] == 0.0


def test_the_panda_elbow_commanded_at_full_speed_brakes_and_stops_at_its_limit() -> None:
    """The issue's case: the elbow (joint 4, |qdd| <= 12.5 rad/s^2, |qd| <= 2.175 rad/s) commanded
    at full speed toward its upper limit from 0.6 rad below it. The measured acceleration never
    exceeds 12.5 rad/s^2 (the old plant stopped it within one period at 14.8), the position never
    exceeds the limit and reaches it, and every step the limit slowed the joint is recorded."""
    scenario = load_scenario(PANDA)
    rig, dt = scenario.servo_task(scenario.camera).rig, scenario.simulation.dt
    limits = rig.arm.limits
    q0 = scenario.initial_state.copy()
    q0[3] = limits.upper[3] - 0.6
    plant = Plant(rig, q0, rig.control_space(scenario.constraints, dt))
    command = np.zeros(7)
    command[3] = limits.velocity[3]
    previous = np.zeros(7)
    rows = 60
    arrays = {"joint_velocity": np.zeros((rows, 7)), "joint_limit_contact": np.zeros((rows, 7), bool),
              "velocity_clipped": np.zeros(rows, bool), "acceleration_clipped": np.zeros(rows, bool)}
    positions = [plant.x[3]]
    for k in range(rows):
        applied, _, clipped = plant.apply(command, previous, dt)
        plant.record(arrays, k)
        assert clipped == (not np.allclose(applied, command, rtol=0, atol=0))
        previous = applied
        positions.append(plant.x[3])
    velocity = np.vstack([np.zeros((1, 7)), arrays["joint_velocity"]])
    acceleration = np.abs(np.diff(velocity, axis=0)) / dt
    assert acceleration[:, 3].max() <= limits.acceleration[3] * (1 + TOL)
    assert acceleration[:, 3].max() == pytest.approx(limits.acceleration[3])      # it does brake hard
    assert np.abs(velocity[:, 3]).max() <= limits.velocity[3] * (1 + TOL)
    positions = np.array(positions)
    assert (positions <= limits.upper[3]).all()
    assert positions[-1] == pytest.approx(limits.upper[3], abs=1e-12) and velocity[-1, 3] == 0.0
    braked = velocity[1:, 3] < command[3] - 1e-12
    accelerating = arrays["acceleration_clipped"]
    # every step the drive lowered the command is recorded: as an acceleration clip (the start)
    # or as the position limit acting on joint 4 (braking, then stopped)
    assert (braked <= (accelerating | arrays["joint_limit_contact"][:, 3])).all()
    assert arrays["joint_limit_contact"][:, 3].sum() >= 10 and accelerating[:3].all()
    assert not arrays["joint_limit_contact"][:, [0, 1, 2, 4, 5, 6]].any()


def test_a_closed_loop_panda_run_stays_inside_every_joint_limit() -> None:
    """The classical law drives the elbow into its limit (test_arms): the recorded peak joint
    acceleration is within its bound and the clips are counted in the metrics."""
    scenario = load_scenario(PANDA)
    run = simulate(scenario, make_controller("joint-current"), duration=6.0)
    metrics = run.meta["metrics"]
    assert metrics["peak_joint_acceleration"] <= 1 + TOL and metrics["peak_joint_speed"] <= 1 + TOL
    assert metrics["joint_limit_steps"] > 0 and metrics["joint_limit_margin"] == pytest.approx(0.0, abs=1e-9)
    limits = scenario.servo_task(scenario.camera).rig.arm.limits
    assert (run.joints <= limits.upper).all() and (run.joints >= limits.lower).all()


@settings(max_examples=150, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 7), dt=st.floats(0.001, 0.2),
       steps=st.integers(5, 80))
def test_random_drives_hold_every_limit_and_record_every_clip(seed: int, n: int, dt: float, steps: int) -> None:
    """Random limits, speeds, accelerations, starting points and commands (wild ones included):
    positions stay inside the limits, speeds inside the speed box, velocity changes inside the
    acceleration box, and the velocity differs from the command only when a clip is recorded."""
    rng = np.random.default_rng(seed)
    lower = rng.uniform(-3, 0, n)
    upper = lower + rng.uniform(0.01, 4, n)
    speed, accel = rng.uniform(0.1, 4, n), rng.uniform(0.5, 30, n)
    if rng.uniform() < 0.3:
        lower[0], upper[0] = -np.inf, np.inf
    q = np.where(np.isfinite(lower), rng.uniform(np.fmax(lower, -5), np.fmin(upper, 5)), 0.0)
    previous = np.zeros(n)
    toward = rng.choice([-1.0, 1.0], n)
    for _ in range(steps):
        if rng.uniform() < 0.5:
            command = toward * speed * rng.uniform(0.5, 3.0)   # push at (or beyond) full speed
        else:
            command = rng.normal(0, 5, n)
        v, clips = drive_velocity(q, previous, command, dt, lower, upper, speed, accel)
        assert (np.abs(v) <= speed * (1 + TOL)).all()
        assert (np.abs(v - previous) <= accel * dt * (1 + TOL) + 1e-12).all()
        if not np.array_equal(v, command):    # the drive passes an admissible command unchanged
            assert clips.any
        q_next = q + dt * v
        assert (q_next <= upper + 1e-12).all() and (q_next >= lower - 1e-12).all()
        q, previous = np.clip(q_next, lower, upper), v
    # held toward the limits long enough, every finite-limited joint ends at its limit at rest
    finite = np.isfinite(lower)
    limit = np.where(toward > 0, upper, lower)
    for _ in range(int(2 * (4 / 0.1 + 30 / (0.5 * dt))) + 10):
        v, _ = drive_velocity(q, previous, toward * speed, dt, lower, upper, speed, accel)
        q, previous = np.clip(q + dt * v, lower, upper), v
        if np.all(v[finite] == 0) and np.allclose(q[finite], limit[finite], rtol=0, atol=1e-12):
            break
    np.testing.assert_allclose(q[finite], limit[finite], atol=1e-9)
