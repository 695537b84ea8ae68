r"""A declarative discrete-time optimal control problem and its transcriptions.

An :class:`OptimalControlProblem` is declared by name (after rockit's ``Ocp`` and do-mpc's model):
state parts :math:`x^{(i)}`, control parts :math:`u^{(j)}`, parameters :math:`p` shared by all
stages, the next value of every state part, named outputs (expressions of the states and the
parameters), and terms active at chosen stages :math:`k \in \{0..N\}`:

.. math::
    \min_{z, w}\; \sum_{k=0}^{N} \|r_k(z_k, w_k, p)\|^2 + \sum_{k=0}^{N-1} \ell_k(z_k, w_k, p)
    \quad\text{s.t.}\quad z_{k+1} = F(z_k, w_k, p),\; z_0 = \bar z_0,\;
    \underline w \le w_k \le \overline w,\; \underline c \le c_k(z_k, w_k, p) \le \overline c

with :math:`r_k` the stacked least-squares residuals, :math:`\ell_k` the linear costs and
:math:`c_k` the constraint rows active at stage :math:`k` (there is no control at stage N).
A *soft* constraint gets one slack :math:`\sigma_k \ge 0` per stage, shared by its rows, carried as
a state driven by the control (:math:`\sigma_{k+1} = w^\sigma_k`, so that every row stays
stage-wise) and penalized by :math:`\rho\,\sigma + \epsilon\,\sigma^2` (exact :math:`\ell_1`
penalty, :math:`\epsilon` = :data:`SLACK_QUADRATIC`); its rows become
:math:`c + \sigma \ge \underline c` and :math:`c - \sigma \le \overline c`. The augmented state is
:math:`z = (x^{(1)}, x^{(2)}, \dots, \sigma)`, the control :math:`w = (u^{(1)}, \dots, w^\sigma)`.

The transcriptions are derived from the one declaration:

* :meth:`OptimalControlProblem.nlp` -- multiple shooting in stage order
  :math:`(z_0, w_0, z_1, \dots, z_N)` (Fatrop's structure detection): :math:`z_0` fixed by its
  variable bounds, the rows of stage k are the dynamics :math:`z_{k+1} - F(z_k, w_k) = 0` then the
  constraint rows of stage k in declaration order;
* :meth:`OptimalControlProblem.condensed_qp` -- single shooting over the controls, linearized at a
  reference plan :math:`W_r`: Gauss-Newton Hessian :math:`2 J_r^T J_r`, gradient
  :math:`2 J_r^T (r - J_r W_r) + \nabla \ell`, rows :math:`A = (J_c; I)` and offsets
  :math:`c(W_r) - J_c W_r` (OSQP's form);
* :meth:`OptimalControlProblem.sparse_qp_expressions` -- the multiple-shooting NLP linearized at the
  states rolled out over :math:`W_r`, the states kept as variables: the same QP, sparse
  (:mod:`mpcvs.mpc.sparse_qp`).

Example
-------
>>> ocp = OptimalControlProblem(horizon=10)
>>> pos, vel = ocp.state("position", 1), ocp.state("velocity", 1)
>>> acc = ocp.control("acceleration", 1)
>>> ocp.set_next("position", pos + 0.1 * vel)
>>> ocp.set_next("velocity", vel + 0.1 * acc)
>>> ocp.add_residual("effort", 0.1 * acc, stages="controls")
>>> ocp.add_residual("goal", pos - 1.0, stages="terminal")
>>> ocp.add_constraint("speed", vel, stages="states", upper=0.5)
>>> ocp.set_bounds("acceleration", -1.0, 1.0)
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ..errors import ConfigurationError
from .condensing import SingleShooting
from .multiple_shooting import MultipleShooting
from .sparse_qp import SparseQp

__all__ = ["SLACK_QUADRATIC", "STAGE_SETS", "OptimalControlProblem"]

#: Weight :math:`\epsilon` of the quadratic slack term (keeps the Hessian positive definite).
SLACK_QUADRATIC = 1e-4
#: Named stage sets: ``"controls"`` 0..N-1 (stages with a control), ``"states"`` 1..N (predicted
#: states), ``"path"`` 1..N-1, ``"terminal"`` N, ``"all"`` 0..N.
STAGE_SETS = ("controls", "states", "path", "terminal", "all")

Expression = ca.SX | float | Callable[[int], Any]


@dataclass
class _Term:
    kind: str  # "residual", "linear" or "constraint"
    name: str
    expr: Expression
    stages: tuple[int, ...]
    soft: bool = False
    penalty: Any = 0.0
    size: int | None = None  # rows of a constraint (the same at every stage)


class OptimalControlProblem(MultipleShooting, SingleShooting, SparseQp):
    """A discrete-time OCP declared by name (module docstring), transcribed on demand.

    Parameters
    ----------
    horizon : int
        :math:`N` (>= 1): stages 0..N, controls at 0..N-1.

    Notes
    -----
    Declaring (states, controls, parameters, next values, outputs, terms) is closed by the first
    transcription; bounds (:meth:`set_bounds`) stay numeric and can change between solves.
    """

    def __init__(self, horizon: int):
        if not (isinstance(horizon, int) and horizon >= 1):
            raise ConfigurationError(f"horizon = {horizon!r}: must be an integer >= 1")
        self.horizon = horizon
        self._states: dict[str, ca.SX] = {}
        self._controls: dict[str, ca.SX] = {}
        self._parameters: dict[str, ca.SX] = {}
        self._outputs: dict[str, ca.SX] = {}
        self._next: dict[str, ca.SX] = {}
        self._terms: dict[str, _Term] = {}
        self._bounds: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self._slacks: list[tuple[str, ca.SX, ca.SX]] = []  # (constraint, state sigma, control sigma)
        self._cache: dict[str, Any] | None = None

    # ------------------------------------------------------------------ declaration
    def _new_name(self, name: str, what: str) -> None:
        if self._cache is not None:
            raise ConfigurationError(f"{what} '{name}': the problem is already transcribed; declare before building")
        if not (isinstance(name, str) and name):
            raise ConfigurationError(f"{what} name {name!r}: must be a non-empty string")
        if name in self.names():
            raise ConfigurationError(f"{what} '{name}': the name is already declared")

    @staticmethod
    def _size(name: str, size: Any) -> int:
        if not (isinstance(size, (int, np.integer)) and size >= 1):
            raise ConfigurationError(f"'{name}': size = {size!r}: must be an integer >= 1")
        return int(size)

    def state(self, name: str, size: int) -> ca.SX:
        """Declare a state part of ``size`` and return its symbol (one stage's value).

        Parameters
        ----------
        name : str
            A new name (one namespace for every declaration).
        size : int
            The number of elements (>= 1).

        Returns
        -------
        casadi.SX
            The symbol of one stage's value, (size, 1).
        """
        self._new_name(name, "state")
        self._states[name] = ca.SX.sym(name, self._size(name, size))
        return self._states[name]

    def control(self, name: str, size: int, lower: Any = -math.inf, upper: Any = math.inf) -> ca.SX:
        """Declare a control part, bounded by ``lower <= u <= upper`` (see :meth:`set_bounds`).

        Parameters
        ----------
        name : str
            A new name.
        size : int
            The number of elements (>= 1).
        lower, upper : float or array_like, optional
            Its bounds, per element or one for all (unbounded by default).

        Returns
        -------
        casadi.SX
            The symbol of one stage's control, (size, 1).
        """
        self._new_name(name, "control")
        self._controls[name] = ca.SX.sym(name, self._size(name, size))
        self.set_bounds(name, lower, upper)
        return self._controls[name]

    def previous(self, control: str, name: str | None = None) -> ca.SX:
        """Declare a state holding the previous value of ``control``, :math:`x_{k+1} = u_k`.

        For rate limits :math:`|u_k - u_{k-1}|`; its initial value is the applied control.

        Parameters
        ----------
        control : str
            A declared control part.
        name : str or None, optional
            The state's name (default ``"previous_<control>"``).

        Returns
        -------
        casadi.SX
            The state's symbol, of the control's size.
        """
        u = self.get(control, kinds=("control",))
        name = name or f"previous_{control}"
        x = self.state(name, u.numel())
        self.set_next(name, u)
        return x

    def parameter(self, name: str, size: int | None = None, *, symbol: ca.SX | None = None) -> ca.SX:
        """Declare a parameter shared by all stages.

        Parameters
        ----------
        name : str
            A new name.
        size : int or None, optional
            The size of a new symbol (or the size ``symbol`` must have).
        symbol : casadi.SX or None, optional
            An existing purely symbolic column (e.g. one that other expressions already use),
            instead of a new symbol.

        Returns
        -------
        casadi.SX
            The parameter's symbol.
        """
        self._new_name(name, "parameter")
        if symbol is None:
            symbol = ca.SX.sym(name, self._size(name, size))
        elif not (isinstance(symbol, ca.SX) and symbol.is_column() and symbol.is_valid_input()) or \
                (size is not None and symbol.numel() != size):
            raise ConfigurationError(f"parameter '{name}': symbol must be a purely symbolic SX column"
                                     + (f" of size {size}" if size is not None else ""))
        self._parameters[name] = symbol
        return symbol

    def set_next(self, name: str, expr: Any) -> None:
        """Set :math:`x_{k+1} = f(z_k, w_k, p)` for the state part ``name``.

        Parameters
        ----------
        name : str
            A declared state part.
        expr : casadi.SX
            :math:`f`, a column of the state's size in one stage's states, controls and parameters.
        """
        x = self.get(name, kinds=("state",))
        if self._cache is not None:
            raise ConfigurationError(f"state '{name}': the problem is already transcribed")
        expr = self._column(f"next value of state '{name}'", expr)
        if expr.numel() != x.numel():
            raise ConfigurationError(f"state '{name}': next value has size {expr.numel()}, the state {x.numel()}")
        self._next[name] = expr

    def output(self, name: str, expr: Any) -> ca.SX:
        """Declare a named expression of one stage's states and the parameters, usable by terms.

        Parameters
        ----------
        name : str
            A new name.
        expr : casadi.SX
            The expression, a column.

        Returns
        -------
        casadi.SX
            ``expr`` as a column.
        """
        self._new_name(name, "output")
        self._outputs[name] = self._column(f"output '{name}'", expr)
        return self._outputs[name]

    def add_residual(self, name: str, expr: Expression, stages: Any = None) -> None:
        """A least-squares term: :math:`\\|r\\|^2` is added to the cost at each of ``stages``.

        Parameters
        ----------
        name : str
            A new name.
        expr : casadi.SX or callable
            :math:`r`, an expression of one stage's states, controls and parameters, or a callable
            ``stage -> expression``.
        stages : str, iterable of int, or None, optional
            One of :data:`STAGE_SETS` or stage numbers; None means ``"controls"`` if the expression
            involves a control, else ``"states"``.
        """
        self._add(_Term("residual", name, expr, ()), stages)

    def add_linear_cost(self, name: str, expr: Expression, stages: Any = None) -> None:
        """A scalar cost :math:`\\ell`, linear in the stage's variables, added at each of ``stages``.

        The condensed QP keeps its gradient only.

        Parameters
        ----------
        name : str
            A new name.
        expr : casadi.SX or callable
            :math:`\\ell`, a scalar expression or a callable ``stage -> expression``.
        stages : str, iterable of int, or None, optional
            As in :meth:`add_residual`.
        """
        self._add(_Term("linear", name, expr, ()), stages)

    def add_constraint(self, name: str, expr: Expression, stages: Any = None, *, soft: bool = False,
                       penalty: Any = 1.0, lower: Any = None, upper: Any = None) -> None:
        """Rows :math:`\\underline c \\le c \\le \\overline c` at each of ``stages``.

        Parameters
        ----------
        name : str
            A new name.
        expr : casadi.SX or callable
            :math:`c`, a column expression or a callable ``stage -> expression``.
        stages : str, iterable of int, or None, optional
            As in :meth:`add_residual`.
        soft : bool, optional
            Relax the rows with one slack per stage (module docstring); only state constraints
            (stages within 1..N, no control involved) can be soft.
        penalty : float or casadi.SX, optional
            :math:`\\rho` of a soft constraint, a number or a parameter expression.
        lower, upper : float, array_like or None, optional
            The bounds per row (as :meth:`set_bounds`); None leaves them to set later.
        """
        term = _Term("constraint", name, expr, (), soft=bool(soft), penalty=penalty)
        self._add(term, stages)
        if lower is not None or upper is not None:
            self.set_bounds(name, -math.inf if lower is None else lower, math.inf if upper is None else upper)
        if term.soft:
            if 0 in term.stages or self._depends_on_controls(term):
                del self._terms[name]
                raise ConfigurationError(f"constraint '{name}': only state constraints (stages 1..N) can be soft")
            self._slacks.append((name, ca.SX.sym(f"{name}_slack"), ca.SX.sym(f"{name}_slack_next")))

    def _add(self, term: _Term, stages: Any) -> None:
        self._new_name(term.name, term.kind)
        if not callable(term.expr):
            term.expr = self._column(f"{term.kind} '{term.name}'", term.expr)
        if stages is None:
            stages = "controls" if self._depends_on_controls(term) else "states"
        term.stages = self._stages(term, stages)
        self._terms[term.name] = term

    def _stages(self, term: _Term, stages: Any) -> tuple[int, ...]:
        n = self.horizon
        named = {"controls": range(n), "states": range(1, n + 1), "path": range(1, n),
                 "terminal": [n], "all": range(n + 1)}
        if isinstance(stages, str):
            if stages not in named:
                raise ConfigurationError(f"{term.kind} '{term.name}': stages = {stages!r}: must be one of "
                                         f"{STAGE_SETS} or stage numbers")
            return tuple(named[stages])
        try:
            values = sorted({int(k) for k in stages})
        except (TypeError, ValueError):
            raise ConfigurationError(f"{term.kind} '{term.name}': stages = {stages!r}: not stage numbers") from None
        if not values or values[0] < 0 or values[-1] > n:
            raise ConfigurationError(f"{term.kind} '{term.name}': stages = {stages!r}: out of range 0..{n}")
        return tuple(values)

    def _depends_on_controls(self, term: _Term) -> bool:
        expr = term.expr(term.stages[0] if term.stages else 0) if callable(term.expr) else term.expr
        expr = self._column(f"{term.kind} '{term.name}'", expr)
        return any(ca.depends_on(expr, u) for u in self._controls.values())

    @staticmethod
    def _column(what: str, expr: Any) -> ca.SX:
        try:
            expr = ca.SX(expr)
        except (NotImplementedError, RuntimeError, TypeError):
            raise ConfigurationError(f"{what}: {expr!r} is not a CasADi SX expression") from None
        if expr.size2() != 1 and expr.numel():
            raise ConfigurationError(f"{what}: must be a column, got {expr.size1()}x{expr.size2()}")
        return expr

    def set_bounds(self, name: str, lower: Any, upper: Any) -> None:
        """Set the numeric bounds of a control or a constraint; they can change between solves.

        Parameters
        ----------
        name : str
            A declared control (bounds per element) or constraint (per row, before softening).
        lower, upper : float or array_like
            The bounds; a number applies to every row.
        """
        term = self._terms.get(name)
        if name in self._controls:
            size = self._controls[name].numel()
        elif term is not None and term.kind == "constraint":
            size = self._constraint_size(term)
        else:
            raise ConfigurationError(f"set_bounds: '{name}' is not a declared control or constraint "
                                     f"(controls {list(self._controls)}, constraints "
                                     f"{[t.name for t in self._terms.values() if t.kind == 'constraint']})")
        lo, hi = (np.asarray(v, dtype=float).ravel() for v in (lower, upper))
        if lo.size not in (1, size) or hi.size not in (1, size):
            raise ConfigurationError(f"bounds of '{name}': {lo.size} lower and {hi.size} upper values, "
                                     f"expected {size} (or 1)")
        lo, hi = (np.full(size, v[0]) if v.size == 1 else v for v in (lo, hi))
        if np.isnan(lo).any() or np.isnan(hi).any() or (lo > hi).any():
            raise ConfigurationError(f"bounds of '{name}': need lower <= upper on every row, got {lo}, {hi}")
        self._bounds[name] = (lo, hi)

    # ------------------------------------------------------------------ access
    def names(self) -> list[str]:
        """Every declared name (one namespace for states, controls, parameters, outputs, terms).

        Returns
        -------
        list of str
            The names, by kind and then in declaration order.
        """
        return [*self._states, *self._controls, *self._parameters, *self._outputs, *self._terms]

    def get(self, name: str, kinds: tuple[str, ...] = ("state", "control", "parameter", "output")) -> ca.SX:
        """The symbol or expression declared as ``name``.

        Parameters
        ----------
        name : str
            A declared name.
        kinds : tuple of str, optional
            The kinds searched, among ``"state"``, ``"control"``, ``"parameter"``, ``"output"``.

        Returns
        -------
        casadi.SX
            The symbol, or the output's expression.
        """
        tables = {"state": self._states, "control": self._controls, "parameter": self._parameters,
                  "output": self._outputs}
        for kind in kinds:
            if name in tables[kind]:
                return tables[kind][name]
        known = [n for kind in kinds for n in tables[kind]]
        raise ConfigurationError(f"unknown {'/'.join(kinds)} '{name}' (declared: {known})")

    __getitem__ = get

    @property
    def z(self) -> ca.SX:
        """One stage's augmented state: the state parts in declaration order, then the slacks."""
        return ca.vertcat(*self._states.values(), *(s for _, s, _ in self._slacks))

    @property
    def w(self) -> ca.SX:
        """One stage's control: the control parts in declaration order, then the next slacks."""
        return ca.vertcat(*self._controls.values(), *(s for _, _, s in self._slacks))

    @property
    def p(self) -> ca.SX:
        """The parameters in declaration order."""
        return ca.vertcat(*self._parameters.values())

    @property
    def soft(self) -> tuple[str, ...]:
        """The soft constraints, in the order of their slacks."""
        return tuple(name for name, _, _ in self._slacks)

    def index(self, name: str) -> slice:
        """Where a state part lies in :attr:`z`, a control part in :attr:`w`, a parameter in :attr:`p`.

        Parameters
        ----------
        name : str
            A declared state, control or parameter.

        Returns
        -------
        slice
            Its elements.
        """
        for table in (self._states, self._controls, self._parameters):
            start = 0
            for key, sym in table.items():
                if key == name:
                    return slice(start, start + sym.numel())
                start += sym.numel()
        raise ConfigurationError(f"unknown state, control or parameter '{name}'")

    # ------------------------------------------------------------------ stage functions
    def _term_expr(self, term: _Term, stage: int) -> ca.SX:
        expr = self._column(f"{term.kind} '{term.name}'", term.expr(stage)) if callable(term.expr) else term.expr
        if term.kind == "linear" and expr.numel() != 1:
            raise ConfigurationError(f"linear cost '{term.name}': must be a scalar, got size {expr.numel()}")
        if stage == self.horizon and ca.depends_on(expr, self.w):
            raise ConfigurationError(f"{term.kind} '{term.name}': involves a control at stage N "
                                     f"({self.horizon}), which has none")
        return expr

    def _constraint_size(self, term: _Term) -> int:
        if term.size is None:
            term.size = self._term_expr(term, term.stages[0]).numel()
        return term.size

    def _build(self) -> dict[str, Any]:
        """Check the declaration; the dynamics and one Function ``(z, w, p)`` per stage."""
        if self._cache is not None:
            return self._cache
        missing = [name for name in self._states if name not in self._next]
        if missing:
            raise ConfigurationError(f"state '{missing[0]}': no next value (set_next)")
        if not self._controls:
            raise ConfigurationError("the problem has no control")
        z, w, p = self.z, self.w, self.p
        slack_z = {name: s for name, s, _ in self._slacks}
        slack_w = ca.vertcat(*(s for _, _, s in self._slacks))
        args = [z, w, p]
        try:
            dynamics = ca.Function("dynamics", args, [ca.vertcat(*(self._next[name] for name in self._states), slack_w)])
        except RuntimeError as exc:
            raise ConfigurationError(f"dynamics: involve symbols that are not declared ({_first_line(exc)})") from None
        stage_functions = []
        for k in range(self.horizon + 1):
            residuals, linear, rows, names = [], ca.SX(0), [], []
            for term in self._terms.values():
                if k not in term.stages:
                    continue
                expr = self._term_expr(term, k)
                if term.kind == "residual":
                    residuals.append(expr)
                elif term.kind == "linear":
                    linear += expr
                else:
                    if expr.numel() != self._constraint_size(term):
                        raise ConfigurationError(f"constraint '{term.name}': {expr.numel()} rows at stage {k}, "
                                                 f"{term.size} at stage {term.stages[0]}")
                    sigma = slack_z.get(term.name)
                    rows.append(ca.vertcat(expr + sigma, expr - sigma) if sigma is not None else expr)
                    names.append(term.name)
            if k < self.horizon and self._slacks:
                residuals.append(math.sqrt(SLACK_QUADRATIC) * slack_w)
                for (name, _, sigma_next) in self._slacks:
                    linear += self._terms[name].penalty * sigma_next
            outs = [ca.vertcat(*residuals), linear, *rows]
            try:
                stage_functions.append((ca.Function(f"stage{k}", args, outs), names))
            except RuntimeError as exc:
                involved = [t.name for t in self._terms.values() if k in t.stages]
                raise ConfigurationError(f"stage {k}: a term among {involved} involves symbols that are not "
                                         f"declared ({_first_line(exc)})") from None
        self._cache = {"dynamics": dynamics, "stages": stage_functions}
        return self._cache

    def _stage(self, k: int, z: ca.SX, w: ca.SX | None, p: ca.SX) -> tuple[ca.SX, ca.SX, list[tuple[str, ca.SX]]]:
        """``(residual, linear cost, [(constraint, rows)])`` of stage k at these variables."""
        function, names = self._build()["stages"][k]
        out = function(z, ca.SX.zeros(self.w.numel()) if w is None else w, p)
        return out[0], out[1], list(zip(names, out[2:]))

    def row_bounds(self, stage: int, exclude: Iterable[str] = ()) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of the constraint rows of ``stage``, in row order.

        Parameters
        ----------
        stage : int
            The stage, 0..N.
        exclude : iterable of str, optional
            Constraints left out.

        Returns
        -------
        tuple of numpy.ndarray
            Lower and upper bounds; a soft constraint's rows are :math:`(\\underline c, \\infty)`
            for :math:`c + \\sigma` and :math:`(-\\infty, \\overline c)` for :math:`c - \\sigma`.
        """
        skip = set(exclude)
        lows, highs = [np.zeros(0)], [np.zeros(0)]
        for term in self._terms.values():
            if term.kind != "constraint" or stage not in term.stages or term.name in skip:
                continue
            if term.name not in self._bounds:
                raise ConfigurationError(f"constraint '{term.name}': bounds not set (set_bounds)")
            lo, hi = self._bounds[term.name]
            if term.soft:
                lows += [lo, np.full(lo.size, -math.inf)]
                highs += [np.full(hi.size, math.inf), hi]
            else:
                lows.append(lo)
                highs.append(hi)
        return np.concatenate(lows), np.concatenate(highs)

    def control_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of one stage's control :attr:`w` (slacks in :math:`[0, \\infty)`).

        Returns
        -------
        tuple of numpy.ndarray
            Lower and upper bounds, of the size of :attr:`w`.
        """
        lows = [self._bounds[name][0] for name in self._controls] + [np.zeros(len(self._slacks))]
        highs = [self._bounds[name][1] for name in self._controls] + [np.full(len(self._slacks), math.inf)]
        return np.concatenate(lows), np.concatenate(highs)


def _first_line(exc: Exception) -> str:
    lines = [line for line in str(exc).splitlines() if line.strip()]
    return lines[-1].strip() if lines else type(exc).__name__
