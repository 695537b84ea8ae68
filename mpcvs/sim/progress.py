r"""Whether a run still makes progress: the ``stalled`` and ``unreachable`` outcomes.

:class:`ProgressMonitor` is fed, at every step, the time, the pixel error and the constraints
active at that step (:func:`active_constraints`). With :math:`b(t) = \min_{s \le t} e(s)` the
best pixel error so far (so noise and oscillations neither hide nor fake progress), the error
**has stopped decreasing** at time :math:`t \ge W` when

.. math:: b(t) > (1 - f)\, b(t - W), \quad b(t) > \text{tolerance}
          \quad\text{and}\quad \max_i \lVert p_i(t) - p_i(t - W)\rVert \le \max(d, f\, b(t)),

that is, over the last :math:`W` = :data:`STALL_WINDOW` seconds the best error fell by less than
the fraction :math:`f` = :data:`STALL_FRACTION` (an exponential decrease slower than
:math:`-\ln(1-f)/W \approx 0.005` per second) and the image stood still: no feature point
:math:`p_i` (pixels) moved by more than :math:`d` = :data:`STILL_PX` or :math:`f` of the error
(a transient in which the error grows while the camera moves, as an adaptive law's, is not a
stall; the image need not be still for ``unreachable``, below). The rule reads the pixel error, which is the task's error only for an image-point task:
for a controller servoing other features (ellipses, moments, a pose), whose goal may leave the
pixel error above the tolerance by design, it is not applied. Then:

* **no constraint active** at any step of the window (no joint at a position limit or within the
  scenario's joint margin, no speed or acceleration clip of the drive, no feature within the
  image margin) and every step ``ok`` (a step the controller reported otherwise, e.g.
  ``singular_interaction``, already says why): nothing explains the stall, and the run ends
  ``stalled`` (the goal may still be out of reach: for an arm that is checked first, below);
* **an arm**: the goal is checked by inverse kinematics inside the joint limits
  (:func:`~mpcvs.robots.reach.reach`, from the current, initial and desired joints and random
  starts); when no configuration puts the camera at the goal the run ends ``unreachable`` with
  the residual (m, rad) that stays;
* **a constraint active (or a non-ok step) and the goal reachable**: the constraint may still
  release, so the run goes on; if it ends at the time limit its message says since when the error has stopped
  decreasing and which constraints were active (a joint at its limit, the drive saturating ...).

The steps of the window whose status was ``ok`` are marked with the outcome (``stalled`` or
``unreachable``) when the run ends on it, so the per-step statuses say it too.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

__all__ = ["ProgressMonitor", "RunProgress", "Verdict", "active_constraints", "STALL_WINDOW", "STALL_FRACTION",
           "STILL_PX"]

#: W: the window (s) over which the best error must fall by STALL_FRACTION.
STALL_WINDOW = 2.0
#: f: the fraction of the best error that must go in a window.
STALL_FRACTION = 0.01
#: d: a still image moves no feature by more than this (px) in a window.
STILL_PX = 1.0


@dataclass(frozen=True)
class Verdict:
    """Why a run must end before its time limit.

    Attributes
    ----------
    outcome : str
        ``"stalled"`` or ``"unreachable"``.
    message : str
        What the run's metadata says about it.
    since : float
        The time (s) from which the window that showed it starts.
    """

    outcome: str
    message: str
    since: float


def active_constraints(saturated: bool, contact: np.ndarray | None, joints: np.ndarray | None,
                       lower: np.ndarray | None, upper: np.ndarray | None, joint_margin: float,
                       min_border: float, margin_px: float, status: str = "ok") -> tuple[str, ...]:
    """The names of the constraints active at a step.

    Parameters
    ----------
    saturated : bool
        Whether the plant clipped the command.
    contact : numpy.ndarray or None
        Per joint, whether a position limit stopped it (None: no joints).
    joints : numpy.ndarray or None
        The joints now (None: no joints).
    lower : numpy.ndarray or None
        The joints' lower limits.
    upper : numpy.ndarray or None
        The joints' upper limits.
    joint_margin : float
        A joint within ``joint_margin`` + 1e-6 of a limit is at it.
    min_border : float
        The smallest distance of a feature to the image border (px).
    margin_px : float
        A feature within ``margin_px`` + 1 px of the border makes the image margin active.
    status : str, optional
        The controller's status of the step.

    Returns
    -------
    tuple of str
        ``"drive clip"``, ``"joint i at its limit"`` (1-based), ``"image margin"`` and
        ``"<status> steps"`` for a step the controller did not report ``ok``, those that apply.
    """
    names: list[str] = ["drive clip"] if saturated else []
    if status != "ok":
        names.append(f"{status} steps")
    if joints is not None and lower is not None and upper is not None:
        near = (joints <= lower + joint_margin + 1e-6) | (joints >= upper - joint_margin - 1e-6)
        if contact is not None:
            near = near | contact
        names += [f"joint {i + 1} at its limit" for i in np.flatnonzero(near)]
    if min_border < margin_px + 1.0:
        names.append("image margin")
    return tuple(names)


class ProgressMonitor:
    """The stall rule of the module docstring, fed one step at a time.

    Parameters
    ----------
    dt : float
        The control period (s).
    tolerance : float
        The run's convergence tolerance (px): no stall below it.
    reachable : callable or None
        ``reachable() -> (bool, residual)``, asked once, when the error first stops decreasing
        (an inverse kinematics search for an arm); None for a plant that reaches every pose.
    window, fraction : float
        :math:`W` and :math:`f`.
    """

    def __init__(self, dt: float, tolerance: float, reachable: Callable[[], tuple[bool, float]] | None = None,
                 window: float = STALL_WINDOW, fraction: float = STALL_FRACTION):
        self.window, self.fraction, self.tolerance = window, fraction, tolerance
        self._lag = max(1, int(round(window / dt)))
        self._best: deque[float] = deque(maxlen=self._lag + 1)
        self._active: deque[tuple[str, ...]] = deque(maxlen=self._lag + 1)
        self._pixels: deque[np.ndarray] = deque(maxlen=self._lag + 1)
        self._reachable = reachable
        self._reach: tuple[bool, float] | None = None
        self.stalled_since: float | None = None
        self.constraints: tuple[str, ...] = ()

    def update(self, t: float, error: float, active: Sequence[str], pixels: np.ndarray) -> Verdict | None:
        """Record the step at time ``t``.

        Parameters
        ----------
        t : float
            The step's time (s).
        error : float
            Its pixel error (px).
        active : sequence of str
            Its active constraints (:func:`active_constraints`).
        pixels : numpy.ndarray
            The (N, 2) feature pixels.

        Returns
        -------
        Verdict or None
            A :class:`Verdict` when the run must end on this step, else None.
        """
        best = min(error, self._best[-1]) if self._best else error
        self._best.append(best)
        self._active.append(tuple(active))
        self._pixels.append(np.array(pixels, dtype=float))
        if len(self._best) <= self._lag or not (best > self.tolerance
                                                and best > (1.0 - self.fraction) * self._best[0]):
            self.stalled_since = None
            return None
        start = t - self.window
        if self.stalled_since is None:
            self.stalled_since = start
        self.constraints = tuple(sorted({name for names in self._active for name in names}))
        if self._reachable is not None:
            if self._reach is None:
                self._reach = self._reachable()
            reachable, residual = self._reach
            if not reachable:
                return Verdict("unreachable", f"the goal is out of the arm's reach inside its joint limits "
                               f"(inverse kinematics leaves a residual of {residual:.3g} m/rad); the error stopped "
                               f"decreasing at {best:.3g} px from t = {start:.2f} s (now {error:.3g} px)", start)
        if not self.constraints and self._still(best):
            return Verdict("stalled", f"the error stopped decreasing at {best:.3g} px (less than "
                           f"{100 * self.fraction:.3g} % in {self.window:.3g} s from t = {start:.2f} s; now "
                           f"{error:.3g} px) with no constraint active", start)
        return None

    def _still(self, best: float) -> bool:
        moved = np.linalg.norm(self._pixels[-1] - self._pixels[0], axis=-1)
        return bool(np.nanmax(moved, initial=0.0) <= max(STILL_PX, self.fraction * best))

    def time_limit_message(self) -> str:
        """What the time-limit message adds when the error had stopped decreasing under a constraint.

        Returns
        -------
        str
            The addition (``""`` when the error had not stopped decreasing).
        """
        if self.stalled_since is None:
            return ""
        return (f"; the error has not decreased by {100 * self.fraction:.3g} % since t = {self.stalled_since:.2f} s, "
                f"with {', '.join(self.constraints)} active")


class RunProgress:
    """The :class:`ProgressMonitor` of one simulated run, reading each step's constraint activity
    from the scenario and the run's arrays (what the harness calls, in three lines).

    Parameters
    ----------
    scenario : Scenario
        The scenario: its tolerance, image margin and joint margin.
    task : ServoTask
        For the rig (an arm's reach is checked) and the goal ``task.cdMo``.
    plant : Plant
        Its joints, when it has some, start the inverse kinematics search.
    enabled : bool
        False (or a controller servoing other features than the image points, module docstring):
        :meth:`update` never ends the run.
    """

    def __init__(self, scenario, task, plant, enabled: bool = True) -> None:  # noqa: ANN001 (the harness's objects)
        self.enabled = enabled
        sim, c = scenario.simulation, scenario.constraints
        self.margin_px, self.joint_margin = float(c.margin_px or 0.0), float(c.joint_margin or 0.0)
        from ..rigs.arm import ArmRig

        rig = task.rig if isinstance(task.rig, ArmRig) else None
        self.lower = self.upper = None
        reachable: Callable[[], tuple[bool, float]] | None = None
        if rig is not None:
            from ..robots.reach import reach

            self.lower, self.upper = rig.arm.limits.lower, rig.arm.limits.upper
            desired = scenario.notes.get("desired_joints")
            initial = np.array(plant.joints(), dtype=float)

            def reach_goal() -> tuple[bool, float]:
                starts = [np.array(plant.joints(), dtype=float), initial]
                if desired is not None:
                    starts.insert(0, np.asarray(desired, dtype=float))
                found = reach(rig, np.asarray(task.cdMo, dtype=float), starts)
                return found.reachable, found.residual

            reachable = reach_goal

        self.monitor = ProgressMonitor(sim.dt, sim.tolerance_px, reachable)

    def update(self, t: float, k: int, pixel_error: float, min_border: float, arrays: dict, saturated: bool,
               status: str) -> Verdict | None:  # noqa: D417
        """Feed step ``k``: the clip, status and contacts of the step before it, the joints and the border now.

        Parameters
        ----------
        t : float
            The step's time (s).
        k : int
            The step's row.
        pixel_error : float
            Its pixel error (px).
        min_border : float
            The smallest distance of a feature to the image border now (px).
        arrays : dict
            The run's arrays (the rows up to ``k`` written).
        saturated : bool
            Whether the drive clipped the command of step ``k - 1`` (False for the first step).
        status : str
            The controller's status of step ``k - 1`` (``"ok"`` for the first step).

        Returns
        -------
        Verdict or None
            A :class:`Verdict` when the run must end on this step, else None.
        """
        if not self.enabled:
            return None
        if self.lower is None and not saturated and status == "ok" and min_border >= self.margin_px + 1.0:
            active: tuple[str, ...] = ()  # what active_constraints returns here, without building it
        else:
            joints = arrays["joints"][k] if self.lower is not None else None
            contact = arrays["joint_limit_contact"][k - 1] if (self.lower is not None and k > 0) else None
            active = active_constraints(saturated, contact, joints, self.lower, self.upper, self.joint_margin,
                                        min_border, self.margin_px, status)
        return self.monitor.update(t, pixel_error, active, arrays["pixels"][k])

    @staticmethod
    def mark(arrays: dict, verdict: Verdict, k: int) -> None:
        """Mark the ``ok`` steps of the verdict's window (up to step ``k``) with its outcome.

        Parameters
        ----------
        arrays : dict
            The run's arrays (``time`` and ``status`` are read and written).
        verdict : Verdict
            The verdict.
        k : int
            The last row of the window.
        """
        rows = slice(int(np.searchsorted(arrays["time"][:k], verdict.since - 1e-9)), k)
        status = arrays["status"][rows]
        status[status == "ok"] = verdict.outcome
