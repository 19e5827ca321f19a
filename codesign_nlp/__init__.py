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

Every public name but ``__version__`` is loaded when first used (PEP 562
module ``__getattr__``): ``import codesign_nlp`` -- and so every ``codesign``
command, whose module lives in this package -- does not pay for Pinocchio,
CasADi, MuJoCo or Matplotlib until a name that needs them is touched.
:data:`_EXPORTS` is the one table of where each name lives.
"""

import importlib

from codesign_nlp.version import __version__

_EXPORTS = {
    "ChainDerivatives": "codesign_nlp.dynamics.chain",
    "ClampedBSpline": "codesign_nlp.model.bspline",
    "CodesignError": "codesign_nlp.exceptions",
    "CodesignNLP": "codesign_nlp.nlp.robot",
    "Design": "codesign_nlp.model.design",
    "DesignParametrization": "codesign_nlp.model.design_variables",
    "DesignRule": "codesign_nlp.model.design_rules",
    "FramePerturbation": "codesign_nlp.model.design_variables",
    "FrameTranslation": "codesign_nlp.model.design_variables",
    "HistoryObserver": "codesign_nlp.solvers.base",
    "IterationRecord": "codesign_nlp.solvers.base",
    "LinkLength": "codesign_nlp.model.design_variables",
    "LoadedResult": "codesign_nlp.results.store",
    "ModelInertiaRule": "codesign_nlp.model.design_rules",
    "PointMassRodRule": "codesign_nlp.model.design_rules",
    "Problem": "codesign_nlp.problem.spec",
    "SOLVERS": "codesign_nlp.solvers.registry",
    "SolveObserver": "codesign_nlp.solvers.base",
    "SolveOutcome": "codesign_nlp.app.pipeline",
    "SolveResult": "codesign_nlp.solvers.base",
    "SolverSettings": "codesign_nlp.solvers.settings",
    "TranscriptionOptions": "codesign_nlp.nlp.options",
    "load_and_transcribe": "codesign_nlp.app.pipeline",
    "load_problem": "codesign_nlp.problem.load",
    "load_result": "codesign_nlp.results.store",
    "load_solver_settings": "codesign_nlp.problem.load",
    "load_transcription_options": "codesign_nlp.problem.load",
    "serial_chain_derivatives": "codesign_nlp.dynamics.chain",
    "serial_chain_inverse_dynamics": "codesign_nlp.dynamics.chain",
    "solve_file": "codesign_nlp.app.pipeline",
    "solve_transcribed": "codesign_nlp.app.pipeline",
    "transcribe": "codesign_nlp.nlp.transcribe",
    "verify_result": "codesign_nlp.verify.report",
}
"""Public name -> the module that defines it."""


def __getattr__(name: str):
    """The public ``name`` from its defining module (imported on first use), PEP 562."""
    try:
        module = _EXPORTS[name]
    except KeyError:
        raise AttributeError(f"module 'codesign_nlp' has no attribute {name!r}") from None
    return getattr(importlib.import_module(module), name)


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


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
