"""codesign_nlp: simultaneous design and motion optimization of robots.

A robot's kinematic design (SE(3) frames on a Pinocchio model) and its motion
(B-spline joint trajectories) are optimised together for the effort
1/2 int tau^T tau dt of the tasks it repeats, with torque derivatives from the
recursive differential dynamics (Kwon-Choi-Park) inside an Ipopt NLP.

The public names below are the way in from Python (conventions of twists,
frames and units in ``docs/conventions.md``; the data flow in
``docs/architecture.md``)::

    from codesign_nlp import solve_file
    outcome = solve_file("problems/planar_2r_three_tasks.toml", "ipopt", out_dir="results/2r")
    outcome.record["effort_final"]        # [N^2 m^2 s]
"""

from codesign_nlp.version import __version__

from codesign_nlp.app.pipeline import SolveOutcome, load_and_transcribe, solve_file, solve_transcribed
from codesign_nlp.dynamics.chain import ChainDerivatives, serial_chain_derivatives, serial_chain_inverse_dynamics
from codesign_nlp.exceptions import CodesignError
from codesign_nlp.model.bspline import ClampedBSpline
from codesign_nlp.model.design import Design
from codesign_nlp.model.design_rules import DesignRule, ModelInertiaRule, PointMassRodRule
from codesign_nlp.model.design_variables import DesignParametrization, FramePerturbation, FrameTranslation, LinkLength
from codesign_nlp.nlp.options import TranscriptionOptions
from codesign_nlp.nlp.robot import CodesignNLP
from codesign_nlp.nlp.transcribe import transcribe
from codesign_nlp.problem.load import load_problem, load_solver_settings, load_transcription_options
from codesign_nlp.problem.spec import Problem
from codesign_nlp.results.store import LoadedResult, load_result
from codesign_nlp.solvers.base import HistoryObserver, IterationRecord, SolveObserver, SolveResult
from codesign_nlp.solvers.registry import SOLVERS
from codesign_nlp.solvers.settings import SolverSettings
from codesign_nlp.verify.report import verify_result

__all__ = [
    "ChainDerivatives",
    "ClampedBSpline",
    "CodesignError",
    "CodesignNLP",
    "Design",
    "DesignParametrization",
    "DesignRule",
    "FramePerturbation",
    "FrameTranslation",
    "HistoryObserver",
    "IterationRecord",
    "LinkLength",
    "LoadedResult",
    "ModelInertiaRule",
    "PointMassRodRule",
    "Problem",
    "SOLVERS",
    "SolveObserver",
    "SolveOutcome",
    "SolveResult",
    "SolverSettings",
    "TranscriptionOptions",
    "__version__",
    "load_and_transcribe",
    "load_problem",
    "load_result",
    "load_solver_settings",
    "load_transcription_options",
    "serial_chain_derivatives",
    "serial_chain_inverse_dynamics",
    "solve_file",
    "solve_transcribed",
    "transcribe",
    "verify_result",
]
