"""Tests of the transcription options (codesign_nlp.nlp.options)."""

from __future__ import annotations

import pytest

from codesign_nlp.exceptions import TranscriptionError
from codesign_nlp.nlp.options import CONSTRAINT_CURVATURES, TranscriptionOptions


@pytest.mark.parametrize(
    ("value", "with_trunk", "without_trunk"),
    [
        ("auto", "none", "kinematic"),
        ("none", "none", "none"),
        ("kinematic", "kinematic", "kinematic"),
        ("kinematic-convex", "kinematic-convex", "kinematic-convex"),
        ("full", "full", "kinematic"),
    ],
)
def test_resolved_curvature(value, with_trunk, without_trunk):
    """Every curvature resolves for robots with and without a trunk equation ("full" without one is "kinematic")."""
    options = TranscriptionOptions(value)
    assert options.resolved_curvature(True) == with_trunk
    assert options.resolved_curvature(False) == without_trunk


def test_every_listed_value_is_accepted():
    """The one list of valid values is what the constructor accepts."""
    for value in CONSTRAINT_CURVATURES:
        assert TranscriptionOptions(value).constraint_curvature == value


def test_unknown_curvature_is_rejected():
    """An unknown constraint_curvature is a TranscriptionError naming the option and the valid values."""
    with pytest.raises(TranscriptionError, match=r"constraint_curvature must be one of \['auto'"):
        TranscriptionOptions("exact")
