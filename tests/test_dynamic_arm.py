"""The torque-driven two-link arm (Pelican parameters) as a rig of the ordinary loop, and the adaptive
IBVS with the depth-independent interaction matrix (seed 003 VI-C) as its controller: the rig's
RK4 step against an independent integration, energy conservation, skew symmetry, speed, and the
closed loop through :func:`mpcvs.simulate` (error to zero, V non-increasing, estimates bounded,
the numbers of the hand-written loop it replaced, a replay of its measurements to the same torques)."""

from __future__ import annotations

import time

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import mpcvs
from mpcvs.camera import PinholeCamera
from mpcvs.constraints import Constraints
from mpcvs.controller import ServoTask
from mpcvs.errors import ConfigurationError
from mpcvs.geometry import homogeneous, pose_inverse, rotation_from_rpy
from mpcvs.laws.depth_independent import (DepthIndependentAdaptiveLaw, project_with, projection_matrix,
                                          projection_of, projection_parameters, projection_regressor)
from mpcvs.registry import make_controller
from mpcvs.rigs import TorqueArmRig
from mpcvs.robots.dynamics import PELICAN, two_link_terms
from mpcvs.sim.harness import scenario_servo
from mpcvs.sim.replay import recorded_measurements
from mpcvs.world.plant import Plant

P = PELICAN
DT = 0.005
#: The target on the tip: the tip itself (the law's feature point) and two points 1 mm from it.
TIP_POINTS = np.array([[0.0, 0.0, 0.0], [1e-3, 0.0, 0.0], [0.0, 1e-3, 0.0]])


def reference_rhs(_, s, tau=(0.0, 0.0)):
    """Hand-written dynamics of the same arm (Kelly et al. 2005, ch. 5), for scipy."""
    q1, q2, d1, d2 = s
    c2, s2 = np.cos(q2), np.sin(q2)
    h11 = P.m1 * P.lc1 ** 2 + P.m2 * (P.l1 ** 2 + P.lc2 ** 2 + 2 * P.l1 * P.lc2 * c2) + P.i1 + P.i2
    h12 = P.m2 * (P.lc2 ** 2 + P.l1 * P.lc2 * c2) + P.i2
    h22 = P.m2 * P.lc2 ** 2 + P.i2
    coriolis = -P.m2 * P.l1 * P.lc2 * s2 * np.array([2 * d1 * d2 + d2 ** 2, -d1 ** 2])
    acc = np.linalg.solve([[h11, h12], [h12, h22]], np.asarray(tau) - coriolis - gravity(q1, q2))
    return [d1, d2, acc[0], acc[1]]


def gravity(q1, q2):
    return P.gravity * np.array([(P.m1 * P.lc1 + P.m2 * P.l1) * np.sin(q1) + P.m2 * P.lc2 * np.sin(q1 + q2),
                                 P.m2 * P.lc2 * np.sin(q1 + q2)])


def inertia(q2):
    c2 = np.cos(q2)
    h12 = P.m2 * (P.lc2 ** 2 + P.l1 * P.lc2 * c2) + P.i2
    return np.array([[P.m1 * P.lc1 ** 2 + P.m2 * (P.l1 ** 2 + P.lc2 ** 2 + 2 * P.l1 * P.lc2 * c2) + P.i1 + P.i2, h12],
                     [h12, P.m2 * P.lc2 ** 2 + P.i2]])


def energy(state):
    """Kinetic plus potential energy (J), written out: 1/2 dq^T H dq + U(q)."""
    q1, q2, d1, d2 = state
    potential = -P.gravity * ((P.m1 * P.lc1 + P.m2 * P.l1) * np.cos(q1) + P.m2 * P.lc2 * np.cos(q1 + q2))
    dq = np.array([d1, d2])
    return float(0.5 * dq @ inertia(q2) @ dq + potential)


def tip(q):
    """The tip (homogeneous) of the module docstring of mpcvs.robots.dynamics, written out."""
    return np.array([P.l1 * np.sin(q[0]) + P.l2 * np.sin(q[0] + q[1]),
                     -P.l1 * np.cos(q[0]) - P.l2 * np.cos(q[0] + q[1]), 0.0, 1.0])


def arm_plant(state, substeps=4):
    rig = TorqueArmRig(np.eye(4), substeps=substeps)
    return Plant(rig, state, rig.control_space(Constraints(), DT))


def run_torques(plant, torque, steps):
    zero = np.zeros(2)
    for _ in range(steps):
        plant.apply(torque(plant.x) if callable(torque) else torque, zero, DT)
    return plant.x


