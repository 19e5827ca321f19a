"""The residual curvature of the effort: with it the Hessian of the objective is exact (Newton, not Gauss-Newton).

The effort is ``1/2 r^T r`` with ``r_ji = sqrt(w w_j) tau_ji`` (chain weight
w, quadrature weight w_j of effort point t_j, joint i; thesis eq. 3.3.22,
:mod:`codesign_nlp.nlp.robot`), so its Hessian is::

    d2/dx2 1/2 r^T r = J_r^T J_r + sum_k r_k d2 r_k/dx2
                     = J_r^T J_r + sum_chains sum_j lam_j^T d2 tau(z_j)/dx2,
    lam_ji = sqrt(w w_j) r_ji = w w_j tau_ji.

The solver always adds the Gauss-Newton term ``J_r^T J_r``; this module
gives the second term, exactly (:class:`~codesign_nlp.nlp.chain_curvature.ChainCurvature`
on the joint torques, with the tip wrench of the foot force where a chain
is in contact). Near an optimum whose torques are far from zero (every
effort optimum: the robot holds itself against gravity) the Gauss-Newton
term alone converges linearly at best; with the residual curvature Ipopt's
Newton steps converge quadratically, at the price of an indefinite Hessian
away from it (Ipopt's inertia correction handles it). Chosen by
:attr:`TranscriptionOptions.objective_curvature
<codesign_nlp.nlp.options.TranscriptionOptions.objective_curvature>`
(``"exact"``); the regularisation rows are linear in x and have none. Not
available with ``[[actuators]]`` (their rows are not torques: refused by the
NLP).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from codesign_nlp.nlp.base import ChainTranscription, Scenario
from codesign_nlp.nlp.chain_curvature import ChainCurvature

__all__ = [
    "EffortCurvature",
]


class EffortCurvature:
    """Exact upper-triangle ``sum_k r_k d2 r_k/dx2`` of the effort's torque rows, every chain.

    Args:
        tasks: The NLP's chains (their effort points, weights and variable offsets).
        scenarios: The NLP's scenarios (each chain's base motion).
        parametrization, design0, rule: The NLP's design parametrization,
            initial design and design rule.
        n_design: Size of the frame design variables xi.
        n_variables: Size of x.
        windows: Per chain, ``(start, p1)`` of its effort points' basis windows.

    Attributes:
        keys: The column-major upper-triangle keys ``col * n + row`` it fills.
    """

    def __init__(self, tasks: Sequence[ChainTranscription], scenarios: Sequence[Scenario], parametrization,
                 design0, rule, n_design: int, n_variables: int, windows: Sequence[tuple[np.ndarray, int]]):
        self.tasks = list(tasks)
        self.scenarios = list(scenarios)
        self._chains = [
            ChainCurvature(task, "torques", parametrization, design0, rule, n_design, n_variables, window)
            for task, window in zip(self.tasks, windows)
        ]
        keys = np.concatenate([c.cols * n_variables + c.rows for c in self._chains])
        self.keys, self._inverse = np.unique(keys, return_inverse=True)

    def _base_motion(self, task: ChainTranscription) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(M, 6) base acceleration, (M, 6) base twist, (M, 9) column-major base rotation at the effort points."""
        scenario = self.scenarios[task.scenario]
        M = task.n_effort_points
        a0 = np.broadcast_to(scenario.base_acceleration, (M, 6))
        V = np.zeros((M, 6)) if scenario.base_velocity is None else np.broadcast_to(scenario.base_velocity, (M, 6))
        Rb = np.broadcast_to(np.eye(3), (M, 3, 3)) if scenario.base_rotation is None else scenario.base_rotation
        return a0, V, np.swapaxes(Rb, -1, -2).reshape(M, 9)

    def hessian_values(self, x: np.ndarray, torque_rows: Sequence[np.ndarray],
                       forces: Sequence[np.ndarray | None]) -> np.ndarray:
        """Values at :attr:`keys` of the upper triangle of ``sum_k r_k d2 r_k/dx2``.

        Args:
            x: The point.
            torque_rows: Per chain, (M, n) its residual rows ``r_ji = sqrt(w w_j) tau_ji`` at x [N m s^0.5].
            forces: Per chain, (M, 3) its world foot force at the effort points [N], or None (no contact).
        """
        values = []
        for task, curvature, rows, force in zip(self.tasks, self._chains, torque_rows, forces):
            M = task.n_effort_points
            lam = np.sqrt(task.weight * task.effort_rule.weights)[:, None] * rows  # w w_j tau_ji
            force = np.zeros((M, 3)) if force is None else force
            values.append(curvature.values(x, force, *self._base_motion(task), np.ascontiguousarray(lam)))
        return np.bincount(self._inverse, weights=np.concatenate(values), minlength=self.keys.size)
