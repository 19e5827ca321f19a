"""Transcribe a loaded problem into its NLP."""

from __future__ import annotations

from codesign_nlp.nlp.legged import LeggedCodesignNLP
from codesign_nlp.nlp.options import TranscriptionOptions
from codesign_nlp.nlp.transcription import CodesignNLP

__all__ = ["transcribe"]


def transcribe(problem, options: TranscriptionOptions | None = None):
    """The NLP of a loaded problem.

    Args:
        problem: A loaded :class:`~codesign_nlp.problem.load.Problem`.
        options: :class:`~codesign_nlp.nlp.options.TranscriptionOptions`
            (defaults if None).

    Returns:
        The transcribed NLP.
    """
    options = options or TranscriptionOptions()
    if problem.gait is not None:
        return LeggedCodesignNLP(problem, constraint_curvature=options.resolved_curvature(True))
    return CodesignNLP(problem)
