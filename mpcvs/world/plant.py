r"""The simulated plant: a rig (:mod:`mpcvs.rigs`) integrated exactly, behind a drive that saturates.

:class:`Plant` holds the rig's state :math:`x`, and each control period

1. saturates the command like a real drive, keeping its direction: first into the bound box, then
   its change from the previous period into the rate box (:func:`~mpcvs.constraints.scale_into_box`;
   which clip acted is recorded);
2. lowers the rate of each limited joint toward its position limit to the braking speed of its
   distance to it (:func:`~mpcvs.robots.joints.braking_speed`, when the drive has rate limits:
   :math:`-V(x_i - x_i^{min}) \le u_j \le V(x_i^{max} - x_i)`), so that the joint brakes within its
   acceleration bound and stops at the limit, never beyond;
3. moves the rig exactly with the control held, :math:`x^+ = f(x, u, \Delta t)`
   (:meth:`~mpcvs.rigs.base.Rig.step`, one compiled CasADi Function built at set-up);
4. stops a joint whose motion would still cross a position limit at it (rounding, or a drive
   without rate limits: :func:`stop_at_limits`,
   :math:`x^+_i = \mathrm{clip}(x^+_i, x_i^{min}, x_i^{max})`), and the control it actually had,
   :math:`(x^+_i - x_i)/\Delta t`, is what was applied.

It says where the camera and the target are (:math:`{}^wM_c(x)`, :math:`{}^wM_o(x)`, the target
moving by itself with a constant body twist if the scenario says so,
:math:`{}^wM_o(t) = {}^wM_o(x)\exp(\xi_o t)`, integrated by the free camera's step) and the camera
twist the applied control gave, :math:`\xi = J(x)u` (what :math:`J` multiplies:
:meth:`~mpcvs.rigs.base.Rig.jacobian_input`); :math:`{}^wM_c(x)` and :math:`J(x)` come from one
compiled Function per step (:func:`rig_view_function`), evaluated after each move. A rig with joints records, per step, its
state, the rate it had, which joints their position limit slowed or stopped and which clip acted
(:meth:`Plant.record`).
"""

from __future__ import annotations

import weakref
from typing import Any, Callable

import casadi as ca
import numpy as np

from ..compiled import CompiledFunction, compiled
from ..constraints import Constraints, ControlSpace, scale_into_box
from ..rigs.base import JointRange, Rig
from ..rigs.free import FreeCamera, pose_state, state_pose
from ..robots.joints import braking_speed

__all__ = ["Plant", "stop_at_limits", "rig_step_function", "rig_view_function", "rig_move_function"]


def rig_step_function(rig: Rig) -> ca.Function:
    """The rig's exact step as one CasADi Function, ``step(x, u, dt) -> next``.

    Parameters
    ----------
    rig : Rig
        The rig (:meth:`~mpcvs.rigs.base.Rig.step`).

    Returns
    -------
    casadi.Function
        Inputs ``x``, ``u``, ``dt``; output ``next``.
    """
    x, dt = ca.SX.sym("x", rig.state_dimension), ca.SX.sym("dt")
    u = ca.SX.sym("u", rig.control_space(Constraints(), 1.0).dimension)
    return ca.Function("rig_step", [x, u, dt], [rig.step(x, u, dt)], ["x", "u", "dt"], ["next"])


def rig_view_function(rig: Rig) -> ca.Function:
    """Where the camera is and its Jacobian at the state, one CasADi Function ``view(x) -> (wMc, J, wMo)``.

    What the plant reads after each move; ``wMo`` is an output only when it moves with the state
    (eye-to-hand), so that a rig's fixed target placement is not compiled into it.

    Parameters
    ----------
    rig : Rig
        The rig.

    Returns
    -------
    casadi.Function
        Input ``x``; outputs ``wMc`` (4x4), ``J`` (6 x n) and, for a moving target, ``wMo``.
    """
    x = ca.SX.sym("x", rig.state_dimension)
    outputs, names = [rig.camera_pose(x), ca.SX(rig.camera_jacobian(x))], ["wMc", "J"]
    wMo = rig.target_pose(x)
    if ca.depends_on(ca.vec(wMo), x):
        outputs, names = [*outputs, wMo], [*names, "wMo"]
    return ca.Function("rig_view", [x], outputs, ["x"], names)