def test_rig_step_matches_an_independent_integration_and_conserves_energy():
    plant = arm_plant([0.8, -0.5, 0, 0])
    e0 = energy(plant.x)
    state = run_torques(plant, np.zeros(2), 400)          # 2 s of free swinging
    ref = solve_ivp(reference_rhs, (0, 2.0), [0.8, -0.5, 0, 0], rtol=1e-11, atol=1e-12).y[:, -1]
    assert np.abs(state - ref).max() < 1e-6
    assert abs(energy(state) - e0) < 1e-8 * abs(e0)
    torque = np.array([1.5, -0.4])
    state = run_torques(arm_plant([0.3, 0.2, 0, 0]), torque, 200)
    ref = solve_ivp(reference_rhs, (0, 1.0), [0.3, 0.2, 0, 0], args=(torque,), rtol=1e-11, atol=1e-12).y[:, -1]
    assert np.abs(state - ref).max() < 1e-6
    coarse = run_torques(arm_plant([0.3, 0.2, 0, 0], substeps=1), torque, 200)
    assert np.abs(coarse - ref).max() > 10 * np.abs(state - ref).max()   # the sub-steps are used


def test_gravity_compensation_holds_the_arm_and_hdot_minus_2c_is_skew():
    state = run_torques(arm_plant([0.7, 0.9, 0, 0]), lambda x: gravity(x[0], x[1]), 100)
    assert np.abs(state - [0.7, 0.9, 0, 0]).max() < 1e-12
    q, dq = ca.SX.sym("q", 2), ca.SX.sym("dq", 2)
    t = two_link_terms(PELICAN, q, dq)
    hdot = ca.jtimes(t["H"], q, dq)
    n = ca.Function("n", [q, dq], [hdot - 2 * t["C"]])
    value = np.array(n([0.4, 1.1], [0.7, -1.3]))
    assert np.abs(value + value.T).max() < 1e-12
    h = ca.Function("h", [q, dq], [t["H"]])
    assert np.allclose(np.array(h([0.4, 1.1], [0, 0])), inertia(1.1), atol=1e-14)


def test_arm_simulation_is_over_100_times_faster_than_real_time():
    plant = arm_plant([0.8, -0.5, 0, 0])
    best = np.inf
    for _ in range(3):
        start = time.perf_counter()
        run_torques(plant, np.zeros(2), 1000)              # 5 s simulated
        best = min(best, time.perf_counter() - start)
    assert 5.0 / best > 100, f"{5.0 / best:.0f} x real time"


def test_rig_camera_twist_is_the_relative_motion_of_the_tip():
    """The plant's recorded twist: -(cRb J_tip dq, 0), the finite difference of the tip seen from
    the camera; and the twist laws refuse the rig, once, with the rig's reason."""
    bMc = homogeneous(rotation_from_rpy(0.3, -0.2, 0.5), np.array([0.1, -0.2, 1.0]))
    rig = TorqueArmRig(bMc)
    x = np.array([0.4, 0.7, 0.3, -0.8])
    twist = rig.camera_jacobian(x) @ rig.jacobian_input(x, np.array([5.0, -3.0]))
    h = 1e-7
    seen = [(pose_inverse(bMc) @ tip(x[:2] + s * h * x[2:]))[:3] for s in (1, -1)]
    assert np.allclose(twist[:3], -(seen[0] - seen[1]) / (2 * h), atol=1e-7) and not twist[3:].any()
    task = ServoTask(camera=PinholeCamera(fx=800, fy=800, u0=320, v0=240, width=640, height=480),
                     desired_pixels=np.zeros((3, 2)), desired_depths=np.ones(3), cdMo=np.eye(4),
                     target_points=TIP_POINTS, dt=DT, control=rig.control_space(Constraints(), DT), rig=rig)
    for name in ("ibvs-current", "qp-mpc"):
        controller = make_controller(name)
        assert "no xi = J(x) u" in controller.serves(rig)
        with pytest.raises(ConfigurationError, match="cannot serve the torque-arm rig.*joint torque"):
            controller.reset(task)
    assert make_controller("ibvs-current").serves(mpcvs.rigs.FreeCamera()) == ""


