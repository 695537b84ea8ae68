"""Replaying a recorded run: its measurements, fed again to a fresh :class:`~mpcvs.servo.Servo`.

A run records every measurement its servo received (:mod:`mpcvs.sim.run`): the measured pixels
and their visibility, the time, the joints, the odometry ``wMc``, and the control applied and the
camera twist of the period before. :func:`recorded_measurements` rebuilds them row by row;
:func:`replay` steps a servo with them and returns its commands -- for a deterministic controller
the recorded commands, bit for bit. The oracle estimators of a replay read the recorded truth
(:class:`RecordedTruth`), as they read the simulated world's during the run.
"""

from __future__ import annotations

from typing import Iterator

import numpy as np

from ..controller import Command
from ..measurement import Measurement
from ..servo import Servo
from .run import Run

__all__ = ["RecordedTruth", "recorded_measurements", "replay"]


class RecordedTruth:
    """The truth of a recorded run at one row (:class:`~mpcvs.measurement.Truth`).

    The true depths and target pose of the row set by :meth:`at`.

    Parameters
    ----------
    run : Run
        The recorded run.
    """

    def __init__(self, run: Run):
        self.run = run
        self.depths = run.depths[0]
        self.cMo = run.cMo[0]

    def at(self, k: int) -> None:
        """Point at row ``k``.

        Parameters
        ----------
        k : int
            The row.
        """
        self.depths, self.cMo = self.run.depths[k], self.run.cMo[k]


def recorded_measurements(run: Run) -> Iterator[tuple[int, Measurement]]:
    """The measurements the servo received, row by row.

    Parameters
    ----------
    run : Run
        The recorded run.

    Yields
    ------
    tuple
        ``(k, measurement)`` for every row where the servo was stepped (rows with a command).
    """
    joints = run.arrays.get("joints")
    n_controls = run.control.shape[1]
    steps = len(run) if run.meta.get("outcome") in ("non_finite", "controller_error") else len(run) - 1
    for k in range(steps):
        applied = run.applied[k - 1] if k else np.zeros(n_controls)
        twist = run.twist[k - 1] if k else np.zeros(6)
        yield k, Measurement(float(run.time[k]), run.measured[k], run.visible[k],
                             joints=None if joints is None else joints[k], wMc=run.wMc[k],
                             applied_control=applied, camera_twist=twist)


def replay(run: Run, servo: Servo, truth: RecordedTruth | None = None) -> list[Command]:
    """The commands a fresh (or just reset) ``servo`` gives for the measurements of ``run``.

    Parameters
    ----------
    run : Run
        The recorded run.
    servo : Servo
        The servo to step.
    truth : RecordedTruth, optional
        The truth its oracle estimators, if any, are bound to; it follows the rows.

    Returns
    -------
    list of Command
        One command per measurement.
    """
    commands = []
    for k, measurement in recorded_measurements(run):
        if truth is not None:
            truth.at(k)
        commands.append(servo.step(measurement).command)
    return commands