def rig_move_function(rig: Rig) -> ca.Function:
    """The rig's exact step and the view at the state it reaches, one CasADi Function
    ``move(x, u, dt) -> (next, wMc, J[, wMo])``: :func:`rig_step_function` composed with
    :func:`rig_view_function` (their expressions inlined, nothing written twice), so that a
    plant's period costs one compiled call.

    Parameters
    ----------
    rig : Rig
        The rig.

    Returns
    -------
    casadi.Function
        Inputs ``x``, ``u``, ``dt``; outputs ``next`` and those of :func:`rig_view_function` at it.
    """
    step, view = rig_step_function(rig), rig_view_function(rig)
    x, u, dt = step.sx_in()
    reached = step(x, u, dt)
    return ca.Function("rig_move", [x, u, dt], [reached, *view.call([reached])], ["x", "u", "dt"],
                       ["next", *view.name_out()])


def stop_at_limits(joints: JointRange | None, x: np.ndarray, moved: np.ndarray, control: np.ndarray,
                   dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Stop at its limit each joint whose motion from ``x`` would cross it (module docstring, step 4).

    :math:`x^+_i = \\mathrm{clip}(x^+_i, x_i^{min}, x_i^{max})`, and the control the joint actually
    had, :math:`(x^+_i - x_i)/\\Delta t`.

    Parameters
    ----------
    joints : JointRange or None
        The rig's limited joints (None: nothing to stop).
    x : numpy.ndarray
        The state before the move.
    moved : numpy.ndarray
        The state after the move, before the stop.
    control : numpy.ndarray
        The control held over the move.
    dt : float
        The period (s).

    Returns
    -------
    tuple of numpy.ndarray
        ``(state, applied control, contact)``; ``contact`` flags the stopped joints, per state
        component.
    """
    contact = np.zeros(x.size, dtype=bool)
    if joints is None:
        return moved, control, contact
    s, c = list(joints.state), list(joints.control)
    rate = control[c]
    hit = ((moved[s] >= joints.upper) & (rate > 0)) | ((moved[s] <= joints.lower) & (rate < 0))
    if not hit.any():
        return moved, control, contact
    contact[s] = hit
    moved = moved.copy()
    moved[s] = np.clip(moved[s], joints.lower, joints.upper)
    applied = control.copy()
    applied[c] = (moved[s] - x[s]) / dt
    return moved, applied, contact


class Plant:
    """A rig behind its drive (module docstring).

    Parameters
    ----------
    rig : Rig
        What carries the camera.
    x0 : (n,) array
        The initial state (within the joint limits).
    control : ControlSpace
        The drive's bounds and rate limits (the rig's :meth:`~mpcvs.rigs.base.Rig.control_space`).
    target_twist : (6,) array, optional
        Constant body twist of a target moving by itself (zero: the rig says where it is).
    """

    #: The fields :meth:`record` writes for a rig with joints.
    RECORDED = ("joints", "joint_velocity", "joint_limit_contact", "velocity_clipped", "acceleration_clipped")

    def __init__(self, rig: Rig, x0: Any, control: ControlSpace, target_twist: Any = None):
        self.rig = rig
        self.control = control
        self._range = rig.joint_range
        self._joint_index = (None, None) if self._range is None else \
            (np.array(self._range.state), np.array(self._range.control))
        self._braking: tuple[float, np.ndarray, np.ndarray] = (np.nan, np.zeros(0), np.zeros(0))
        self._view = _View(rig, np.array(x0, dtype=float).reshape(-1))
        twist = np.zeros(6) if target_twist is None else np.asarray(target_twist, dtype=float)
        self._target_twist = twist if twist.any() else None
        self._target_offset = np.eye(4)  # wMo(x)^-1 wMo(t): the target's own motion
        self._target_step = _Step(FreeCamera()) if self._target_twist is not None else None
        self._contact = np.zeros(rig.state_dimension, dtype=bool)
        self._rate = np.zeros(rig.state_dimension)
        self._velocity_clipped = self._acceleration_clipped = False
        self._moved_to(np.array(x0, dtype=float).reshape(-1))

    def _moved_to(self, x: np.ndarray) -> None:
        self.x = x
        self._wMc, self._jacobian, wMo = self._view(x)  # the move's own view when x is the state it reached
        self._wMo = wMo if self._target_step is None else wMo @ self._target_offset

    @property
    def n_joints(self) -> int:
        """How many joint readings the plant records (0 for the free camera)."""
        return self.rig.n_joints

    def joints(self) -> np.ndarray | None:
        """The joint readings now.

        Returns
        -------
        numpy.ndarray or None
            The state (None for a rig without joints).
        """
        return self.x if self.rig.n_joints else None

    def camera_pose(self) -> np.ndarray:
        """The camera's pose now.

        Returns
        -------
        numpy.ndarray
            ``wMc`` (4x4).
        """
        return self._wMc

    def target_pose(self) -> np.ndarray:
        """The target's pose now.

        Returns
        -------
        numpy.ndarray
            ``wMo`` (4x4).
        """
        return self._wMo

    def camera_jacobian(self) -> np.ndarray:
        r"""The camera Jacobian :math:`J(x)` now.

        Returns
        -------
        numpy.ndarray
            The (6, n) Jacobian, :math:`\xi = J(x)u`.
        """
        return self._jacobian

    def apply(self, command: np.ndarray, previous: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray, bool]:
        """Saturate like a drive, move, stop the joints at their limits (module docstring).

        Parameters
        ----------
        command : numpy.ndarray
            The controller's control.
        previous : numpy.ndarray
            The control applied over the previous period (for the rate limits).
        dt : float
            The period (s).

        Returns
        -------
        tuple
            ``(applied control, camera twist, clipped)``: ``clipped`` is True when a bound, a rate
            limit or a joint's braking acted.
        """
        space = self.control
        applied, self._velocity_clipped = scale_into_box(command, space.bound) if space.has_bound else (command, False)
        self._acceleration_clipped = False
        if space.has_rate:
            change, self._acceleration_clipped = scale_into_box(applied - previous, space.rate)
            applied = previous + change
        x = self.x
        twist_of = self.camera_jacobian()
        braked = None
        if self._range is None:  # nothing to brake or stop (the free camera)
            moved = self._advance(x, applied, dt)
        else:
            braked = self._brake(x, applied, dt) if space.has_rate else None
            moved, applied, self._contact = stop_at_limits(self._range, x, self._advance(x, applied, dt), applied, dt)
            if braked is not None:
                self._contact |= braked
        if self.rig.n_joints:  # what record() writes
            self._rate = (moved - x) / dt
        if self._target_step is not None:
            self._target_offset = state_pose(self._target_step(pose_state(self._target_offset), self._target_twist, dt))
        self._moved_to(moved)
        slowed = braked is not None and bool(braked.any())
        # J = I exactly for the twist control
        twist = applied if self.rig.twist_control else twist_of @ self.rig.jacobian_input(x, applied)
        return applied, twist, bool(self._velocity_clipped or self._acceleration_clipped or slowed)

    def _brake(self, x: np.ndarray, applied: np.ndarray, dt: float) -> np.ndarray | None:
        """Lower, in place, each limited joint's rate toward its limit to the braking speed of its
        distance (module docstring, step 2); returns the joints it slowed, per state component.

        A joint farther from both limits than the distance :math:`d^*` at which the braking speed
        reaches the speed bound (:meth:`_braking_for`; :math:`V` increases) is not slowed, so
        the braking speeds are computed only near a limit."""
        joints = self._range
        if joints is None:
            return None
        s, c = self._joint_index
        acceleration, far = self._braking_for(dt)
        position, rate = x[s], applied[c]
        slowed = np.zeros(x.size, dtype=bool)
        if (np.minimum(joints.upper - position, position - joints.lower) >= far).all() \
                and (np.abs(rate) <= self.control.bound[c]).all():
            return slowed
        m = len(s)
        speed = braking_speed(np.concatenate([joints.upper - position, position - joints.lower]), acceleration, dt)
        lowered = np.clip(rate, -speed[m:], speed[:m])
        slowed[s] = lowered != rate
        applied[c] = lowered
        return slowed

    def _braking_for(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        r"""``(acceleration twice, d*)`` for the period ``dt``: each limited joint's acceleration
        bound (for both limits at once) and a distance from which its braking speed is at least
        its speed bound (doubled from :math:`\bar v\,\Delta t` until it is; ``inf`` for an
        unbounded speed). Computed once per period length."""
        if self._braking[0] != dt:
            c = self._joint_index[1]
            acceleration, bound = self.control.rate[c] / dt, self.control.bound[c]
            far = np.where(np.isfinite(bound), bound * dt, np.inf)
            for _ in range(200):
                short = np.isfinite(far) & (braking_speed(far, acceleration, dt) < bound)
                if not short.any():
                    break
                far = np.where(short, 2.0 * far, far)
            else:
                far = np.full_like(far, np.inf)
            self._braking = (dt, np.tile(acceleration, 2), far)
        return self._braking[1], self._braking[2]

    def _advance(self, x: np.ndarray, control: np.ndarray, dt: float) -> np.ndarray:
        """The state after the period with ``control`` held, before the joint-limit stop: the
        rig's exact step (a physics plant steps its simulation here, :mod:`mpcvs.world`)."""
        return self._view.move(x, control, dt)

    def recorded_fields(self) -> dict[str, tuple[tuple[int, ...], type]]:
        """The fields the plant records beyond the run's own.

        Returns
        -------
        dict
            Name -> ``(per-step shape, dtype)``; empty for this plant.
        """
        return {}

    def settings(self) -> dict[str, object]:
        """The plant's settings for the run's metadata.

        Returns
        -------
        dict
            Empty: the plant the scenario implies.
        """
        return {}

    def record(self, arrays: dict[str, np.ndarray], k: int) -> None:
        """Write this step's rate, limit contacts and clips into row ``k`` of the run's arrays.

        For a rig with joints; the joints themselves are recorded with the observation.

        Parameters
        ----------
        arrays : dict of str to numpy.ndarray
            The run's arrays, with the fields of :attr:`RECORDED`.
        k : int
            The step's row.
        """
        arrays["joint_velocity"][k] = self._rate
        arrays["joint_limit_contact"][k] = self._contact
        arrays["velocity_clipped"][k] = self._velocity_clipped
        arrays["acceleration_clipped"][k] = self._acceleration_clipped


