"""Controllers by name, for the command line, the scenario files and the notebooks.

A controller spec is a registered name, optionally followed by keyword arguments of its
constructor: ``"ibvs-current"``, ``"ibvs-mean:gain=0.8,max_linear=0.2"``. Values are read as
integers (``10``), decimal numbers (``0.8``, ``1e-3``), exactly ``true``/``false``, ``none``,
``inf``/``-inf`` and ``nan``, else as strings; a key may appear once. The constructors check the
types strictly, so ``polishing=yes`` or ``horizon=true`` is refused with the field named.

A controller defined in the user's own module is named ``"package.module:ClassName"`` (a
:class:`~mpcvs.controller.Controller` subclass or a factory returning one), with keywords after a
second colon: ``"mylab.servo:MyLaw:gain=2"``. Feature sets are given to any controller that takes
``features=`` the same way: ``"ibvs-current:features=mylab.features:Centroid"`` (several joined
by ``+``). Every controller takes ``latency_compensation=true|false``: the predictive ones
propagate each observation over the task's latency before the solve (on by default when the
scenario's sensor declares one), any other is wrapped in :class:`~mpcvs.mpc.latency.LatencyCompensated`.
The lookup is the one of feature sets, estimators and rigs too (:mod:`mpcvs.names`).
"""

from __future__ import annotations

import math
import re
from typing import Any, Callable, Sequence

from .controller import Controller
from .errors import ConfigurationError, ScenarioError
from .features.stereo import StereoPoints
from .laws import IBVS, PBVS, PartitionedIBVS, PotentialFieldIBVS, SwitchedLaw, TwoHalfDLaw
from .laws.common import DEFAULT_LAW_GAIN
from .laws.joint_space import JointSpaceLaw
from .mpc import MpcWeights, Nmpc, QpMpc
from .mpc.latency import with_latency_option
from .mpc.models import JointSpaceModel
from .names import Registry
from .validation import check_bool, check_number

__all__ = ["COMPARISON_GAIN", "CONTROLLERS", "make_comparison", "make_controller", "register",
           "parse_spec"]


#: The controllers by name (:class:`~mpcvs.names.Registry`).
CONTROLLERS: Registry = Registry("controller", Controller)


def register(name: str, factory: Callable[..., Controller], description: str) -> None:
    """Make ``factory(**kwargs)`` available as the controller ``name``.

    Parameters
    ----------
    name : str
        The name specs use.
    factory : callable
        Builds the controller from keywords; it must accept ``name=``.
    description : str
        One line, for listings.
    """
    CONTROLLERS.register(name, factory, description)


_INTEGER = re.compile(r"[+-]?[0-9]+")
_FLOAT = re.compile(r"[+-]?([0-9]+\.?[0-9]*|\.[0-9]+)([eE][+-]?[0-9]+)?")
_WORDS: dict[str, Any] = {"true": True, "false": False, "none": None, "inf": math.inf, "+inf": math.inf,
                          "-inf": -math.inf, "nan": math.nan}


def _value(text: str) -> Any:
    """A spec value: exactly ``true``/``false``, ``none``, ``inf``/``-inf``, ``nan`` (refused later
    by the constructors, with the field named), an integer, a decimal number, else the string."""
    text = text.strip()
    if text in _WORDS:
        return _WORDS[text]
    if _INTEGER.fullmatch(text):
        return int(text)
    if _FLOAT.fullmatch(text):
        return float(text)
    return text


def parse_spec(spec: str) -> tuple[str, dict[str, Any]]:
    """Split a controller spec into its name and its keyword arguments.

    Parameters
    ----------
    spec : str
        ``"name:key=value,..."`` or ``"module:Name:key=value,..."`` (module docstring).

    Returns
    -------
    tuple
        ``(name, {key: value})``, the values read as the module docstring says.

    Raises
    ------
    ConfigurationError
        Naming the spec when it is not a string, has no name, an item is not ``key=value`` or a key
        is repeated.
    """
    if not isinstance(spec, str):
        raise ConfigurationError(f"controller = {spec!r}: must be a string")
    name, _, rest = spec.partition(":")
    if not name.strip():
        raise ConfigurationError(f"controller = {spec!r}: no controller name before ':'")
    attribute = rest.split(":", 1)[0]
    if name not in CONTROLLERS and attribute and "=" not in attribute and "," not in attribute:
        # "package.module:Name[:kwargs]"
        name, rest = f"{name}:{attribute}", rest[len(attribute) + 1:]
    kwargs: dict[str, Any] = {}
    for item in filter(None, (p.strip() for p in rest.split(","))):
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ConfigurationError(f"controller = {spec!r}: expected key=value, got {item!r}")
        if not key.isidentifier():
            raise ConfigurationError(f"controller = {spec!r}: {key!r} is not a keyword name")
        if key in kwargs:
            raise ConfigurationError(f"controller = {spec!r}: key {key!r} is given twice")
        kwargs[key] = _value(value)
    return name.strip(), kwargs


