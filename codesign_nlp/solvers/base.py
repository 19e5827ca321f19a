"""What every solver shares: its result, its interface, its observers and its registry.

* :class:`SolveResult` -- the outcome of one run (the schema of ``result.json``).
* :class:`Solver` -- the interface the pipeline, ``compare`` and ``reproduce``
  use: a ``name``, a ``description`` and ``solve(nlp, x0, observer)``.
* :class:`SolveObserver` -- told when a solve starts (:class:`SolveStart`),
  after every iteration (:class:`IterationRecord`) and when it returns (like
  crocoddyl's ``setCallbacks`` or aligator's ``HistoryCallback``);
  :class:`CompositeObserver` fans out to several, :class:`HistoryObserver`
  keeps the iteration history (``SolveResult.history``). An observer that
  raises stops the solve: the exception leaves ``solve``.
* :class:`SolverRegistry` -- solver names, their descriptions and the
  factories that build them. The package's registry, with the built-in
  solvers, is :data:`codesign_nlp.solvers.registry.SOLVERS`; adding a solver
  is a new module with a solver class and one ``register`` call.

A solver sees the NLP only through the members of
:class:`codesign_nlp.nlp.base.NLP` (variables, bounds, residual and its
Jacobian, effort, constraints and their derivatives).
"""

from __future__ import annotations

import contextlib
import dataclasses
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Callable, Iterator, Mapping, Protocol, Sequence

import numpy as np

from codesign_nlp.exceptions import SolverError
from codesign_nlp.solvers.settings import SolverSettings

if TYPE_CHECKING:
    from codesign_nlp.nlp.base import NLP

__all__ = [
    "CompositeObserver",
    "HistoryObserver",
    "IterationRecord",
    "Multipliers",
    "SolveObserver",
    "SolveResult",
    "SolveStart",
    "Solver",
    "SolverEntry",
    "SolverFactory",
    "SolverRegistry",
    "checked_start",
    "maximum_violation",
]


@dataclass(frozen=True)
class Multipliers:
    """Lagrange multipliers of an NLP's rows and variable bounds (CasADi's sign convention).

    The Lagrangian is ``L = f(x) + lam_g^T g(x) + lam_x^T x``: a row or a
    variable at its upper bound has a multiplier >= 0, at its lower bound
    <= 0, an inactive one 0. Both belong to the NLP's own rows and
    variables (its units, not a solver's scaled ones).

    Attributes:
        constraints: (m,) ``lam_g``, one per row of ``nlp.constraint_names``.
        bounds: (n,) ``lam_x``, one per variable.
    """

    constraints: np.ndarray
    bounds: np.ndarray


@dataclass
class SolveResult:
    """Outcome of one solver run (the schema of ``result.json``).

    Attributes:
        solver: Solver name (``ipopt``, ``pg``, ``ipopt-fd``, ``ipopt-ad``).
        status: Solver's own return status.
        success: True when the solver reports convergence.
        iterations: Iterations taken.
        wall_time_s: Wall time of the solve [s].
        x: Final variables.
        effort_initial: Effort at the initial point [N^2 m^2 s].
        effort_final: Effort at the final point [N^2 m^2 s].
        jacobian_evaluations: Torque-Jacobian evaluations.
        history: Per-iteration records ``{"iteration", "effort", "time_s",
            "constraint_violation", ...}`` (:meth:`IterationRecord.history_entry`).
        multipliers: The final point's :class:`Multipliers` (None: a solver
            without them, e.g. the projected gradient).
    """

    solver: str
    status: str
    success: bool
    iterations: int
    wall_time_s: float
    x: np.ndarray
    effort_initial: float
    effort_final: float
    jacobian_evaluations: int
    history: list[dict] = field(default_factory=list)
    multipliers: Multipliers | None = None


# ------------------------------------------------------------------ observers
@dataclass(frozen=True)
class SolveStart:
    """What a solver tells its observer before its first iteration.

    Attributes:
        solver: Solver name.
        n_variables: Length of x.
        n_constraints: Number of constraint rows g(x).
        effort_initial: Effort at the start point [N^2 m^2 s] (NaN if it
            could not be evaluated).
        iteration_limit: The solver's iteration limit.
    """

    solver: str
    n_variables: int
    n_constraints: int
    effort_initial: float
    iteration_limit: int


