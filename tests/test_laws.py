"""Classical laws (IBVS, PBVS): single steps against independent NumPy implementations, options
(gain, adaptive gain, saturation, smooth start, inversion, back end), degenerate inputs, and the
closed-loop behaviour the texts describe (exponential decay, straight lines, the conundrum)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import mpcvs
from mpcvs import AdaptiveGain, ConfigurationError, IBVS, PBVS, Status
from mpcvs.controller import Observation, ServoTask
from mpcvs.geometry import pose_inverse, transform_points
from mpcvs.sim.metrics import compute_metrics

INITIAL = mpcvs.pose([0.05, -0.04, 0.9], rpy_deg=[5, -5, 40])
DESIRED = mpcvs.pose([0.0, 0.0, 0.6])
LATER = mpcvs.pose([0.03, -0.02, 0.75], rpy_deg=[2, -3, 25])
TRIANGLE = np.array([[-0.1, -0.1, 0.0], [0.1, -0.05, 0.0], [0.0, 0.1, 0.0]])


# --------------------------------------------------------------------------- helpers

class Points:
    """N image points (normalized coordinates, depths): the stacked point features written out here,
    independently of mpcvs -- value, error and the interaction rows
    [-1/Z, 0, x/Z, xy, -(1+x^2), y], [0, -1/Z, y/Z, 1+y^2, -xy, -x]."""

    def __init__(self, normalized, depths):
        self.normalized = np.asarray(normalized, dtype=float).reshape(-1, 2)
        self.depths = np.asarray(depths, dtype=float).reshape(-1)

    @classmethod
    def from_points(cls, points_camera):
        p = np.asarray(points_camera, dtype=float)
        return cls(p[:, :2] / p[:, 2:3], p[:, 2])

    @property
    def value(self):
        return self.normalized.ravel()

    def error(self, desired):
        return self.value - desired.value

    def interaction(self):
        rows = []
        for (x, y), z in zip(self.normalized, self.depths):
            rows += [[-1 / z, 0.0, x / z, x * y, -(1 + x * x), y], [0.0, -1 / z, y / z, 1 + y * y, -x * y, -x]]
        return np.array(rows)


def observation(camera, cMo, target, *, time=0.0, depths=None, pixels=None) -> Observation:
    points = transform_points(cMo, target)
    return Observation(time=time,
                       pixels=camera.project(points) if pixels is None else np.asarray(pixels, float),
                       depths=points[:, 2].copy() if depths is None else np.asarray(depths, float),
                       cMo=np.array(cMo, float), points=points, wMc=pose_inverse(cMo),
                       previous_control=np.zeros(6))


def make_task(camera, target, cdMo=DESIRED) -> ServoTask:
    desired = transform_points(cdMo, target)
    return ServoTask(camera=camera, desired_pixels=camera.project(desired), desired_depths=desired[:, 2],
                     cdMo=np.array(cdMo, float), target_points=np.array(target, float), dt=0.05)


def stepped(law, camera, cMo=INITIAL, target=None, cdMo=DESIRED, **obs):
    target = mpcvs.square_target(0.2) if target is None else target
    law.reset(make_task(camera, target, cdMo))
    return law.step(observation(camera, cMo, target, **obs))


def ibvs_reference(cMo, cdMo, target, gain, interaction="current", inversion="pinv", depth="estimated",
                   smoothed_offset=None):
    """-gain * inv(L_hat) (e - offset), from :class:`Points` and numpy.linalg."""
    f = Points.from_points(transform_points(cMo, target))
    fd = Points.from_points(transform_points(cdMo, target))
    if depth == "desired":
        f = Points(f.normalized, fd.depths)
    l_hat = {"current": f.interaction(), "desired": fd.interaction(),
             "mean": 0.5 * (f.interaction() + fd.interaction())}[interaction]
    e = f.error(fd) - (0.0 if smoothed_offset is None else smoothed_offset)
    inverse = {"pinv": np.linalg.pinv, "inverse": np.linalg.inv, "transpose": np.transpose}[inversion]
    return -gain * inverse(l_hat) @ e


def pbvs_reference(variant, cMo, cdMo, gain):
    """Seed 002's closed forms, with theta u from scipy."""
    cdMc = cdMo @ np.linalg.inv(cMo)
    rotation, translation = cdMc[:3, :3], cdMc[:3, 3]
    thetau = Rotation.from_matrix(rotation).as_rotvec()
    if variant == "cdMc":
        v = -gain * rotation.T @ translation
    else:
        t_o, t_star = cMo[:3, 3], cdMo[:3, 3]
        v = -gain * ((t_star - t_o) + np.cross(t_o, thetau))
    return np.r_[v, -gain * thetau]