def make_controller(spec: str) -> Controller:
    """Build a controller from a spec (module docstring).

    Parameters
    ----------
    spec : str
        A registered name or ``"package.module:Name"``, optionally with keywords.

    Returns
    -------
    Controller
        The controller, wrapped for latency compensation when the spec asks.

    Raises
    ------
    ConfigurationError
        Naming the spec and the problem.
    """
    name, kwargs = parse_spec(spec)
    latency = kwargs.pop("latency_compensation", None)  # any controller (mpcvs.mpc.latency)
    controller = CONTROLLERS.build(name, "controller", spec=spec,
                                   kwargs={"name": name if not kwargs and latency is None else spec, **kwargs})
    if latency is None:
        return controller
    try:
        return with_latency_option(controller, latency)
    except ConfigurationError as exc:
        raise ConfigurationError(f"controller = {spec!r}: {exc}") from None


#: The rate (gain, 1/s) at which a comparison runs every controller whose spec does not set one:
#: the classical laws' default. The predictive controllers' own default (1/s) would make them
#: converge twice as fast for a reason that has nothing to do with prediction.
COMPARISON_GAIN = DEFAULT_LAW_GAIN


def make_comparison(specs: Sequence[str], gain: float = COMPARISON_GAIN, *, field: str | None = None,
                    source: str | None = None) -> tuple[list[Controller], list[str]]:
    """Controllers for a comparison, each built with ``gain=gain`` unless it sets its own rate.

    A spec keeps its own rate when it sets a gain itself or the controller has no ``gain`` (its
    rate is then its own, e.g. ``k_v``/``k_omega``).

    Parameters
    ----------
    specs : sequence of str
        Controller specs.
    gain : float, optional
        The common rate (1/s, > 0).
    field : str, optional
        For specs read from a scenario file, its field (``"controllers"``).
    source : str, optional
        The scenario file.

    Returns
    -------
    tuple
        ``(controllers, own_rate)``: the controllers (named as their specs) and the specs that kept
        their own rate, which a comparison must say.

    Raises
    ------
    ConfigurationError
        When a spec cannot be built and no ``field`` is given.
    ScenarioError
        Naming ``field`` and the spec when one is given (the scenario loader checks only the
        field's shape).
    """
    check_number("gain", gain, positive=True)
    controllers, own_rate = [], []
    for spec in specs:
        try:
            controller, own = _comparison_controller(spec, gain)
        except ConfigurationError as exc:
            if field is None:
                raise
            reason = str(exc).partition(f"controller = {spec!r}: ")[2] or str(exc)
            raise ScenarioError(field, spec, reason, source) from None
        controllers.append(controller)
        if own:
            own_rate.append(spec)
    return controllers, own_rate


def _comparison_controller(spec: str, gain: float) -> tuple[Controller, bool]:
    """One controller of :func:`make_comparison`, and whether it keeps its own rate."""
    name, kwargs = parse_spec(spec)
    if "gain" in kwargs:
        return make_controller(spec), True
    try:
        controller = make_controller(f"{spec}{',' if kwargs else ':'}gain={gain!r}")
    except ConfigurationError as exc:
        if "'gain'" in str(exc):  # no gain keyword
            return make_controller(spec), True
        make_controller(spec)  # the same error, quoting the spec as given
        raise
    controller.name = spec if kwargs else name   # as make_controller(spec) names it
    return controller, False


register("ibvs-current", lambda **kw: IBVS(interaction="current", **kw),
         "IBVS with L at the current features and estimated depths")