@dataclass(frozen=True)
class IterationRecord:
    """One iterate of a solve.

    Attributes:
        iteration: Iteration number, 0 for the start point.
        effort: Effort at the iterate [N^2 m^2 s].
        elapsed_s: Wall time since the solve started [s].
        constraint_violation: Largest violation of the constraint and
            variable bounds at the iterate [m, rad, N], None if the solver
            does not report it.
        details: Solver-specific values (e.g. the projected gradient's
            ``objective``, ``step_size``, ``projected_gradient_norm``).
        x: (n_variables,) the iterate, None if the solver does not report
            it (what an interrupted solve saves; not part of the history).
    """

    iteration: int
    effort: float
    elapsed_s: float
    constraint_violation: float | None = None
    details: Mapping[str, float | None] = field(default_factory=dict)
    x: np.ndarray | None = field(default=None, compare=False, repr=False)

    def history_entry(self) -> dict:
        """The record as a ``result.json`` history entry (``time_s`` is :attr:`elapsed_s`)."""
        entry: dict = {"iteration": self.iteration, "effort": self.effort, "time_s": self.elapsed_s}
        if self.constraint_violation is not None:
            entry["constraint_violation"] = self.constraint_violation
        entry.update(self.details)
        return entry


class SolveObserver:
    """Base class of the observers of a solve; every method does nothing.

    Subclasses override what they need. ``on_start`` comes once before the
    first iteration, ``on_iteration`` once per iterate (iterate 0 is the
    start point), ``on_finish`` once when ``solve`` returns its result (not
    when it raises). An exception raised by a method stops the solve and
    leaves ``solve`` unchanged.
    """

    def on_start(self, start: SolveStart) -> None:
        """Called once, before the first iteration."""

    def on_iteration(self, record: IterationRecord) -> None:
        """Called after every iterate."""

    def on_finish(self, result: SolveResult) -> None:
        """Called once with the result ``solve`` returns."""


class CompositeObserver(SolveObserver):
    """Tells several observers, in order.

    Args:
        observers: The observers (None entries are skipped).
    """

    def __init__(self, observers: Sequence[SolveObserver | None]):
        self.observers = tuple(o for o in observers if o is not None)

    def on_start(self, start: SolveStart) -> None:
        for observer in self.observers:
            observer.on_start(start)

    def on_iteration(self, record: IterationRecord) -> None:
        for observer in self.observers:
            observer.on_iteration(record)

    def on_finish(self, result: SolveResult) -> None:
        for observer in self.observers:
            observer.on_finish(result)


class HistoryObserver(SolveObserver):
    """Keeps every iteration record of a solve (without its iterate) and the last finite iterate.

    Attributes:
        records: The :class:`IterationRecord` of every iterate, in order,
            with ``x`` dropped (one vector is kept, not one per iteration).
        last: The latest record whose ``x`` is given and finite, ``x``
            included (None before the first).
        start: The :class:`SolveStart` of the solve (None before it starts).
        result: The returned :class:`SolveResult` (None until it returns).
    """

    def __init__(self) -> None:
        self.records: list[IterationRecord] = []
        self.last: IterationRecord | None = None
        self.start: SolveStart | None = None
        self.result: SolveResult | None = None

    def on_start(self, start: SolveStart) -> None:
        self.start = start

    def on_iteration(self, record: IterationRecord) -> None:
        if record.x is not None:
            if np.all(np.isfinite(record.x)):
                self.last = record
            record = dataclasses.replace(record, x=None)
        self.records.append(record)

    def on_finish(self, result: SolveResult) -> None:
        self.result = result

    def history(self) -> list[dict]:
        """The records as ``result.json`` history entries."""
        return [record.history_entry() for record in self.records]


# ------------------------------------------------------------------ solvers
class Solver(Protocol):
    """A solver of the design-and-motion NLP.

    Attributes:
        name: The name it is registered under and writes to results.
        description: One line for the command-line help and reports.
    """

    name: str
    description: str

    def solve(
        self, nlp: NLP, x0: np.ndarray | None = None, observer: SolveObserver | None = None
    ) -> SolveResult:
        """Solve nlp from x0 (default ``nlp.initial_guess()``), telling observer.

        Returns the result also when the solver stops without converging
        (``success`` False); raises :class:`~codesign_nlp.exceptions.SolverError`
        when it cannot run.
        """
        ...


SolverFactory = Callable[[SolverSettings, "NLP"], Solver]
"""Builds a solver for an NLP from the problem file's settings: ``factory(settings, nlp)``."""


@dataclass(frozen=True)
class SolverEntry:
    """A registered solver: its name, description, factory and the settings it always uses.

    Attributes:
        fixed_settings: Settings fields the solver overrides whatever the
            problem file says (``ipopt-lbfgs``: ``{"hessian": "lbfgs"}``);
            :meth:`SolverRegistry.settings_for` applies them, so that
            ``result.json`` records what the solver used.
    """

    name: str
    description: str
    factory: SolverFactory
    fixed_settings: Mapping[str, object] = field(default_factory=dict)