@pytest.fixture(scope="module")
def setup():
    # the image is large enough for the tip's whole path (the projection M does not depend on its size)
    cam = PinholeCamera(fx=800, fy=800, u0=320, v0=240, width=1280, height=960)
    bMc = homogeneous(np.diag([1.0, -1.0, -1.0]) @ rotation_from_rpy(*np.radians([8, -6, 3])),
                      np.array([0.05, -0.2, 1.0]))
    m_true = projection_of(cam, pose_inverse(bMc))
    guess = PinholeCamera(fx=1000, fy=950, u0=300, v0=260, width=640, height=480)
    m_guess = projection_of(guess, pose_inverse(homogeneous(np.diag([1.0, -1.0, -1.0]), np.array([0.0, -0.25, 1.1]))))
    xs = np.array([tip(c) for c in [(0.2, 0.3), (1.0, 0.2), (0.5, 1.2), (1.3, 0.9), (0.1, 1.5)]])
    ps = np.array([project_with(m_true, x) for x in xs])
    rig = TorqueArmRig(bMc)
    x0, xd = np.array([0.3, 0.4, 0, 0]), np.array([0.9, 0.6, 0, 0])
    scenario = mpcvs.Scenario(name="torque-arm", camera=cam, target_points=TIP_POINTS,
                              initial_pose=rig.camera_target(x0), desired_pose=rig.camera_target(xd),
                              simulation=mpcvs.SimulationSettings(dt=DT, duration=6.0, tolerance_px=1e-9),
                              rig=rig, initial_state=x0)
    return m_true, m_guess, (xs, ps), project_with(m_true, tip((0.9, 0.6))), scenario


def test_regressor_gives_the_sample_error(setup):
    m_true, m_guess, (xs, ps), _, _ = setup
    phi, phi_hat = projection_parameters(m_true), projection_parameters(m_guess)
    mh = projection_matrix(phi_hat)
    for x, p in zip(xs, ps):
        ph = np.append(p, 1.0)
        direct = ph * (mh[2] @ x) - mh @ x              # eq. 79
        assert np.allclose(direct, projection_regressor(x, p) @ (phi - phi_hat), atol=1e-9)


def test_adaptive_law_drives_the_image_error_to_zero(setup):
    m_true, m_guess, samples, desired, scenario = setup
    assert np.allclose(scenario.desired_pixels()[0], desired, atol=1e-9)

    def law():
        return DepthIndependentAdaptiveLaw(m_guess, samples, k1=2.0, b=1e-3, k3=1e-5, adaptation=10.0)

    run = mpcvs.simulate(scenario, law(), stall_detection=False)
    assert run.meta["outcome"] == "time_limit" and len(run) == 1201 and run.meta["needs"] == ["joints"]
    assert run.meta["robot"]["kind"] == "torque-arm" and run.meta["robot"]["integrator"] == "rk4"
    error = np.linalg.norm(run.pixels[:, 0] - desired, axis=1)
    # the numbers of the hand-written loop this run replaced (sim/eye_to_hand.py, before issue 23)
    assert error[0] == pytest.approx(292.94772835332884, rel=1e-12)
    assert error[-1] == pytest.approx(6.48655523327995e-06, rel=1e-4)
    assert np.allclose(run.joints[-1, :2], [0.8999999506000734, 0.6000000922944339], atol=1e-12)
    assert error[0] > 250 and error[-1] < 0.05
    # the estimate per step, from the run's measurements replayed through a fresh servo: the
    # same torques bit for bit, and phi_hat after each step
    servo = scenario_servo(scenario, law())
    phis = [servo.controller.phi.copy()]
    for k, measurement in recorded_measurements(run):
        assert np.array_equal(servo.step(measurement).control, run.control[k])
        phis.append(servo.controller.phi.copy())
    phis = np.array(phis)
    assert phis[-1][:3] == pytest.approx([908.9041926355635, -0.17122408682697893, -272.7272727272727], rel=1e-6)
    # V = 1/2 dq^T H dq + 1/2 cz e^T B e + 1/2 phi~^T Gamma phi~ (Gamma = 1 / adaptation)
    m_norm = m_true / m_true[2, 3]
    phi = projection_parameters(m_true)
    b, gain = 1e-3, 10.0
    v = []
    for k in range(len(run)):
        q1, q2, d1, d2 = run.joints[k]
        dq = np.array([d1, d2])
        e = run.pixels[k, 0] - desired
        tilde = phi - phis[k]
        v.append(0.5 * dq @ inertia(q2) @ dq + 0.5 * (m_norm[2] @ tip((q1, q2))) * b * e @ e
                 + 0.5 * tilde @ (tilde / gain))
    v = np.array(v)
    assert np.all(np.diff(v) <= 1e-3 * v[0])             # non-increasing up to the sampling
    tilde = phi - phis
    assert np.all(np.sum(tilde ** 2 / gain, axis=1) <= 2 * v[0])   # bounded estimates