def chord_deviation(path: np.ndarray, start: np.ndarray, goal: np.ndarray) -> float:
    """Largest distance of the path points from the segment start-goal, relative to its length."""
    chord = goal - start
    length = np.linalg.norm(chord)
    d = chord / length
    rel = path - start
    return float(np.linalg.norm(rel - np.outer(rel @ d, d), axis=1).max() / length)


# --------------------------------------------------------------------------- one step vs numpy

@pytest.mark.parametrize("interaction", ["current", "desired", "mean"])
def test_ibvs_step_equals_numpy_pseudo_inverse(seed002_camera, interaction):
    command = stepped(IBVS(interaction=interaction, gain=0.7), seed002_camera)
    expected = ibvs_reference(INITIAL, DESIRED, mpcvs.square_target(0.2), 0.7, interaction)
    assert command.status == Status.OK
    np.testing.assert_allclose(command.control, expected, rtol=0, atol=1e-12)


def test_ibvs_with_desired_depths_uses_z_star_in_the_current_matrix(seed002_camera):
    command = stepped(IBVS(depth="desired", gain=0.7), seed002_camera)
    expected = ibvs_reference(INITIAL, DESIRED, mpcvs.square_target(0.2), 0.7, depth="desired")
    np.testing.assert_allclose(command.control, expected, rtol=0, atol=1e-12)
    assert np.abs(expected - ibvs_reference(INITIAL, DESIRED, mpcvs.square_target(0.2), 0.7)).max() > 1e-3


def test_ibvs_reports_the_interaction_matrix_it_used(seed002_camera):
    command = stepped(IBVS(interaction="mean"), seed002_camera)
    square = mpcvs.square_target(0.2)
    f = Points.from_points(transform_points(INITIAL, square))
    fd = Points.from_points(transform_points(DESIRED, square))
    np.testing.assert_allclose(command.interaction, 0.5 * (f.interaction() + fd.interaction()), rtol=0, atol=1e-12)


def test_command_interaction_is_not_overwritten_by_the_next_step(seed002_camera):
    square = mpcvs.square_target(0.2)
    law = IBVS()
    law.reset(make_task(seed002_camera, square))
    first = law.step(observation(seed002_camera, INITIAL, square))
    kept = first.interaction.copy()
    law.step(observation(seed002_camera, LATER, square))
    np.testing.assert_array_equal(first.interaction, kept)


def test_ibvs_transpose_inversion(seed002_camera):
    command = stepped(IBVS(inversion="transpose", gain=0.3), seed002_camera)
    expected = ibvs_reference(INITIAL, DESIRED, mpcvs.square_target(0.2), 0.3, inversion="transpose")
    np.testing.assert_allclose(command.control, expected, rtol=0, atol=1e-12)


def test_ibvs_exact_inverse_with_three_points(seed002_camera):
    command = stepped(IBVS(inversion="inverse", gain=0.6), seed002_camera, target=TRIANGLE)
    expected = ibvs_reference(INITIAL, DESIRED, TRIANGLE, 0.6, inversion="inverse")
    assert command.status == Status.OK
    np.testing.assert_allclose(command.control, expected, rtol=0, atol=1e-11)
    # with three points L is square: pinv and inverse agree
    pinv = stepped(IBVS(gain=0.6), seed002_camera, target=TRIANGLE)
    np.testing.assert_allclose(pinv.control, expected, rtol=0, atol=1e-11)


def test_ibvs_inverse_with_four_points_is_refused_at_reset(seed002_camera):
    law = IBVS(inversion="inverse")
    with pytest.raises(ConfigurationError, match="inversion"):
        law.reset(make_task(seed002_camera, mpcvs.square_target(0.2)))