class SolverRegistry:
    """Solver names -> (description, factory), in registration order.

    ``codesign solve --solver``, ``compare`` and ``reproduce`` list and build
    solvers through a registry (:data:`codesign_nlp.solvers.registry.SOLVERS`).
    """

    def __init__(self) -> None:
        self._entries: dict[str, SolverEntry] = {}

    def register(self, name: str, description: str, factory: SolverFactory,
                 fixed_settings: Mapping[str, object] | None = None) -> None:
        """Add a solver.

        Args:
            name: Its name (``--solver NAME``), not yet registered.
            description: One line for the help text.
            factory: ``factory(settings, nlp) -> Solver``; the solver's
                ``name`` must be ``name``. It gets the settings with
                ``fixed_settings`` applied.
            fixed_settings: :class:`SolverSettings` fields this solver always
                uses (they replace the problem file's values).

        Raises:
            SolverError: an empty name, or a name already registered.
        """
        if not name or not name.strip():
            raise SolverError("a solver name must not be empty")
        if name in self._entries:
            raise SolverError(f"solver '{name}' is already registered")
        fixed = dict(fixed_settings or {})
        unknown = sorted(set(fixed) - {f.name for f in dataclasses.fields(SolverSettings)})
        if unknown:
            raise SolverError(f"solver '{name}': unknown fixed settings {', '.join(unknown)}")
        self._entries[name] = SolverEntry(name, description, factory, fixed)

    def unregister(self, name: str) -> SolverEntry:
        """Remove a solver and return its entry.

        Raises:
            SolverError: an unknown name (the message lists the known ones).
        """
        entry = self.entry(name)
        del self._entries[name]
        return entry

    @contextlib.contextmanager
    def temporarily(self, name: str, description: str, factory: SolverFactory) -> Iterator[SolverEntry]:
        """Register a solver for the duration of a ``with`` block (replacing one of that name).

        The previous registration of ``name``, if any, is restored on exit,
        in its place of the order.
        """
        previous = dict(self._entries)
        self._entries.pop(name, None)
        self.register(name, description, factory)
        try:
            yield self._entries[name]
        finally:
            self._entries = previous

    def names(self) -> tuple[str, ...]:
        """The registered names, in registration order."""
        return tuple(self._entries)

    def entries(self) -> tuple[SolverEntry, ...]:
        """The registered entries, in registration order."""
        return tuple(self._entries.values())

    def __contains__(self, name: object) -> bool:
        return name in self._entries

    def entry(self, name: str) -> SolverEntry:
        """The entry of a registered solver.

        Raises:
            SolverError: an unknown name (the message lists the known ones).
        """
        try:
            return self._entries[name]
        except KeyError:
            raise SolverError(f"unknown solver '{name}' (choose from {', '.join(self._entries)})") from None

    def settings_for(self, name: str, settings: SolverSettings | None) -> SolverSettings | None:
        """The settings the solver registered as ``name`` runs with: settings with its fixed settings applied.

        Raises:
            SolverError: an unknown name.
        """
        fixed = self.entry(name).fixed_settings
        if settings is None or not fixed:
            return settings
        return dataclasses.replace(settings, **fixed)

    def create(self, name: str, settings: SolverSettings, nlp: NLP) -> Solver:
        """Build the solver registered as ``name`` for nlp.

        Raises:
            SolverError: an unknown name, or a factory whose solver has
                another name.
        """
        solver = self.entry(name).factory(self.settings_for(name, settings), nlp)
        if solver.name != name:
            raise SolverError(f"the factory of solver '{name}' built a solver named '{solver.name}'")
        return solver

    def help_text(self) -> str:
        """``"name: description; ..."`` of every registered solver."""
        return "; ".join(f"{entry.name}: {entry.description}" for entry in self._entries.values())


# ------------------------------------------------------------------ helpers
def checked_start(nlp: NLP, x0: np.ndarray | None) -> np.ndarray:
    """The start point of a solve: ``nlp.initial_guess()`` if x0 is None, else x0 as a float vector.

    Raises:
        InputShapeError: x0 of the wrong length, or holding NaN/inf.
    """
    if x0 is None:
        return nlp.initial_guess()
    return nlp.check_shape(x0)


def maximum_violation(
    x: np.ndarray, g: np.ndarray, lower: np.ndarray, upper: np.ndarray, g_lower: np.ndarray, g_upper: np.ndarray
) -> float:
    """Largest violation of the variable bounds and the constraint bounds (as ``nlp.constraint_violation``)."""
    v = [np.max(np.maximum(g_lower - g, g - g_upper), initial=0.0), np.max(np.maximum(lower - x, x - upper), initial=0.0)]
    return float(max(v))
