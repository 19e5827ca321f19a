"""Transcribe a loaded problem into its NLP."""

from __future__ import annotations

from codesign_nlp.nlp.options import TranscriptionOptions
from codesign_nlp.nlp.robot import CodesignNLP

__all__ = ["transcribe"]


def transcribe(problem, options: TranscriptionOptions | None = None) -> CodesignNLP:
    """The NLP of a loaded problem (any robot: fixed-base tasks or a legged gait).

    Args:
        problem: A loaded :class:`~codesign_nlp.problem.spec.Problem`.
        options: :class:`~codesign_nlp.nlp.options.TranscriptionOptions`
            (defaults if None).
    """
    return CodesignNLP(problem, options)
