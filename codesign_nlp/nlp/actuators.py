"""The actuators inside the NLP: armature, the objective's joint factor, peak-torque rows.

With ``[[actuators]]`` (:mod:`codesign_nlp.model.actuators`) the joint torque
of chain joint i at an effort point q is ``tau_i = ID_i + N_i^2 J_m,i ddq_i``
(the reflected rotor inertia, MuJoCo's armature), and a torque row of the
least-squares objective is (``objective.kind``, registry
:data:`OBJECTIVE_FACTORS`)::

    r_qi = sqrt(w w_q) f_i(N_i) tau_qi,
    effort: f = 1                       1/2 r^T r = 1/2 w sum_q w_q |tau_q|^2
    joule:  f = sqrt(2 R_i) / (k_t,i N_i)   1/2 r^T r = w sum_q w_q sum_i R_i i_qi^2   [J]
    positive_work, electrical: f = 1, times row_weight = sqrt(rho_tau)
                            (objective.torque_regularization; the energy itself
                            is in slack form, :mod:`codesign_nlp.nlp.energy`)

so the Gauss-Newton Hessian ``J_r^T J_r`` still applies. With ``g_qi =
sqrt(w w_q) f_i`` and ``A_i = N_i^2 J_m,i`` the derivatives of a row are (from
those of ``ID``: frame design ``S``, control points ``D``, stance forces
``F``; ``B2`` the second-derivative B-spline basis, eq. 3.2.12)::

    dr_qi/d eta   = g_qi dID_qi/d eta
    dr_qi/dc_m,k  = g_qi (dID_qi/dc_m,k + delta_ik A_i B2_qm)
    dr_qi/df      = g_qi dID_qi/df
    dr_qi/dN_i    = sqrt(w w_q) (f_i'(N_i) tau_qi + f_i 2 N_i J_m,i ddq_qi)

(a gear variable shared by several joints sums their columns). The
limit rows are constraints: first the peak-torque rows ``tau_qi / N_i`` (the
motor torque, bounded by the catalogue's ``peak_torque``; the same transform
with ``f = 1/N`` and unit scale), then the motor-speed rows ``N_i dq_qi``
(bounded by the catalogue's ``no_load_speed``: the voltage limit at zero
torque, the torque-speed line below it is not imposed), with
``d/dc_m,i = N_i B1_qm`` and ``d/dN_i = dq_qi``.
"""

from __future__ import annotations

import types
from dataclasses import dataclass
from typing import Callable, Mapping, Sequence

import numpy as np

from codesign_nlp.model.actuators import ActuatorSet, energy_figures
from codesign_nlp.nlp.base import ChainTranscription
from codesign_nlp.nlp.callbacks import FixedPattern

__all__ = [
    "ActuatorRows",
    "JointRows",
    "OBJECTIVE_FACTORS",
]