def test_a_scenario_file_expresses_the_torque_driven_arm(setup):
    """The ``[rig]`` table of a scenario file with ``kind = "torque-arm"``: the camera placed where
    it sees the tip at ``[initial]`` in ``initial_state`` (TorqueArmRig.placed), the goal of
    ``desired_state``; the run is the one of the scenario built in Python."""
    from mpcvs.geometry import thetau_from_rotation
    from mpcvs.sim.loader import scenario_from_dict

    _, m_guess, samples, desired, scenario = setup
    cMo = scenario.initial_pose
    data = {"name": "torque-arm",
            "camera": {"fx": 800, "fy": 800, "u0": 320, "v0": 240, "width": 1280, "height": 960},
            "target": {"points": TIP_POINTS.tolist()},
            "initial": {"translation": cMo[:3, 3].tolist(),
                        "thetau_deg": np.degrees(thetau_from_rotation(cMo[:3, :3])).tolist()},
            "rig": {"kind": "torque-arm", "initial_state": [0.3, 0.4, 0, 0], "desired_state": [0.9, 0.6, 0, 0],
                    "substeps": 4},
            "simulation": {"dt": DT, "duration": 1.0, "tolerance_px": 1e-9}}
    loaded = scenario_from_dict(data, source="torque-arm.toml")
    assert isinstance(loaded.rig, TorqueArmRig) and np.allclose(loaded.rig.bMc, scenario.rig.bMc, atol=1e-12)
    assert np.allclose(loaded.desired_pixels()[0], desired, atol=1e-9)
    law = {"k1": 2.0, "b": 1e-3, "k3": 1e-5, "adaptation": 10.0}
    runs = [mpcvs.simulate(s, DepthIndependentAdaptiveLaw(m_guess, samples, **law), duration=1.0,
                           stall_detection=False) for s in (loaded, scenario)]
    assert np.allclose(runs[0].pixels, runs[1].pixels, atol=1e-8) and np.allclose(runs[0].joints, runs[1].joints,
                                                                                   atol=1e-10)
    data["rig"]["initial_state"], data["rig"]["desired_state"] = [0.3, 0.4], [0.9, 0.6]
    with pytest.raises(mpcvs.errors.ScenarioError, match="initial_state.*4 finite numbers"):
        scenario_from_dict(data, source="torque-arm.toml")


def test_adaptive_law_holds_the_arm_on_a_lost_tip_and_refuses_other_rigs(setup):
    _, m_guess, samples, _, scenario = setup
    servo = scenario_servo(scenario, DepthIndependentAdaptiveLaw(m_guess, samples, k1=2.0))
    state = np.array([0.3, 0.4, 0.5, -0.2])
    out = servo.step(mpcvs.Measurement(0.0, np.full((3, 2), np.nan), np.zeros(3, bool), joints=state))
    assert out.status == "invalid_input"
    assert np.allclose(out.control, gravity(0.3, 0.4) - 2.0 * state[2:], atol=1e-12)
    assert np.isnan(out.observation.depths).all() and np.isnan(out.observation.cMo).all()
    with pytest.raises(ConfigurationError, match="cannot serve the free rig: it commands the joint torques"):
        mpcvs.simulate(_free_scenario(), DepthIndependentAdaptiveLaw(m_guess, samples))


def _free_scenario():
    return mpcvs.Scenario(name="free", camera=PinholeCamera(fx=800, fy=800, u0=320, v0=240, width=640, height=480),
                          target_points=mpcvs.square_target(0.2), initial_pose=mpcvs.pose([0, 0, 1.2]),
                          desired_pose=mpcvs.pose([0.05, 0, 1.0]))


def test_law_refuses_bad_samples_and_matrices(setup):
    m_true, _, (xs, ps), _, _ = setup
    with pytest.raises(ConfigurationError, match="samples"):
        DepthIndependentAdaptiveLaw(m_true, (xs[:3], ps[:3]))
    bad = m_true.copy()
    bad[2, 3] = 0.0
    with pytest.raises(ConfigurationError, match="m34"):
        DepthIndependentAdaptiveLaw(bad, (xs, ps))
    with pytest.raises(ConfigurationError, match="adaptation"):
        DepthIndependentAdaptiveLaw(m_true, (xs, ps), adaptation=-1.0)