@pytest.mark.parametrize("variant", ["cdMc", "cMo"])
def test_pbvs_step_equals_the_closed_forms_of_seed002(seed002_camera, variant):
    command = stepped(PBVS(variant=variant, gain=0.8), seed002_camera)
    assert command.status == Status.OK
    np.testing.assert_allclose(command.control, pbvs_reference(variant, INITIAL, DESIRED, 0.8), rtol=0, atol=1e-12)


@pytest.mark.parametrize("make", [lambda b: IBVS(interaction="current", backend=b),
                                  lambda b: IBVS(interaction="desired", backend=b),
                                  lambda b: IBVS(interaction="mean", backend=b),
                                  lambda b: PBVS(variant="cdMc", backend=b),
                                  lambda b: PBVS(variant="cMo", backend=b)])
def test_c_and_casadi_backends_give_identical_twists(seed002_camera, make):
    square = mpcvs.square_target(0.2)
    c_law, ca_law = make("c"), make("casadi")  # "c" raises CompilationError if it cannot compile
    c_law.reset(make_task(seed002_camera, square))
    ca_law.reset(make_task(seed002_camera, square))
    for cMo in (INITIAL, LATER):
        obs = observation(seed002_camera, cMo, square)
        np.testing.assert_allclose(c_law.step(obs).control, ca_law.step(obs).control, rtol=1e-14, atol=1e-15)


# --------------------------------------------------------------------------- gain, saturation, smooth start

def test_adaptive_gain_numbers():
    gain = AdaptiveGain(at_zero=4.0, at_infinity=0.4, slope_at_zero=30.0)
    for x in (0.0, 0.01, 0.05, 0.1, 0.5, 1.0):
        assert gain(x) == pytest.approx(3.6 * math.exp(-30.0 * x / 3.6) + 0.4, rel=1e-14)
    assert gain(0.0) == pytest.approx(4.0, rel=1e-15)
    assert gain(100.0) == pytest.approx(0.4, rel=1e-12)
    h = 1e-7
    assert (gain(h) - gain(0.0)) / h == pytest.approx(-30.0, rel=1e-5)
    # a constant "adaptive" gain
    assert AdaptiveGain(0.5, 0.5, 1.0)(3.0) == pytest.approx(0.5, rel=1e-15)


@pytest.mark.parametrize("kwargs, field", [
    (dict(at_zero=4.0, at_infinity=0.0, slope_at_zero=30.0), "at_infinity"),
    (dict(at_zero=0.3, at_infinity=0.4, slope_at_zero=30.0), "at_zero"),
    (dict(at_zero=4.0, at_infinity=0.4, slope_at_zero=0.0), "slope_at_zero"),
    (dict(at_zero=math.inf, at_infinity=0.4, slope_at_zero=1.0), "at_zero"),
])
def test_adaptive_gain_validation_names_the_field(kwargs, field):
    with pytest.raises(ConfigurationError, match=field):
        AdaptiveGain(**kwargs)


def test_ibvs_with_adaptive_gain_scales_the_unit_gain_twist_by_gain_of_error_norm(seed002_camera):
    gain = AdaptiveGain(at_zero=4.0, at_infinity=0.4, slope_at_zero=30.0)
    square = mpcvs.square_target(0.2)
    f = Points.from_points(transform_points(INITIAL, square))
    fd = Points.from_points(transform_points(DESIRED, square))
    norm = np.linalg.norm(f.error(fd))
    adaptive = stepped(IBVS(gain=gain), seed002_camera).control
    unit = stepped(IBVS(gain=1.0), seed002_camera).control
    np.testing.assert_allclose(adaptive, gain(norm) * unit, rtol=0, atol=1e-12)
    assert 0.4 < gain(norm) < 4.0 - 1e-3  # the gain actually adapted


