"""Problem statements and problem files.

:mod:`codesign_nlp.problem.spec` holds the statement (:class:`Problem` and its
frozen spec dataclasses, which build the runtime objects);
:mod:`codesign_nlp.problem.load` reads it, the solver settings and the
transcription options from a TOML problem file (``docs/problem-files.md``).
:mod:`codesign_nlp.problem.trajectories` and :mod:`codesign_nlp.problem.gait`
compute the task paths and the legged gait.
"""

from codesign_nlp.problem.load import (
    load_problem,
    load_problem_text,
    load_problem_with_settings,
    load_solver_settings,
    load_transcription_options,
    read_problem_text,
)
from codesign_nlp.problem.spec import (
    CircleTrajectory,
    ConstraintsSpec,
    CsvTrajectory,
    DesignRuleSpec,
    DesignVariableSpec,
    FrameSpec,
    FrameVariableSpec,
    GaitSpec,
    HelixTrajectory,
    LineTrajectory,
    LinkLengthVariableSpec,
    MotionSpec,
    ObjectiveSpec,
    PolygonTrajectory,
    Problem,
    RobotSpec,
    TaskSpec,
    TrackingSpec,
    TranslationVariableSpec,
    TrunkSpec,
    WaypointTrajectory,
)

__all__ = [
    "CircleTrajectory",
    "ConstraintsSpec",
    "CsvTrajectory",
    "DesignRuleSpec",
    "DesignVariableSpec",
    "FrameSpec",
    "FrameVariableSpec",
    "GaitSpec",
    "HelixTrajectory",
    "LineTrajectory",
    "LinkLengthVariableSpec",
    "MotionSpec",
    "ObjectiveSpec",
    "PolygonTrajectory",
    "Problem",
    "RobotSpec",
    "TaskSpec",
    "TrackingSpec",
    "TranslationVariableSpec",
    "TrunkSpec",
    "WaypointTrajectory",
    "load_problem",
    "load_problem_text",
    "load_problem_with_settings",
    "load_solver_settings",
    "load_transcription_options",
    "read_problem_text",
]