register("ibvs-desired", lambda **kw: IBVS(interaction="desired", **kw),
         "IBVS with the constant L at the goal (s*, Z*)")
register("ibvs-mean", lambda **kw: IBVS(interaction="mean", **kw),
         "IBVS with 1/2 (L + L*) (Malis)")
register("pbvs", lambda **kw: PBVS(variant="cdMc", **kw),
         "PBVS on (c*t_c, theta u): straight camera path")
register("pbvs-cMo", lambda **kw: PBVS(variant="cMo", **kw),
         "PBVS on (c t_o, theta u): straight image path of the object origin")
register("2.5d", TwoHalfDLaw,
         "2.5D visual servoing (seed 003 eq. 22) on (x, y, ln z/z*, theta u), fed by the homography")
register("partitioned", PartitionedIBVS,
         "Partitioned IBVS (Corke & Hutchinson 2001): v_z, w_z from area and segment angle, 4 DOF by IBVS")
register("switched", SwitchedLaw,
         "IBVS / PBVS switched by their Lyapunov functions with hysteresis (Gans & Hutchinson), switches reported")
register("ibvs-potential", lambda **kw: PotentialFieldIBVS(interaction="current", **kw),
         "IBVS (current L) plus a repulsive potential at the image border (seed 004)")
register("ibvs-potential-desired", lambda **kw: PotentialFieldIBVS(interaction="desired", **kw),
         "IBVS (desired L) plus a repulsive potential at the image border (seed 004)")
register("stereo-ibvs", lambda baseline=0.1, **kw: IBVS(features=StereoPoints(baseline), **kw),
         "IBVS on the points seen by a stereo rig (seed 002): stacked L with the spatial motion transforms")

_WEIGHT_FIELDS = ("feature", "terminal", "motion", "component", "linear", "angular", "rate", "slack", "reference", "reference_gain")
#: The weights whose default (None) is derived from the gain.
_OPTIONAL_WEIGHTS = ("terminal", "reference_gain")


def _predictive(cls: Callable[..., Controller], **fixed: Any) -> Callable[..., Controller]:
    """A factory that also takes the fields of :class:`MpcWeights` as keywords."""

    def factory(**kwargs: Any) -> Controller:
        weights = {k: kwargs.pop(k) for k in _WEIGHT_FIELDS if k in kwargs}
        for key, value in weights.items():  # MpcWeights would read true as 1
            if key == "reference":
                check_bool("weights.reference", value)
            elif not (key in _OPTIONAL_WEIGHTS and value is None):
                check_number(f"weights.{key}", value, minimum=0)
        if weights:
            kwargs["weights"] = MpcWeights(**weights)
        return cls(**{**fixed, **kwargs})

    return factory


register("qp-mpc", _predictive(QpMpc),
         "QP-MPC on the local model (L frozen over the horizon), persistent OSQP workspace")
register("qp-mpc-daqp", _predictive(QpMpc, solver="daqp"), "QP-MPC on the local model, persistent daqp workspace")
register("qp-mpc-desired", _predictive(QpMpc, interaction="desired"),
         "QP-MPC on the local model with the constant L at the goal")
register("nmpc-ipopt", _predictive(Nmpc, solver="ipopt"), "NMPC on the global model, IPOPT")
register("nmpc-fatrop", _predictive(Nmpc, solver="fatrop"), "NMPC on the global model, Fatrop")
register("nmpc-rti", _predictive(QpMpc, model="global", solver="daqp"),
         "NMPC on the global model, real-time iteration: one condensed Gauss-Newton QP per period (daqp)")
register("nmpc-sqp", _predictive(QpMpc, model="global", solver="daqp", iterations=10),
         "NMPC on the global model solved to convergence by condensed Gauss-Newton SQP (daqp)")


def _jacobian_law(**fixed: Any) -> Callable[..., Controller]:
    from .laws.jacobian import JacobianLaw

    return lambda **kw: JacobianLaw(**{**fixed, **kw})


register("jacobian-broyden", _jacobian_law(estimator="broyden"),
         "xi = -lambda J^+ e on the pixels, J estimated online by Broyden's rank-one update (seed 001)")