@pytest.mark.parametrize("make", [lambda **kw: IBVS(**kw), lambda **kw: PBVS(**kw)])
def test_saturation_keeps_the_direction_and_bounds_every_component(seed002_camera, make):
    limits = dict(max_linear=0.01, max_angular=0.02)
    bound = np.array([0.01] * 3 + [0.02] * 3)
    free = stepped(make(gain=1.0), seed002_camera).control
    saturated = stepped(make(gain=1.0, **limits), seed002_camera).control
    ratio = np.max(np.abs(free) / bound)
    assert ratio > 1.5  # the test case does saturate
    np.testing.assert_allclose(saturated, free / ratio, rtol=0, atol=1e-14)
    assert np.max(np.abs(saturated) / bound) == pytest.approx(1.0, abs=1e-12)
    cosine = saturated @ free / (np.linalg.norm(saturated) * np.linalg.norm(free))
    assert cosine == pytest.approx(1.0, abs=1e-12)
    # a twist within the bounds is left alone
    loose = stepped(make(gain=1.0, max_linear=10.0, max_angular=10.0), seed002_camera).control
    np.testing.assert_allclose(loose, free, rtol=0, atol=0)


def test_ibvs_smooth_start_first_twist_is_zero_then_follows_the_smoothed_error(seed002_camera):
    mu, gain = 2.0, 0.7
    square = mpcvs.square_target(0.2)
    law = IBVS(gain=gain, smooth_start=mu)
    law.reset(make_task(seed002_camera, square))
    first = law.step(observation(seed002_camera, INITIAL, square, time=0.0))
    np.testing.assert_allclose(first.control, np.zeros(6), rtol=0, atol=1e-15)
    e0 = Points.from_points(transform_points(INITIAL, square)).error(
        Points.from_points(transform_points(DESIRED, square)))
    for t in (0.05, 0.4, 1.5):
        command = law.step(observation(seed002_camera, LATER, square, time=t))
        expected = ibvs_reference(LATER, DESIRED, square, gain, smoothed_offset=e0 * math.exp(-mu * t))
        np.testing.assert_allclose(command.control, expected, rtol=0, atol=1e-12)
    # long after the start the law is the plain one
    late = law.step(observation(seed002_camera, LATER, square, time=60.0)).control
    np.testing.assert_allclose(late, ibvs_reference(LATER, DESIRED, square, gain), rtol=0, atol=1e-12)


def test_ibvs_smooth_start_reset_takes_a_new_e0(seed002_camera):
    square = mpcvs.square_target(0.2)
    law = IBVS(smooth_start=2.0)
    law.reset(make_task(seed002_camera, square))
    law.step(observation(seed002_camera, INITIAL, square))
    law.reset(make_task(seed002_camera, square))
    first = law.step(observation(seed002_camera, LATER, square))
    np.testing.assert_allclose(first.control, np.zeros(6), rtol=0, atol=1e-15)


@pytest.mark.parametrize("variant", ["cdMc", "cMo"])
def test_pbvs_smooth_start_starts_from_zero_and_ends_as_plain_pbvs(seed002_camera, variant):
    square = mpcvs.square_target(0.2)
    law = PBVS(variant=variant, gain=0.8, smooth_start=3.0)
    law.reset(make_task(seed002_camera, square))
    first = law.step(observation(seed002_camera, INITIAL, square, time=0.0))
    np.testing.assert_allclose(first.control, np.zeros(6), rtol=0, atol=1e-15)
    middle = law.step(observation(seed002_camera, LATER, square, time=0.2)).control
    if variant == "cdMc":  # v = -lambda R^T (t - t0 e^{-mu t}) does not involve L_theta_u
        cdMc, cdMc0 = DESIRED @ np.linalg.inv(LATER), DESIRED @ np.linalg.inv(INITIAL)
        expected_v = -0.8 * cdMc[:3, :3].T @ (cdMc[:3, 3] - cdMc0[:3, 3] * math.exp(-0.6))
        np.testing.assert_allclose(middle[:3], expected_v, rtol=0, atol=1e-12)
    late = law.step(observation(seed002_camera, LATER, square, time=60.0)).control
    np.testing.assert_allclose(late, pbvs_reference(variant, LATER, DESIRED, 0.8), rtol=0, atol=1e-12)


def test_smooth_start_run_begins_with_a_zero_twist(square_scenario):
    run = mpcvs.simulate(square_scenario(duration=0.5), IBVS(smooth_start=5.0))
    np.testing.assert_allclose(run.twist[0], np.zeros(6), rtol=0, atol=1e-15)
    assert np.linalg.norm(run.twist[1]) > 1e-4
    plain = mpcvs.simulate(square_scenario(duration=0.5), IBVS())
    assert np.linalg.norm(plain.twist[0]) > 1e-3


