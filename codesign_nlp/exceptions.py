"""One exception hierarchy for the whole package.

Every error raised on purpose by codesign_nlp derives from
:class:`CodesignError`, so that callers (and the CLI, which turns them into a
one-line reason and a non-zero exit) can catch them in one place. Messages name
the offending item (frame, variable, argument, file key).
"""

__all__ = [
    "CodesignError",
    "DesignError",
    "DynamicsError",
    "GaitError",
    "InputShapeError",
    "InputValueError",
    "NativeBuildError",
    "NotSupportedError",
    "ProblemFileError",
    "ResultWriteError",
    "SolveFailed",
    "SolveInterrupted",
    "SolverError",
    "StepTimeout",
    "SweepError",
    "TrajectoryError",
    "TranscriptionError",
    "UnreachableTaskError",
]


class CodesignError(Exception):
    """Base class of every error raised by codesign_nlp."""


class DesignError(CodesignError):
    """Invalid robot design: frame tree, joint axis, design variable or rule."""


class InputShapeError(CodesignError, ValueError):
    """An array argument has the wrong shape, or holds NaN/inf values."""


class NativeBuildError(CodesignError):
    """The package's C kernels could not be built: no C compiler, or a failing compilation."""


class ProblemFileError(CodesignError):
    """A problem file is malformed: unknown key, wrong type, invalid value."""


class UnreachableTaskError(CodesignError):
    """A task trajectory cannot be reached by the robot's initial design."""


class GaitError(CodesignError):
    """Gait parameters violate the stability margin or are inconsistent."""


class SolverError(CodesignError):
    """A solver failed (iteration limit, infeasible restoration, NaN)."""


class TranscriptionError(CodesignError, ValueError):
    """Invalid transcription options, or a problem the NLP cannot transcribe."""


class NotSupportedError(SolverError):
    """A solver variant that does not exist for this kind of NLP (a comparison row ``not_supported: ...``)."""


class StepTimeout(SolverError):
    """A solve ran longer than its wall-time limit (the reproduction's per-solve limit)."""


class SolveFailed(SolverError):
    """A solve in a separate process failed or ended without a result; the message is its error."""


class TrajectoryError(CodesignError, ValueError):
    """Invalid trajectory parameters or trajectory file (a value, not a shape)."""


class DynamicsError(CodesignError, ValueError):
    """An invalid request to the dynamics (e.g. an unknown method name)."""


class SweepError(CodesignError, ValueError):
    """An invalid sweep file or sweep point, an unreachable scheduler, or an unreadable sweep folder."""


class InputValueError(CodesignError, ValueError):
    """An array argument has the right shape but values that are not physical (e.g. a negative mass)."""


class ResultWriteError(CodesignError):
    """A result could not be written where asked; it was written to ``fallback`` instead (None if nowhere)."""

    def __init__(self, message: str, fallback=None):
        super().__init__(message)
        self.fallback = fallback


class SolveInterrupted(CodesignError, KeyboardInterrupt):
    """A solve stopped by Ctrl-C (SIGINT); ``outcome`` holds what it had reached.

    ``outcome`` is a :class:`codesign_nlp.app.pipeline.SolveOutcome` whose
    result has status ``"interrupted"``, ``success`` False and the last
    iterate (the start point if there was none yet), ready for
    ``write_outcome``. It is also a ``KeyboardInterrupt``, so that code that
    stops on Ctrl-C still stops; code that turns any ``Exception`` into a
    failed row or step must let it through.
    """

    def __init__(self, message: str, outcome=None):
        super().__init__(message)
        self.outcome = outcome
