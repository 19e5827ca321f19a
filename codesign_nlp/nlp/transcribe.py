"""Choose the transcription of a problem: fixed-base tasks or a legged gait."""

from __future__ import annotations

__all__ = ["transcribe"]


def transcribe(problem, settings=None):
    """The NLP of a loaded problem.

    Args:
        problem: A loaded :class:`~codesign_nlp.problem.load.Problem`.
        settings: Optional :class:`~codesign_nlp.solvers.settings.SolverSettings`;
            its ``constraint_curvature`` selects the Hessian variant of legged
            NLPs.

    Returns:
        :class:`~codesign_nlp.nlp.legged.LeggedCodesignNLP` for a floating-base
        problem with a ``[gait]``, else
        :class:`~codesign_nlp.nlp.transcription.CodesignNLP`.
    """
    if getattr(problem, "gait", None) is not None:
        from codesign_nlp.nlp.legged import LeggedCodesignNLP

        curvature = getattr(settings, "constraint_curvature", "none")
        return LeggedCodesignNLP(problem, constraint_curvature=curvature)
    from codesign_nlp.nlp.transcription import CodesignNLP

    return CodesignNLP(problem)
