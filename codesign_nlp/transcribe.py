"""Choose the transcription of a problem: fixed-base tasks or a legged gait."""

from __future__ import annotations

__all__ = ["transcribe"]


def transcribe(problem):
    """The NLP of a loaded problem.

    Returns:
        :class:`~codesign_nlp.legged.LeggedCodesignNLP` for a floating-base
        problem with a ``[gait]``, else
        :class:`~codesign_nlp.transcription.CodesignNLP`.
    """
    if getattr(problem, "gait", None) is not None:
        from .legged import LeggedCodesignNLP

        return LeggedCodesignNLP(problem)
    from .transcription import CodesignNLP

    return CodesignNLP(problem)