# --------------------------------------------------------------------------- bad settings

@pytest.mark.parametrize("make, field", [
    (lambda: IBVS(gain=0.0), "gain"),
    (lambda: IBVS(gain=-0.5), "gain"),
    (lambda: IBVS(gain=math.nan), "gain"),
    (lambda: IBVS(gain=True), "gain"),
    (lambda: PBVS(gain=0.0), "gain"),
    (lambda: PBVS(gain=-1.0), "gain"),
    (lambda: IBVS(interaction="bogus"), "interaction"),
    (lambda: IBVS(inversion="svd"), "inversion"),
    (lambda: IBVS(depth="true"), "depth"),
    (lambda: IBVS(rcond=0.0), "rcond"),
    (lambda: IBVS(max_linear=0.0), "max_linear"),
    (lambda: PBVS(max_angular=-1.0), "max_angular"),
    (lambda: IBVS(smooth_start=0.0), "smooth_start"),
    (lambda: PBVS(variant="cRo"), "variant"),
])
def test_bad_settings_raise_configuration_error_naming_the_field(make, field):
    with pytest.raises(ConfigurationError, match=field) as info:
        make()
    assert str(info.value).startswith(field)


def test_unknown_interaction_message_names_the_value():
    with pytest.raises(ConfigurationError, match="'bogus'"):
        IBVS(interaction="bogus")


def test_step_before_reset_raises():
    with pytest.raises(RuntimeError, match="reset"):
        IBVS().step(observation(mpcvs.PinholeCamera(800, 800, 320, 240, 640, 480), INITIAL,
                                mpcvs.square_target(0.2)))


# --------------------------------------------------------------------------- degenerate inputs

def _direct_task(camera, desired_pixels, desired_depths):
    n = len(desired_depths)
    return ServoTask(camera=camera, desired_pixels=np.asarray(desired_pixels, float),
                     desired_depths=np.asarray(desired_depths, float), cdMo=np.eye(4),
                     target_points=np.zeros((n, 3)), dt=0.05)


def _direct_observation(pixels, depths, time=0.0):
    n = len(depths)
    return Observation(time=time, pixels=np.asarray(pixels, float), depths=np.asarray(depths, float),
                       cMo=np.eye(4), points=np.zeros((n, 3)), wMc=np.eye(4), previous_control=np.zeros(6))


def _minimum_norm_twist(camera, pixels, depths, desired_pixels, desired_depths, interaction, gain=0.5):
    m, md = camera.to_normalized(np.asarray(pixels, float)), camera.to_normalized(np.asarray(desired_pixels, float))
    lc = Points(m, depths).interaction()
    ld = Points(md, desired_depths).interaction()
    l_hat = {"current": lc, "desired": ld, "mean": 0.5 * (lc + ld)}[interaction]
    return -gain * np.linalg.pinv(l_hat, rcond=1e-10) @ (m - md).ravel(), l_hat


@pytest.mark.parametrize("interaction", ["current", "desired", "mean"])
@pytest.mark.parametrize("case", ["collinear", "coincident"])
def test_singular_interaction_gives_the_minimum_norm_least_squares_twist(seed002_camera, interaction, case):
    depths = np.ones(4)
    if case == "collinear":  # points on one 3-D line: the rotation about it is invisible (rank 5)
        pixels = [[300, 500], [400, 500], [500, 500], [600, 500]]
        desired = [[310, 520], [410, 520], [510, 520], [610, 520]]
    else:  # two pairs of coincident points: two distinct points (rank 4)
        pixels = [[300, 500], [300, 500], [600, 400], [600, 400]]
        desired = [[310, 520], [310, 520], [610, 420], [610, 420]]
    law = IBVS(interaction=interaction)
    law.reset(_direct_task(seed002_camera, desired, depths))
    command = law.step(_direct_observation(pixels, depths))
    expected, l_hat = _minimum_norm_twist(seed002_camera, pixels, depths, desired, depths, interaction)
    assert np.linalg.matrix_rank(l_hat) < 6
    assert command.status == Status.SINGULAR
    assert np.isfinite(command.control).all()
    np.testing.assert_allclose(command.control, expected, rtol=0, atol=1e-12)
    assert np.linalg.norm(command.control) > 1e-4


