r"""Campaigns from images: success from rendered frames against ideal points, detector failures
told apart, and the oscillation of a delayed loop.

*Outcome of a run from images* (:func:`image_outcome`): ``"success"`` when the run is a success
(:func:`~mpcvs.analysis.campaign.is_success`); ``"detector_failed"`` when it is not, the sensor
rendered frames (``[sensor] kind = "image"``) and the detector missed a feature that was in the image (its true pixel at least :data:`MISSED_MARGIN_PX`
inside the border) in one of the last :data:`LAST_STEPS` steps or in at least a fifth of the
steps: the controller was left without a measurement, which says nothing about the law; else the
run's own outcome (``left_image``, ``time_limit`` ...).

*Oscillation* (:func:`oscillation`): the most sign changes of one pixel-error coordinate along the
run, counting only samples farther than ``floor`` px from the goal (a path that crosses the goal
once is not an oscillation), and the rebound, the largest rise of the pixel error above its
smallest value so far (px; zero for a monotone approach). A delayed proportional loop
:math:`e_{k+1} = e_k - \lambda\Delta t\,e_{k-d}` has complex dominant poles once
:math:`\lambda\Delta t > d^d/(d+1)^{d+1}` and is unstable beyond
:math:`2\sin(\pi/(2(2d+1)))` (:func:`delayed_loop_bounds`).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any, Callable, Sequence

import numpy as np

from ..camera import PinholeCamera
from ..geometry import transform_points
from ..registry import make_controller
from ..sim.harness import simulate
from ..sim.run import Run
from ..sim.scenario import Scenario, pose
from .campaign import run_row

__all__ = ["image_outcome", "oscillation", "delayed_loop_bounds", "random_tag_poses", "success_campaign",
           "latency_sweep", "MISSED_MARGIN_PX", "LAST_STEPS"]

#: A feature this far inside the image (px) is one a detector should see.
MISSED_MARGIN_PX = 2.0
#: A miss in this many last steps of a failed run makes it the detector's failure.
LAST_STEPS = 5


def _missed(run: Run) -> np.ndarray:
    """Per step: the detector missed a feature whose true pixel was inside the image."""
    camera = run.meta["camera"]
    u, v = run.pixels[..., 0], run.pixels[..., 1]
    inside = np.minimum(np.minimum(u, camera["width"] - u), np.minimum(v, camera["height"] - v)) >= MISSED_MARGIN_PX
    return (inside & ~run.visible.astype(bool)).any(axis=1)


def image_outcome(run: Run) -> str:
    """The outcome of a run from images (module docstring).

    Parameters
    ----------
    run : Run
        A finished run.

    Returns
    -------
    str
        ``"success"``, ``"detector_failed"`` or the run's own outcome.
    """
    if run_row(run)["success"]:
        return "success"
    missed = _missed(run)
    from_images = run.meta.get("sensor", {}).get("kind") == "image"
    if from_images and len(missed) and (missed[-LAST_STEPS:].any() or missed.mean() >= 0.2):
        return "detector_failed"
    return str(run.meta["outcome"])


def oscillation(run: Run, floor: float = 1.0) -> tuple[int, float]:
    """The oscillation of the run's pixel error (module docstring).

    Parameters
    ----------
    run : Run
        A finished run.
    floor : float, optional
        Samples at most this far from the goal (px) count no sign change.

    Returns
    -------
    tuple
        ``(sign_changes, rebound_px)``: the most sign changes of one pixel-error coordinate, and
        the largest rise of the pixel error above its smallest value so far (px).
    """
    n = len(run)
    e = (run.pixels[:n] - np.asarray(run.meta["desired_pixels"])).reshape(n, -1)
    most = 0
    for coordinate in e.T:
        s = np.sign(coordinate[np.abs(coordinate) > floor])
        most = max(most, int((s[1:] != s[:-1]).sum()))
    error = run.pixel_error[:n]
    return most, float(np.max(error - np.minimum.accumulate(error)))


def delayed_loop_bounds(d: int) -> tuple[float, float]:
    r"""The gains at which the delayed loop overshoots and goes unstable.

    The loop :math:`e_{k+1} = e_k - \lambda\Delta t\,e_{k-d}` (module docstring).

    Parameters
    ----------
    d : int
        The delay (control periods, >= 0).

    Returns
    -------
    tuple of float
        ``(overshoot, stability)``: the :math:`\lambda\Delta t` beyond which the loop has complex
        dominant poles, :math:`d^d/(d+1)^{d+1}` (1 for d = 0: the undelayed loop overshoots only
        past :math:`\lambda\Delta t = 1`), and beyond which it is unstable,
        :math:`2\sin(\pi/(2(2d+1)))`.
    """
    return (d ** d / (d + 1) ** (d + 1) if d else 1.0), 2.0 * np.sin(np.pi / (2 * (2 * d + 1)))


def random_tag_poses(camera: PinholeCamera, side: float, n: int, seed: int, *, depth: tuple[float, float] = (0.5, 0.9),
                     tilt_deg: float = 15.0, turn_deg: float = 60.0, margin_px: float = 30.0) -> list[np.ndarray]:
    """Random initial poses ``cMo`` of a square tag, each with every corner inside the image.

    Parameters
    ----------
    camera : PinholeCamera
        The camera.
    side : float
        The tag's side (m).
    n : int
        How many poses.
    seed : int
        The random seed.
    depth : tuple of float, optional
        The range of the uniform depth (m); offsets go up to a fifth of the depth.
    tilt_deg : float, optional
        The largest tilt (degrees).
    turn_deg : float, optional
        The largest turn about the optical axis (degrees).
    margin_px : float, optional
        How far inside the image every corner must be (px).

    Returns
    -------
    list of numpy.ndarray
        ``n`` poses (4x4).
    """
    rng = np.random.default_rng(seed)
    a = side / 2
    corners = np.array([[-a, -a, 0], [a, -a, 0], [a, a, 0], [-a, a, 0]])
    poses: list[np.ndarray] = []
    while len(poses) < n:
        z = rng.uniform(*depth)
        cMo = pose([rng.uniform(-0.2, 0.2) * z, rng.uniform(-0.15, 0.15) * z, z],
                   rpy_deg=rng.uniform([-tilt_deg, -tilt_deg, -turn_deg], [tilt_deg, tilt_deg, turn_deg]))
        if camera.border_distance(camera.project(transform_points(cMo, corners))).min() >= margin_px:
            poses.append(cMo)
    return poses


def success_campaign(scenario: Scenario, poses: Sequence[np.ndarray], specs: Sequence[str],
                     sensors: dict[str, Any], *, progress: Callable[[str], None] | None = None) -> Any:
    """The success campaign from images: the scenario from each initial pose, sensor and controller.

    Parameters
    ----------
    scenario : Scenario
        The scenario.
    poses : sequence of numpy.ndarray
        Initial poses ``cMo`` (4x4), e.g. :func:`random_tag_poses`.
    specs : sequence of str
        Controller specs.
    sensors : dict
        Sensors by name (:class:`~mpcvs.world.image_sensor.SensorSettings`).
    progress : callable, optional
        Called with a line per run.

    Returns
    -------
    pandas.DataFrame
        One row per (pose, sensor, controller); columns ``pose``, ``sensor``, ``controller``,
        ``outcome`` (:func:`image_outcome`), ``converged_at`` (s, NaN unless a success),
        ``final_error_px``.
    """
    import pandas as pd

    rows = []
    for i, initial in enumerate(poses):
        for name, sensor in sensors.items():
            case = replace(scenario, initial_pose=np.asarray(initial, float), sensor=sensor)
            for spec in specs:
                run = simulate(case, make_controller(spec), conditioning=False)
                outcome = image_outcome(run)
                rows.append({"pose": i, "sensor": name, "controller": spec, "outcome": outcome,
                             "converged_at": float(run.time[-1]) if outcome == "success" else float("nan"),
                             "final_error_px": float(run.pixel_error[-1])})
                if progress is not None:
                    progress(f"pose {i} {name} {spec}: {outcome}")
    return pd.DataFrame(rows)


def latency_sweep(scenario: Scenario, specs: Sequence[str], frames: Sequence[int], frame_rate: float = 30.0) -> Any:
    """The scenario on its sensor with each latency, for each controller.

    Parameters
    ----------
    scenario : Scenario
        The scenario.
    specs : sequence of str
        Controller specs.
    frames : sequence of int
        Latencies (frames).
    frame_rate : float, optional
        The camera's frame rate (Hz).

    Returns
    -------
    pandas.DataFrame
        One row per (latency in frames, controller): ``outcome``, ``sign_changes``,
        ``rebound_px`` (:func:`oscillation`).
    """
    import pandas as pd

    rows = []
    for d in frames:
        timing = replace(scenario.sensor.timing, frame_rate=frame_rate, latency_frames=int(d))
        case = replace(scenario, sensor=replace(scenario.sensor, timing=timing))
        for spec in specs:
            run = simulate(case, make_controller(spec), conditioning=False, stall_detection=False)
            changes, rebound = oscillation(run)
            rows.append({"latency_frames": int(d), "controller": spec, "outcome": run.meta["outcome"],
                         "sign_changes": changes, "rebound_px": rebound})
    return pd.DataFrame(rows)