register("jacobian-rls", _jacobian_law(estimator="rls"),
         "xi = -lambda J^+ e on the pixels, J estimated online by exponentially weighted RLS (seed 003 VI-A)")
register("gauss-newton", _jacobian_law(estimator="rls", method="gauss-newton"),
         "dynamic Gauss-Newton step (seed 003 eq. 48) with a time-varying RLS estimate of J and de/dt")


def _adaptive_law(kind: str) -> Callable[..., Controller]:
    from .laws import adaptive

    return lambda **kw: getattr(adaptive, kind)(**kw)


register("adaptive-homography", _adaptive_law("HomographyAdaptiveLaw"),
         "homography-based law with the adaptive estimate of z_i* (seed 003 V-A, eq. 26-28)")
register("adaptive-ibvs", _adaptive_law("ImageAdaptiveLaw"),
         "IBVS xi = -k (C L_hat)^-1 C e, C = L*_1^+, with the adaptive parameters phi_i = 1/z_i* (seed 003 V-B, extended to N points)")
register("robust-quaternion", _adaptive_law("RobustQuaternionLaw"),
         "quaternion-based law on a constant best-guess calibration (seed 003 VI-B, eq. 62, 66)")


#: The four pairs of parallel edges of ``problems/vanishing-box.toml`` (point indices), the default
#: lines of the vanishing-point laws.
VANISHING_BOX_LINES = (((0, 1), (3, 2)), ((0, 3), (1, 2)), ((0, 4), (1, 5)), ((0, 6), (4, 7)))


def _vanishing_law(**kw: Any) -> Controller:
    from .laws.vanishing import AdaptiveVanishingLaw

    kw.setdefault("lines", VANISHING_BOX_LINES)
    return AdaptiveVanishingLaw(**kw)


register("adaptive-vanishing", _vanishing_law,
         "adaptive homography law with vanishing points and an unknown camera (seed 003 VI-D); "
         "default lines of problems/vanishing-box.toml")
register("robust-quaternion-vp",
         lambda **kw: _adaptive_law("RobustQuaternionLaw")(
             **{"lines": VANISHING_BOX_LINES, **kw}),
         "robust-quaternion with the rotation from four vanishing points (seed 003 VI-B, R_hat = A~ R A~^-1); "
         "default lines of problems/vanishing-box.toml")

register("joint-current", lambda **kw: JointSpaceLaw(interaction="current", **kw),
         "joint-space law of seed 002 for an arm, q_dot = -lambda J_s^+ e, L at the current features")
register("joint-desired", lambda **kw: JointSpaceLaw(interaction="desired", **kw),
         "joint-space law, L at the goal")
register("joint-mean", lambda **kw: JointSpaceLaw(interaction="mean", **kw), "joint-space law, 1/2 (L + L*)")
register("joint-current-avoid", lambda **kw: JointSpaceLaw(interaction="current", secondary="activated", **kw),
         "joint-space law with joint-limit avoidance activated near the limits, in the null space of J_s")
register("joint-current-gradient", lambda **kw: JointSpaceLaw(interaction="current", secondary="gradient", **kw),
         "joint-space law with joint-limit avoidance by gradient projection in the null space of J_s")


register("qp-mpc-joint", _predictive(QpMpc, model=JointSpaceModel(), solver="auto"),
         "QP-MPC in joint space for an arm (state q, features by the kinematics; joint limits), the QP's form and "
         "solver chosen by its size (DAQP condensed, OSQP sparse; the other as a spare)")
register("nmpc-joint-ipopt", _predictive(Nmpc, model=JointSpaceModel(), solver="ipopt"),
         "NMPC in joint space for an arm, IPOPT")
register("nmpc-joint-fatrop", _predictive(Nmpc, model=JointSpaceModel(), solver="fatrop"),
         "NMPC in joint space for an arm, Fatrop")
register("nmpc-joint-rti", _predictive(QpMpc, model=JointSpaceModel(), solver="daqp"),
         "NMPC in joint space for an arm, real-time iteration: one condensed Gauss-Newton QP per period (daqp)")
register("nmpc-joint-sqp", _predictive(QpMpc, model=JointSpaceModel(), solver="daqp", iterations=10),
         "NMPC in joint space for an arm, condensed Gauss-Newton SQP to convergence (daqp)")