def test_singular_interaction_with_smooth_start_uses_the_smoothed_error(seed002_camera):
    depths = np.ones(4)
    start = [[300, 500], [400, 500], [500, 500], [600, 500]]
    later = [[305, 505], [405, 505], [505, 505], [605, 505]]
    desired = [[310, 520], [410, 520], [510, 520], [610, 520]]
    law = IBVS(smooth_start=2.0)
    law.reset(_direct_task(seed002_camera, desired, depths))
    first = law.step(_direct_observation(start, depths, time=0.0))
    assert first.status == Status.SINGULAR
    np.testing.assert_allclose(first.control, np.zeros(6), rtol=0, atol=1e-15)
    command = law.step(_direct_observation(later, depths, time=0.2))
    m0 = seed002_camera.to_normalized(np.array(start, float))
    m, md = (seed002_camera.to_normalized(np.array(p, float)) for p in (later, desired))
    l_hat = Points(m, depths).interaction()
    smoothed = (m - md).ravel() - (m0 - md).ravel() * math.exp(-0.4)
    assert command.status == Status.SINGULAR
    np.testing.assert_allclose(command.control, -0.5 * np.linalg.pinv(l_hat, rcond=1e-10) @ smoothed,
                               rtol=0, atol=1e-12)


@pytest.mark.parametrize("interaction", ["current", "mean"])
@pytest.mark.parametrize("bad_depth", [0.0, -0.5])
def test_point_estimated_behind_the_camera_gives_invalid_input_and_zero_twist(seed002_camera, interaction,
                                                                                bad_depth):
    square = mpcvs.square_target(0.2)
    depths = transform_points(INITIAL, square)[:, 2]
    depths[2] = bad_depth
    command = stepped(IBVS(interaction=interaction), seed002_camera, depths=depths)
    assert command.status == Status.INVALID_INPUT
    np.testing.assert_array_equal(command.control, np.zeros(6))


def test_ibvs_desired_ignores_the_estimated_depths(seed002_camera):
    square = mpcvs.square_target(0.2)
    depths = -np.ones(4)
    command = stepped(IBVS(interaction="desired"), seed002_camera, depths=depths)
    assert command.status == Status.OK
    np.testing.assert_allclose(command.control, ibvs_reference(INITIAL, DESIRED, square, 0.5, "desired"), rtol=0, atol=1e-12)


def test_pbvs_non_finite_pose_gives_invalid_input_and_zero_twist(seed002_camera):
    square = mpcvs.square_target(0.2)
    law = PBVS()
    law.reset(make_task(seed002_camera, square))
    obs = observation(seed002_camera, INITIAL, square)
    obs.cMo[0, 3] = np.nan
    command = law.step(obs)
    assert command.status == Status.INVALID_INPUT
    np.testing.assert_array_equal(command.control, np.zeros(6))


def test_ibvs_never_returns_a_non_finite_twist(seed002_camera):
    rng = np.random.default_rng(11)
    desired = [[412, 412], [412, 612], [612, 612], [612, 412]]
    laws = [IBVS(interaction=i) for i in ("current", "desired", "mean")]
    for law in laws:
        law.reset(_direct_task(seed002_camera, desired, np.ones(4)))
    for trial in range(150):
        pixels = rng.uniform(0, 1024, (4, 2))
        depths = rng.uniform(-1.0, 3.0, 4)
        if trial % 5 == 0:
            pixels[1] = pixels[0]
            pixels[3] = pixels[2]
        if trial % 7 == 0:
            pixels[rng.integers(4), rng.integers(2)] = np.nan
        for law in laws:
            command = law.step(_direct_observation(pixels, depths))
            assert np.isfinite(command.control).all(), (law.name, pixels, depths)
            assert command.status in Status.ALL
            if not np.isfinite(pixels).all():  # a lost point: the visible rows, said so (issue 18)
                assert command.status != Status.OK or "1 of 4 points not visible" in command.message