def _effort_factor(actuators: ActuatorSet, joints: np.ndarray, ratios: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``f = 1``, ``f' = 0``."""
    return np.ones(joints.size), np.zeros(joints.size)


def _joule_factor(actuators: ActuatorSet, joints: np.ndarray, ratios: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``f = sqrt(2 R) / (k_t N)``, ``f' = -f / N``."""
    f = np.sqrt(2.0 * actuators.resistance[joints]) / (actuators.torque_constant[joints] * ratios)
    return f, -f / ratios


OBJECTIVE_FACTORS: Mapping[str, Callable] = types.MappingProxyType({
    "effort": _effort_factor,
    "electrical": _effort_factor,
    "joule": _joule_factor,
    "positive_work": _effort_factor,
})
"""``objective.kind`` -> ``(actuators, joints, N) -> (f, df/dN)`` of the torque rows."""


@dataclass(frozen=True)
class JointRows:
    """Rows ``g tau`` of one chain and their derivative blocks (see the module docstring).

    Attributes:
        rows: (M, n) the rows.
        eta: (M, n, 6 nf) derivative w.r.t. the frame twists (before ``E(xi)``).
        motion: (M, n, p1, n) derivative w.r.t. the control points of the window.
        force: (S, n, 3) derivative w.r.t. the stance forces, or None.
        gear: (M, n, n_gear) derivative w.r.t. the gear-ratio variables.
    """

    rows: np.ndarray
    eta: np.ndarray
    motion: np.ndarray
    force: np.ndarray | None
    gear: np.ndarray


class ActuatorRows:
    """The actuator terms of every chain of an NLP.

    Args:
        actuators: The :class:`~codesign_nlp.model.actuators.ActuatorSet`.
        kind: ``objective.kind`` (a key of :data:`OBJECTIVE_FACTORS`).
        tasks: The NLP's chains.
        windows: Per chain, the B-spline window ``(start, p1)`` at its effort points.
        n_design: Size of the whole design block (frame and gear variables).
        n_variables: Size of x.
        peak_torque: Build the peak-torque rows.
        motor_speed: Build the motor-speed rows.
        regeneration: ``objective.regeneration_efficiency`` (reported energy).
        row_weight: Multiplier of every objective row's factor ``f``
            (``sqrt(objective.torque_regularization)`` for the energy objectives, else 1).
    """

    def __init__(self, actuators: ActuatorSet, kind: str, tasks: Sequence[ChainTranscription],
                 windows: Sequence[tuple[np.ndarray, int]], n_design: int, n_variables: int, peak_torque: bool,
                 motor_speed: bool = False, regeneration: float = 0.0, row_weight: float = 1.0):
        self.set = actuators
        self.kind = kind
        self.row_weight = float(row_weight)
        self.regeneration = float(regeneration)
        self.tasks = list(tasks)
        self.n_gear = actuators.n_variables
        self.has_peak_rows = bool(peak_torque and actuators.has_motor.any())
        self.has_speed_rows = bool(motor_speed and actuators.has_motor.any())
        self.has_limit_rows = self.has_peak_rows or self.has_speed_rows
        self.limit_pattern = None
        self.limit_lower = np.zeros(0)
        self.limit_upper = np.zeros(0)
        self.limit_names: list[str] = []
        if self.has_limit_rows:
            self._build_limit_pattern(windows, n_design, n_variables)

    def _build_limit_pattern(self, windows, n_design: int, n_variables: int) -> None:
        """Peak rows (chain, effort point, joint) with the torque residual's columns (design, motion window,
        forces), then speed rows with the gear columns and their joint's control points."""
        n_block = sum(t.n_effort_points * t.n_joints for t in self.tasks)
        n_rows = n_block * (int(self.has_peak_rows) + int(self.has_speed_rows))
        pattern = FixedPattern(n_rows, n_variables)
        lower, upper = [], []
        gear_cols = np.arange(n_design - self.n_gear, n_design)
        for kind, limit in (("peak_torque", self.set.peak_torque), ("motor_speed", self.set.no_load_speed)):
            if not (self.has_peak_rows if kind == "peak_torque" else self.has_speed_rows):
                continue
            row0 = len(self.limit_names)
            for task, (start, p1) in zip(self.tasks, windows):
                M, n = task.n_effort_points, task.n_joints
                rows = row0 + np.arange(M * n).reshape(M, n)
                m_idx = start[:, None] + np.arange(p1)[None, :]
                motion_cols = task.offset + m_idx[:, :, None] * n + np.arange(n)[None, None, :]  # (M, p1, n)
                if kind == "peak_torque":
                    pattern.add(rows[:, :, None], np.arange(n_design)[None, None, :])
                    pattern.add(rows[:, :, None, None], motion_cols[:, None, :, :])
                    if task.has_contact:
                        force_cols = task.force_offset + np.arange(task.n_forces).reshape(-1, 3)
                        pattern.add(rows[task.stance_samples][:, :, None], force_cols[:, None, :])
                else:
                    pattern.add(rows[:, :, None], gear_cols[None, None, :])
                    pattern.add(rows[:, :, None], motion_cols.transpose(0, 2, 1))  # (M, n, p1)
                bound = limit[list(task.joint_indices)]
                lower.append(np.tile(-bound, M))
                upper.append(np.tile(bound, M))
                self.limit_names += [f"{kind}[{task.label}][{q}].{joint}" for q in range(M) for joint in task.chain]
                row0 += M * n
        pattern.finish()
        self.limit_pattern = pattern
        self.limit_lower = np.concatenate(lower)
        self.limit_upper = np.concatenate(upper)

    @property
    def n_limit_rows(self) -> int:
        """Peak-torque and motor-speed rows (0 without them)."""
        return self.limit_lower.size

    def motor_speeds(self, x: np.ndarray, task: ChainTranscription, dq: np.ndarray) -> np.ndarray:
        """(M, n) motor speeds ``N dq`` [rad/s]."""
        return self.chain_ratios(x, task) * dq

    def speed_rows(self, x: np.ndarray, task: ChainTranscription, dq: np.ndarray,
                   basis1: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Motor-speed rows ``N dq`` (M, n), their control-point block (M, n, p1) ``N_i B1`` and gear block
        (M, n, n_gear) ``dq`` at the joint's variable."""
        joints = np.asarray(task.joint_indices)
        ratio = self.chain_ratios(x, task)
        gear = np.zeros(dq.shape + (self.n_gear,))
        variable = self.set.variable[joints]
        for i in np.flatnonzero(variable >= 0):
            gear[:, i, variable[i]] = dq[:, i]
        return ratio * dq, ratio[None, :, None] * basis1[:, None, :], gear

    # ------------------------------------------------------------ values
    def chain_ratios(self, x: np.ndarray, task: ChainTranscription) -> np.ndarray:
        """(n,) gear ratios of a chain's joints at x [-]."""
        return self.set.ratios(x)[list(task.joint_indices)]

    def joint_torques(self, x: np.ndarray, task: ChainTranscription, tau_id: np.ndarray,
                      ddq: np.ndarray) -> np.ndarray:
        """(M, n) ``tau = ID + N^2 J_m ddq`` [N m]."""
        joints = np.asarray(task.joint_indices)
        return tau_id + self.chain_ratios(x, task) ** 2 * self.set.rotor_inertia[joints] * ddq

    def factor(self, joints: np.ndarray, ratios: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(f, df/dN)`` of :data:`OBJECTIVE_FACTORS` for ``objective.kind``, times :attr:`row_weight`."""
        f, df = OBJECTIVE_FACTORS[self.kind](self.set, joints, ratios)
        return self.row_weight * f, self.row_weight * df

    def objective_rows(self, x: np.ndarray, task: ChainTranscription, tau: np.ndarray) -> np.ndarray:
        """(M, n) ``f_i(N_i) tau`` of joint torques ``tau`` (armature included), unscaled."""
        joints = np.asarray(task.joint_indices)
        f, _ = self.factor(joints, self.chain_ratios(x, task))
        return f * tau

    def motor_torques(self, x: np.ndarray, task: ChainTranscription, tau: np.ndarray) -> np.ndarray:
        """(M, n) motor torques ``tau / N`` [N m] of joint torques ``tau``."""
        return tau / self.chain_ratios(x, task)

    # -------------------------------------------------------- derivatives
    def rows(self, x: np.ndarray, task: ChainTranscription, tau_id: np.ndarray, ddq: np.ndarray,
             scale: np.ndarray, eta: np.ndarray, motion: np.ndarray, force: np.ndarray | None,
             basis2: np.ndarray, peak: bool) -> JointRows:
        """The objective rows (``peak`` False) or the peak-torque rows (True) of one chain and their blocks.

        Args:
            x: The point.
            task: The chain.
            tau_id: (M, n) inverse-dynamics torques (tip wrench included) [N m].
            ddq: (M, n) joint accelerations [rad/s^2].
            scale: (M, 1, 1) ``sqrt(w w_q)`` (ignored for the peak rows).
            eta, motion, force: Unscaled derivative blocks of ``tau_id``
                (frame twists, control-point window, stance forces).
            basis2: (M, p1) second-derivative basis on the window.
            peak: Which rows.
        """
        joints = np.asarray(task.joint_indices)
        ratio = self.chain_ratios(x, task)
        if peak:
            f, df = 1.0 / ratio, -1.0 / ratio**2
            s = np.ones(tau_id.shape[0])
        else:
            f, df = self.factor(joints, ratio)
            s = scale[:, 0, 0]
        return self._scaled_rows(x, task, tau_id, ddq, s, f, df, eta, motion, force, basis2)

    def torque_rows(self, x: np.ndarray, task: ChainTranscription, tau_id: np.ndarray, ddq: np.ndarray,
                    eta: np.ndarray, motion: np.ndarray, force: np.ndarray | None,
                    basis2: np.ndarray) -> JointRows:
        """The joint torques ``tau = ID + N^2 J_m ddq`` themselves (``f = 1``, unscaled) and their blocks
        (the energy objectives, :mod:`codesign_nlp.nlp.energy`, and the strength rows,
        :mod:`codesign_nlp.nlp.strength`); arguments as :meth:`rows`."""
        n = tau_id.shape[1]
        return self._scaled_rows(x, task, tau_id, ddq, np.ones(tau_id.shape[0]), np.ones(n), np.zeros(n),
                                 eta, motion, force, basis2)

    def _scaled_rows(self, x: np.ndarray, task: ChainTranscription, tau_id: np.ndarray, ddq: np.ndarray,
                     s: np.ndarray, f: np.ndarray, df: np.ndarray, eta: np.ndarray, motion: np.ndarray,
                     force: np.ndarray | None, basis2: np.ndarray) -> JointRows:
        """Rows ``s_q f_i(N_i) tau_qi`` and their blocks (module docstring; ``s`` (M,), ``f``, ``df`` (n,))."""
        joints = np.asarray(task.joint_indices)
        ratio = self.chain_ratios(x, task)
        inertia = self.set.rotor_inertia[joints]
        armature = ratio**2 * inertia
        tau = tau_id + armature * ddq
        g = s[:, None] * f  # (M, n)
        d_motion = g[:, :, None, None] * motion
        for i in range(task.n_joints):
            d_motion[:, i, :, i] += (g[:, i] * armature[i])[:, None] * basis2
        gear = np.zeros(tau.shape + (self.n_gear,))
        variable = self.set.variable[joints]
        for i in np.flatnonzero(variable >= 0):
            gear[:, i, variable[i]] = s * (df[i] * tau[:, i] + f[i] * 2.0 * ratio[i] * inertia[i] * ddq[:, i])
        return JointRows(
            g * tau, g[:, :, None] * eta, d_motion,
            None if force is None else g[task.stance_samples][:, :, None] * force, gear,
        )

    # ------------------------------------------------------------ metrics
    def chain_energies(self, x: np.ndarray, task: ChainTranscription, tau: np.ndarray, dq: np.ndarray,
                       weights: np.ndarray) -> dict[str, float]:
        """Joule losses, positive work and electrical energy of one chain [J] (weights: its quadrature)."""
        joints = np.asarray(task.joint_indices)
        return energy_figures(
            tau, dq, self.chain_ratios(x, task), self.set.resistance[joints], self.set.torque_constant[joints],
            self.set.has_motor[joints], weights, self.regeneration,
        )
