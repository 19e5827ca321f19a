"""Transcription options: choices that shape the NLP, not the solver.

A problem file's ``[transcription]`` table is read into a
:class:`TranscriptionOptions` (:func:`codesign_nlp.problem.load_transcription_options`);
the NLP (:class:`codesign_nlp.nlp.robot.CodesignNLP`) honours every option for
every robot. Solver settings (iteration limits, tolerances, Hessian kind) live
in :class:`codesign_nlp.solvers.settings.SolverSettings` instead.
"""

from __future__ import annotations

from dataclasses import dataclass

from codesign_nlp.exceptions import TranscriptionError

__all__ = [
    "CONSTRAINT_CURVATURES",
    "OBJECTIVE_CURVATURES",
    "TranscriptionOptions",
]

CONSTRAINT_CURVATURES = ("auto", "none", "kinematic", "kinematic-convex", "full")
"""Valid values of :attr:`TranscriptionOptions.constraint_curvature` (the one list)."""
OBJECTIVE_CURVATURES = ("gauss-newton", "exact")
"""Valid values of :attr:`TranscriptionOptions.objective_curvature` (the one list)."""


@dataclass(frozen=True)
class TranscriptionOptions:
    """How a problem is transcribed into an NLP.

    Attributes:
        constraint_curvature: The constraint part of the Lagrangian Hessian
            that the NLP supplies to Ipopt's ``hess_lag`` beside the
            Gauss-Newton term ``J_r^T J_r`` of the effort:

            * ``"none"``: nothing (a pure Gauss-Newton Hessian, positive
              semi-definite);
            * ``"kinematic"``: the exact Hessian of the tracking rows;
            * ``"kinematic-convex"``: its positive part, sample by sample;
            * ``"full"``: ``"kinematic"`` plus the trunk equation's exact
              curvature (CasADi second derivatives of the base wrenches,
              :mod:`codesign_nlp.nlp.trunk_curvature`); for a robot without a
              trunk equation it equals ``"kinematic"``;
            * ``"auto"`` (default): ``"kinematic"`` when the problem has no
              trunk equation, ``"none"`` when it has one (measured on the
              Laikago files: the indefinite kinematic curvature slows the
              legged solves, see :mod:`codesign_nlp.nlp.robot`).

        objective_curvature: The objective part of that Hessian:
            ``"gauss-newton"`` (default: ``J_r^T J_r`` alone, positive
            semi-definite) or ``"exact"`` (plus the residual curvature
            ``sum_k r_k d2 r_k/dx2`` of the torque rows,
            :mod:`codesign_nlp.nlp.effort_curvature`: Newton's Hessian of the
            effort, for optima whose Gauss-Newton steps crawl; not with
            ``[[actuators]]``).

    Raises:
        TranscriptionError: an unknown ``constraint_curvature`` or ``objective_curvature``.
    """

    constraint_curvature: str = "auto"
    objective_curvature: str = "gauss-newton"

    def __post_init__(self) -> None:
        if self.constraint_curvature not in CONSTRAINT_CURVATURES:
            raise TranscriptionError(
                f"constraint_curvature must be one of {list(CONSTRAINT_CURVATURES)}, "
                f"got {self.constraint_curvature!r}"
            )
        if self.objective_curvature not in OBJECTIVE_CURVATURES:
            raise TranscriptionError(
                f"objective_curvature must be one of {list(OBJECTIVE_CURVATURES)}, "
                f"got {self.objective_curvature!r}"
            )

    def resolved_curvature(self, has_trunk_equation: bool) -> str:
        """The curvature actually used: ``"auto"`` resolved (see the class docstring)."""
        if self.constraint_curvature == "auto":
            return "none" if has_trunk_equation else "kinematic"
        if self.constraint_curvature == "full" and not has_trunk_equation:
            return "kinematic"
        return self.constraint_curvature