# --------------------------------------------------------------------------- closed loop

def test_ibvs_error_decays_as_exp_minus_lambda_t(square_scenario):
    """With the true L and exact integration, e_{k+1} = (1 - lambda dt) e_k up to terms of second
    order in the (small) displacement, so ||e_k||/||e_0|| = (1 - lambda dt)^k. That differs from
    exp(-lambda k dt) by at most about exp(-1) lambda dt / 2 (the largest gap, near lambda t = 1),
    computed exactly below; the rest of the tolerance (5e-4) covers the nonlinearity of a 2 cm,
    5 degree displacement (measured ~7e-5)."""
    lam, dt = 1.0, 0.01
    run = mpcvs.simulate(square_scenario(dt=dt, duration=4.0, tolerance_px=1e-9), IBVS(gain=lam))
    assert run.outcome == "time_limit" and len(run) == 401
    ratio = np.linalg.norm(run.error, axis=1) / np.linalg.norm(run.error[0])
    k = np.arange(len(run))
    geometric = (1 - lam * dt) ** k
    continuous = np.exp(-lam * run.time)
    discretization = np.abs(geometric - continuous).max()
    assert discretization == pytest.approx(math.exp(-1) * lam * dt / 2, rel=0.05)
    assert np.abs(ratio - geometric).max() < 5e-4
    assert np.abs(ratio - continuous).max() < discretization + 5e-4
    assert ratio[-1] < 0.02


def test_pbvs_cdMc_moves_the_camera_on_a_straight_line(square_scenario):
    """The twist is held in the (rotating) camera frame over each step, so the sampled path bends by
    O(|w| dt) of the chord: 2e-3 for dt = 0.01 (measured ~5e-4); PBVS-cMo bends it by ~5e-2."""
    scenario = square_scenario(initial=((0.08, -0.06, 0.8), (10, -15, 50)), dt=0.01, duration=15.0,
                               tolerance_px=0.01)
    run = mpcvs.simulate(scenario, PBVS(variant="cdMc", gain=1.0))
    assert run.converged
    start, goal = run.camera_positions[0], pose_inverse(scenario.desired_pose)[:3, 3]
    assert chord_deviation(run.camera_positions, start, goal) < 2e-3
    other = mpcvs.simulate(scenario, PBVS(variant="cMo", gain=1.0))
    assert chord_deviation(other.camera_positions, start, goal) > 2e-2


def test_pbvs_cMo_moves_the_image_of_the_object_origin_on_a_straight_line(square_scenario):
    scenario = square_scenario(initial=((0.08, -0.06, 0.8), (10, -15, 50)), dt=0.01, duration=15.0,
                               tolerance_px=0.01)
    run = mpcvs.simulate(scenario, PBVS(variant="cMo", gain=1.0))
    assert run.converged
    origin = np.array([pose_inverse(w)[:3, 3] for w in run.wMc])  # c t_o at every step
    image = scenario.camera.project(origin)
    goal_image = scenario.camera.project(scenario.desired_pose[None, :3, 3])[0]
    assert chord_deviation(image, image[0], goal_image) < 2e-3
    assert chord_deviation(origin, origin[0], scenario.desired_pose[:3, 3]) < 2e-3
    other = mpcvs.simulate(scenario, PBVS(variant="cdMc", gain=1.0))
    other_image = scenario.camera.project(np.array([pose_inverse(w)[:3, 3] for w in other.wMc]))
    assert chord_deviation(other_image, other_image[0], goal_image) > 1e-2