_TEMPLATES: "weakref.WeakKeyDictionary[Rig, dict[Any, CompiledFunction]]" = weakref.WeakKeyDictionary()


def _compiled_for(build: Callable[[Rig], ca.Function], rig: Rig) -> CompiledFunction:
    """:func:`~mpcvs.compiled.compiled` ``(build, structure)`` of the rig's structure, remembered
    per structural rig object (:meth:`~mpcvs.rigs.base.Rig.structure` makes it once per rig, a
    private copy nothing mutates, and the samples of a sweep share their rig), so a new plant of
    the same rig skips the fingerprint of the rig. A rig that is its own structure (a user's) is
    keyed by its fingerprint every time."""
    structure = rig.structure()[0]
    if structure is rig:
        return compiled(build, structure)
    known = _TEMPLATES.setdefault(structure, {})
    if build not in known:
        known[build] = compiled(build, structure)
    return known[build].fresh()


class _Step:
    """The rig's compiled step, called through its input and output buffers."""

    def __init__(self, rig: Rig):
        f = self._f = _compiled_for(rig_step_function, rig)
        self._x, self._u, self._dt, self._next = f.input("x"), f.input("u"), f.input("dt"), f.output("next")

    def __call__(self, x: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
        self._x[:] = x
        self._u[:] = u
        self._dt[0] = dt
        self._f.evaluate()
        return self._next.copy()


class _View:
    """The compiled :func:`rig_view_function` and :func:`rig_move_function` of the rig's structure
    (:meth:`~mpcvs.rigs.base.Rig.structure`, so that a new target placement builds nothing).

    :meth:`move` steps the rig and evaluates the view at the state reached in the same call;
    calling the view with that state (the array :meth:`move` returned, not changed by a joint stop)
    reads it from the move, any other state evaluates the view: ``(wMc, J, wMo)``, fresh arrays; a
    moving target's ``wMo`` is :math:`T(x)\\,P`, a fixed target's, evaluated once at ``x0``, is
    shared."""

    def __init__(self, rig: Rig, x0: np.ndarray):
        self._placement = rig.structure()[1]
        f = self._f = _compiled_for(rig_view_function, rig)
        self._x = f.input("x")
        moving = "wMo" in f.function.name_out()
        self._outputs = self._views(f, moving)
        self._fixed = None if moving else np.array(rig.target_pose(x0), dtype=float)  # the same at every state
        m = self._move = _compiled_for(rig_move_function, rig)
        self._move_inputs, self._next = (m.input("x"), m.input("u"), m.input("dt")), m.output("next")
        self._moved = self._views(m, moving)
        self._reached: np.ndarray | None = None  # the state the last move returned

    @staticmethod
    def _views(f: CompiledFunction, moving: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        return f.output_matrix("wMc"), f.output_matrix("J"), f.output_matrix("wMo") if moving else None

    def move(self, x: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
        """The rig's exact step from ``x`` with ``u`` held over ``dt`` (a fresh array)."""
        state, control, period = self._move_inputs
        state[:], control[:], period[0] = x, u, dt
        self._move.evaluate()
        self._reached = reached = self._next.copy()
        return reached

    def __call__(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if x is self._reached:
            wMc, J, moving = self._moved
        else:
            self._x[:] = x
            self._f.evaluate()
            wMc, J, moving = self._outputs
        wMo = self._fixed if moving is None else moving @ self._placement
        return wMc.copy(), J.copy(), wMo