def test_conundrum_pi_ibvs_current_retreats_along_the_optical_axis_without_rotating(problems_dir):
    scenario = mpcvs.load_scenario(problems_dir / "conundrum-pi.toml")
    run = mpcvs.simulate(scenario, IBVS(interaction="current"))
    assert run.outcome == "retreated"
    metrics = compute_metrics(run)
    start_depth = transform_points(scenario.initial_pose, scenario.target_points)[:, 2].max()
    # stopped past max_depth: the camera went back at least max_depth - start - one step
    assert metrics.max_retreat > scenario.max_depth - start_depth - 0.2
    assert metrics.max_retreat == pytest.approx(metrics.max_axial_travel, rel=1e-12)
    r0 = run.wMc[0, :3, :3]
    angles = [np.linalg.norm(Rotation.from_matrix(r0.T @ w[:3, :3]).as_rotvec()) for w in run.wMc]
    assert max(angles) < 1e-9
    axis = r0[:, 2]
    travel = run.camera_positions - run.camera_positions[0]
    lateral = travel - np.outer(travel @ axis, axis)
    assert np.abs(lateral).max() < 1e-9
    assert (travel @ axis).min() < -metrics.max_retreat + 1e-12  # backwards = against the axis
    assert np.abs(run.twist[:-1][:, [0, 1, 3, 4, 5]]).max() < 1e-12
    assert (run.twist[:-1, 2] < 0).all()


def test_ibvs_current_retreats_on_every_generated_pi_conundrum(seed002_camera):
    """README: IBVS with the current L retreats (to infinity at pi) -- not only on conundrum-pi:
    squares of 0.1-0.4 m at 0.3-1.5 m turned by pi about the optical axis (fixed seed), the camera
    goes straight back along its axis without rotating until the harness stops it (retreated)."""
    rng = np.random.default_rng(5)
    for _ in range(5):
        side, z = rng.uniform(0.1, 0.4), rng.uniform(0.3, 1.5)
        scenario = mpcvs.Scenario(name="pi", camera=seed002_camera, target_points=mpcvs.square_target(side),
                                  initial_pose=mpcvs.pose([0, 0, z], rpy_deg=[0, 0, 180]),
                                  desired_pose=mpcvs.pose([0, 0, z]))
        run = mpcvs.simulate(scenario, IBVS(interaction="current"))
        assert run.outcome == "retreated", (side, z)
        metrics = compute_metrics(run)
        assert metrics.max_retreat > scenario.max_depth - z - 0.2, (side, z)
        assert metrics.max_retreat == pytest.approx(metrics.max_axial_travel, rel=1e-9)
        assert np.abs(run.twist[:-1][:, [0, 1, 3, 4, 5]]).max() < 1e-9 and (run.twist[:-1, 2] < 0).all()


def test_conundrum_pi_pbvs_converges_rotating_in_place(problems_dir):
    run = mpcvs.simulate(mpcvs.load_scenario(problems_dir / "conundrum-pi.toml"), PBVS())
    assert run.converged
    assert compute_metrics(run).path_length < 1e-9


def test_pbvs_large_motion_pbvs_leaves_the_image_while_ibvs_converges(problems_dir):
    scenario = mpcvs.load_scenario(problems_dir / "pbvs-large-motion.toml")
    pbvs = mpcvs.simulate(scenario, PBVS())
    assert pbvs.outcome == "left_image"
    assert scenario.camera.border_distance(pbvs.pixels[-1]).min() < 0
    ibvs = mpcvs.simulate(scenario, IBVS(interaction="current"))
    assert ibvs.converged
    assert ibvs.pixel_error[-1] <= scenario.simulation.tolerance_px
    assert scenario.camera.border_distance(ibvs.pixels).min() > 0


@pytest.mark.parametrize("name", ["conundrum-160", "conundrum-pi"])
def test_conundrum_ibvs_desired_advances_towards_the_target(problems_dir, name):
    scenario = mpcvs.load_scenario(problems_dir / f"{name}.toml")
    run = mpcvs.simulate(scenario, IBVS(interaction="desired"))
    assert run.outcome == "left_image"
    assert run.twist[0, 2] > 0  # +z of the camera frame: towards the scene
    axis = run.wMc[0, :3, 2]
    forward = (run.camera_positions - run.camera_positions[0]) @ axis
    assert forward[-1] > 0.2
    assert np.all(np.diff(run.depths.mean(axis=1)) < 0)
    assert compute_metrics(run).max_retreat == 0.0


def test_conundrum_160_ibvs_current_converges_after_a_large_retreat(problems_dir):
    run = mpcvs.simulate(mpcvs.load_scenario(problems_dir / "conundrum-160.toml"), IBVS(interaction="current"))
    assert run.converged
    assert compute_metrics(run).max_retreat > 2.0
