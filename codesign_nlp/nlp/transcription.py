"""Transcription of a co-design problem into a collocation-free B-spline NLP.

Variables ``x = [xi, c_1, ..., c_K]``: the reduced design variables xi
(:mod:`codesign_nlp.model.design_variables`) and, for every task k, the B-spline
control points ``c_k`` of shape ``(n_control, n_joints_k)`` flattened
row-major (control point m, joint i at ``m * n_joints_k + i``).

Objective (thesis eq. 3.1.3 discretised as eq. 3.3.22)::

    effort(x) = sum_k 1/2 dt_k sum_j tau_kj^T tau_kj = 1/2 r(x)^T r(x),
    r = stack_k sqrt(dt_k) tau_k          (sample-major, joint-minor)

The torques and their Jacobian come from the recursive differential dynamics
(:func:`codesign_nlp.dynamics.chain.serial_chain_derivatives`); the total design
derivative is ``dtau/dxi = (S_eta + Y D) E(xi)`` (thesis eq. 3.2.21), with
``D = dPhi/deta`` from the design rule and ``E = deta/dxi`` the
left-trivialised derivative of the design parametrisation. The motion
derivative goes through the B-spline basis matrices (eq. 3.2.12); each sample
depends on ``degree + 1`` control points only, and the Jacobian is assembled
with that fixed sparsity.

Constraints (CasADi symbolic): end-effector tracking bands
``|p_a(t_j) - p_ref,a(t_j)| <= tolerance`` on the tracked axes, optional
joint limits at the samples; design bounds are variable bounds.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import casadi as ca
import numpy as np
import scipy.sparse as sp

from codesign_nlp.nlp.callbacks import FixedPattern
from codesign_nlp.model.symbolic_spatial import exp6_casadi, revolute_z_casadi
from codesign_nlp.model.design import Design
from codesign_nlp.dynamics.chain import serial_chain_derivatives
from codesign_nlp.exceptions import InputShapeError
from codesign_nlp.model.kinematics import track_positions

__all__ = [
    "CodesignNLP",
    "VariableLayout",
    "TaskTranscription",
]

_AXES = {"x": 0, "y": 1, "z": 2}


@dataclass(frozen=True)
class TaskTranscription:
    """The sampled data of one task inside the NLP.

    Attributes:
        name: Task name.
        end_effector: Tracked frame.
        chain: Joint names from the base to the end-effector.
        joint_indices: Positions of ``chain`` in ``Design.joint_names``.
        times: (N,) sample times [s].
        dt: Sample step [s] (eq. 3.3.22).
        reference: (N, 3) reference positions [m].
        axes: Tracked position components (0, 1, 2 = x, y, z).
        tolerance: Tracking band half-width [m].
        basis: (3, N, n_control) value, first and second derivative basis.
        offset: Index of this task's first control point in x.
        n_control: Control points per joint.
        weight: Objective weight.
        joint_limits: (n, 2) lower/upper joint limits [rad] or None.
    """

    name: str
    end_effector: str
    chain: tuple[str, ...]
    joint_indices: tuple[int, ...]
    times: np.ndarray
    dt: float
    reference: np.ndarray
    axes: tuple[int, ...]
    tolerance: float
    basis: np.ndarray
    offset: int
    n_control: int
    weight: float
    joint_limits: np.ndarray | None

    @property
    def n_joints(self) -> int:
        """Joints in the chain."""
        return len(self.chain)

    @property
    def n_variables(self) -> int:
        """Control-point entries of this task in x."""
        return self.n_control * self.n_joints


class VariableLayout:
    """Accessors shared by the NLPs (:class:`CodesignNLP`, :class:`codesign_nlp.nlp.legged.LeggedCodesignNLP`).

    ``x = [xi, control points of every task/leg, ...]``; needs the attributes
    ``n_variables``, ``n_design``, ``parametrization`` and ``design0``, and tasks with
    ``offset``, ``n_variables``, ``n_control``, ``n_joints`` and ``basis``.
    """

    def check_shape(self, x: np.ndarray) -> np.ndarray:
        """x as a float vector of the right length, or InputShapeError."""
        x = np.asarray(x, dtype=float).ravel()
        if x.shape != (self.n_variables,):
            raise InputShapeError(f"x has {x.size} entries, the NLP has {self.n_variables} variables")
        if not np.all(np.isfinite(x)):
            raise InputShapeError("x holds NaN or inf")
        return x

    def design_values(self, x: np.ndarray) -> np.ndarray:
        """The reduced design variables xi."""
        return np.asarray(x)[: self.n_design]

    def design(self, x: np.ndarray) -> Design:
        """The design at x."""
        return self.parametrization.design(self.design_values(x))

    def control_points(self, x: np.ndarray, task: TaskTranscription) -> np.ndarray:
        """(n_control, n_joints) control points of a task (or leg)."""
        return np.asarray(x)[task.offset : task.offset + task.n_variables].reshape(task.n_control, task.n_joints)

    def motion(self, x: np.ndarray, task: TaskTranscription) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Sampled (q, dq, ddq) of a task (or leg), each (N, n_joints) [rad, rad/s, rad/s^2] (eq. 3.2.10)."""
        c = self.control_points(x, task)
        return tuple(task.basis[d] @ c for d in range(3))

    def _symbolic_design(self, xi):
        """Frame placements T_k(xi) = exp(eta_k) T_k0, eta = B (xi - xi0), symbolic."""
        B = np.asarray(self.parametrization.B)
        xi0 = np.asarray(self.parametrization.initial)
        eta = ca.mtimes(ca.DM(B), xi - ca.DM(xi0))
        frames = {}
        for k, name in enumerate(self.design0.names):
            T0 = ca.DM(self.design0.placement(name))
            block = B[6 * k : 6 * k + 6]
            if not np.any(block):
                frames[name] = T0
            elif not np.any(block[3:]):
                shift = ca.vertcat(ca.horzcat(ca.DM.eye(3), eta[6 * k : 6 * k + 3]), ca.DM([[0, 0, 0, 1]]))
                frames[name] = shift @ T0
            else:
                frames[name] = exp6_casadi(eta[6 * k : 6 * k + 6]) @ T0
        return frames


class CodesignNLP(VariableLayout):
    """A co-design problem transcribed to an NLP (no solver options here).

    Args:
        problem: A loaded :class:`codesign_nlp.problem.load.Problem`.

    The numerical pieces (``residual_and_jacobian``, ``constraints``,
    ``constraint_jacobian``) are shared by every solver: Ipopt through CasADi
    and the projected-gradient baseline.
    """

    def __init__(self, problem):
        self.problem = problem
        self.design0: Design = problem.build_design()
        self.rule = problem.build_design_rule()
        self.parametrization = problem.build_parametrization(self.design0)
        self.gravity = np.asarray(problem.gravity, dtype=float)
        self.n_design = len(self.parametrization.names)
        # Gravity enters as a base acceleration (docs/conventions.md).
        self.base_acceleration = np.concatenate([-self.gravity, np.zeros(3)])
        self.tasks: list[TaskTranscription] = []
        offset = self.n_design
        joint_names = self.design0.joint_names
        limits = getattr(problem.constraints, "joint_limits", None) or {}
        for spec in problem.tasks:
            chain = self.design0.chain(spec.end_effector)
            spline = spec.build_spline()
            times = spec.sample_times()
            basis = np.stack([spline.basis(times, derivative=d) for d in range(3)])
            jl = None
            if limits:
                jl = np.array([limits.get(n, (-np.inf, np.inf)) for n in chain], dtype=float)
            task = TaskTranscription(
                name=spec.name,
                end_effector=spec.end_effector,
                chain=chain,
                joint_indices=tuple(joint_names.index(n) for n in chain),
                times=times,
                dt=float(spec.sample_step),
                reference=np.asarray(spec.reference_positions(), dtype=float),
                axes=tuple(_AXES[a] for a in spec.tracking.axes),
                tolerance=float(spec.tracking.tolerance),
                basis=basis,
                offset=offset,
                n_control=spline.n_control,
                weight=float(problem.objective.weight),
                joint_limits=jl,
            )
            self.tasks.append(task)
            offset += task.n_variables
        self.n_variables = offset
        self._frame_index = {name: i for i, name in enumerate(self.design0.names)}
        self._build_sparsity()
        self._build_constraints()
        self._cache_x: np.ndarray | None = None
        self._cache: tuple[np.ndarray, sp.csc_matrix] | None = None
        self.jacobian_evaluations = 0

    # ------------------------------------------------------------ unpacking
    def initial_guess(self) -> np.ndarray:
        """x0: initial design and, per task, IK at the samples + B-spline fit.

        Raises:
            UnreachableTaskError: a reference sample the initial design
                cannot reach (names the task and the sample).
        """
        x0 = np.zeros(self.n_variables)
        x0[: self.n_design] = self.parametrization.initial
        design = self.design0
        model = design.to_model(self.rule.joint_inertias(design))
        for spec, task in zip(self.problem.tasks, self.tasks):
            seed = np.zeros(model.nq)
            initial_q = np.asarray(spec.motion.initial_q, dtype=float)
            if initial_q.size:
                seed[list(task.joint_indices)[: initial_q.size]] = initial_q
            q = track_positions(
                model, task.end_effector, task.reference, seed, axes=task.axes,
                task_name=task.name, times=task.times,
            )[:, list(task.joint_indices)]
            control, *_ = np.linalg.lstsq(task.basis[0], q, rcond=None)  # eq. 3.2.14
            x0[task.offset : task.offset + task.n_variables] = control.ravel()
        return x0

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Variable bounds: design bounds, control points free."""
        lower = np.full(self.n_variables, -np.inf)
        upper = np.full(self.n_variables, np.inf)
        lower[: self.n_design] = self.parametrization.lower
        upper[: self.n_design] = self.parametrization.upper
        return lower, upper

    # ------------------------------------------------------------- dynamics
    def _build_sparsity(self) -> None:
        """Fixed (row, col) pattern of dr/dx and its CSC ordering."""
        self._task_rows = []
        blocks = []
        row0 = 0
        for task in self.tasks:
            N, n = len(task.times), task.n_joints
            support = np.abs(task.basis).sum(axis=0) > 0  # (N, n_control)
            p1 = int(support.sum(axis=1).max())
            start = np.array([np.flatnonzero(s)[0] for s in support])
            start = np.minimum(start, task.n_control - p1)
            task_rows = row0 + np.arange(N * n).reshape(N, n)
            # motion columns: sample j, torque a, control m = start_j + s, joint i
            m_idx = start[:, None] + np.arange(p1)[None, :]  # (N, p1)
            col = task.offset + m_idx[:, :, None] * n + np.arange(n)[None, None, :]  # (N, p1, n)
            self._task_rows.append((row0, start, p1))
            blocks.append((task_rows[:, :, None], np.arange(self.n_design)[None, None, :]))  # design: dense
            blocks.append((task_rows[:, :, None, None], col[:, None, :, :]))
            row0 += N * n
        self.n_residuals = row0
        # values come in the fill order (per task: design (N, n, nd), motion (N, n, p1, n))
        pattern = FixedPattern(row0, self.n_variables)
        for rows, cols in blocks:
            pattern.add(rows, cols)
        pattern.finish()
        self._residual_pattern = pattern
        self.residual_sparsity = pattern.sparsity

    def residual_and_jacobian(self, x: np.ndarray) -> tuple[np.ndarray, sp.csc_matrix]:
        """r(x) = stack_k sqrt(w dt_k) tau_k and its sparse Jacobian dr/dx.

        Returns:
            ``(r, J)`` with r of shape (n_residuals,) [N m s^0.5] and J a
            ``scipy.sparse.csc_matrix`` of shape (n_residuals, n_variables).
        """
        x = self.check_shape(x)
        if self._cache_x is not None and np.array_equal(x, self._cache_x):
            return self._cache
        self.jacobian_evaluations += 1
        xi = self.design_values(x)
        design = self.parametrization.design(xi)
        phi_all = self.rule.link_inertias(design)  # (n_joints, 10)
        dphi_all = self.rule.link_inertias_derivative(design)  # (n_joints, 10, 6 nf)
        eta_jac = self.parametrization.eta_jacobian(xi)  # (6 nf, n_design)
        nf6 = eta_jac.shape[0]
        residuals, values = [], []
        for task, (row0, start, p1) in zip(self.tasks, self._task_rows):
            idx = list(task.joint_indices)
            n = task.n_joints
            q, dq, ddq = self.motion(x, task)
            out = serial_chain_derivatives(
                design.screws(task.chain), phi_all[idx], q, dq, ddq, self.base_acceleration,
            )
            scale = np.sqrt(task.weight * task.dt)
            residuals.append(scale * out.tau.ravel())
            jac = out.jacobian  # (N, n, 9n)
            N = jac.shape[0]
            # design: (S_eta scattered to frames + Y D) E   (eq. 3.2.21)
            s_eta = np.zeros((N, n, nf6))
            for a, name in enumerate(task.chain):
                f = self._frame_index[name]
                s_eta[:, :, 6 * f : 6 * f + 6] = jac[:, :, 6 * a : 6 * a + 6]
            s_eta += out.regressor @ dphi_all[idx].reshape(10 * n, nf6)
            d_design = (s_eta @ eta_jac) * scale  # (N, n, n_design)
            # motion: sum_d S_d[:, :, i] * N_d[j, m]
            m_idx = start[:, None] + np.arange(p1)[None, :]
            rows = np.arange(N)[:, None]
            d_motion = np.zeros((N, n, p1, n))
            for d in range(3):
                S_d = jac[:, :, 6 * n + d * n : 6 * n + (d + 1) * n]  # (N, n, n)
                B_d = task.basis[d][rows, m_idx]  # (N, p1)
                d_motion += S_d[:, :, None, :] * B_d[:, None, :, None]
            d_motion *= scale
            values += [d_design.ravel(), d_motion.ravel()]
        J = self._residual_pattern.matrix(values)
        r = np.concatenate(residuals)
        self._cache_x = x.copy()
        self._cache = (r, J)
        return r, J

    def effort(self, x: np.ndarray) -> float:
        """Effort 1/2 sum_k dt_k sum_j |tau_kj|^2 [N^2 m^2 s] (eq. 3.3.22)."""
        r, _ = self.residual_and_jacobian(x)
        return 0.5 * float(r @ r)

    def torques(self, x: np.ndarray, task: TaskTranscription) -> np.ndarray:
        """(N, n_joints) joint torques of a task [N m]."""
        design = self.design(x)
        phi = self.rule.link_inertias(design)[list(task.joint_indices)]
        q, dq, ddq = self.motion(x, task)
        return serial_chain_derivatives(design.screws(task.chain), phi, q, dq, ddq, self.base_acceleration).tau

    # ----------------------------------------------------------- kinematics
    def _end_effector_position(self, frames, task: TaskTranscription, q):
        """p_ee = (prod_i T_i Rz(q_i) T_i^-1) p_ee0 for one sample (eq. A.3.11)."""
        T = ca.DM.eye(4)
        for a, name in enumerate(task.chain):
            Ti = frames[name]
            Ti_inv = ca.vertcat(
                ca.horzcat(Ti[:3, :3].T, -Ti[:3, :3].T @ Ti[:3, 3]), ca.DM([[0, 0, 0, 1]])
            )
            T = T @ Ti @ revolute_z_casadi(q[a]) @ Ti_inv
        p = frames[task.end_effector][:, 3]
        return (T @ p)[:3]

    def _build_constraints(self) -> None:
        x = ca.SX.sym("x", self.n_variables)
        frames = self._symbolic_design(x[: self.n_design])
        g, lbg, ubg, names = [], [], [], []
        for task in self.tasks:
            c = ca.reshape(x[task.offset : task.offset + task.n_variables], task.n_joints, task.n_control).T
            q = ca.mtimes(ca.DM(task.basis[0]), c)  # (N, n)
            for j in range(len(task.times)):
                p = self._end_effector_position(frames, task, q[j, :].T)
                for a in task.axes:
                    g.append(p[a] - task.reference[j, a])
                    lbg.append(-task.tolerance)
                    ubg.append(task.tolerance)
                    names.append(f"{task.name}.tracking[{j}].{'xyz'[a]}")
            if task.joint_limits is not None:
                for i, (lo, hi) in enumerate(task.joint_limits):
                    if np.isfinite(lo) or np.isfinite(hi):
                        for j in range(len(task.times)):
                            g.append(q[j, i])
                            lbg.append(lo)
                            ubg.append(hi)
                            names.append(f"{task.name}.joint_limit[{j}].{task.chain[i]}")
        g = ca.vertcat(*g)
        self.constraint_function = ca.Function("constraints", [x], [g])
        self.constraint_jacobian_function = ca.Function("constraints_jac", [x], [ca.jacobian(g, x)])
        lam = ca.SX.sym("lam", g.shape[0])
        self.constraint_hessian_function = ca.Function(
            "constraints_hess", [x, lam], [ca.triu(ca.hessian(ca.dot(lam, g), x)[0])]
        )
        self.constraint_lower = np.array(lbg)
        self.constraint_upper = np.array(ubg)
        self.constraint_names = names

    def constraints(self, x: np.ndarray) -> np.ndarray:
        """g(x): tracking errors on tracked axes [m], then joint angles [rad]."""
        return self.constraint_function(self.check_shape(x)).full().ravel()

    def constraint_jacobian(self, x: np.ndarray) -> sp.csc_matrix:
        """Sparse dg/dx."""
        J = self.constraint_jacobian_function(self.check_shape(x))
        return _dm_to_csc(J)

    def constraint_violation(self, x: np.ndarray) -> float:
        """Largest violation of the constraint bounds and variable bounds."""
        g = self.constraints(x)
        lower, upper = self.bounds()
        v = [np.max(np.maximum(self.constraint_lower - g, g - self.constraint_upper), initial=0.0)]
        v.append(np.max(np.maximum(lower - x, x - upper), initial=0.0))
        return float(max(v))

    def tracking_errors(self, x: np.ndarray, task: TaskTranscription) -> np.ndarray:
        """(N, 3) end-effector position errors p(t_j) - p_ref(t_j) [m] (all axes)."""
        design = self.design(x)
        model = design.to_model()
        import pinocchio as pin

        data = model.createData()
        fid = model.getFrameId(task.end_effector)
        q, _, _ = self.motion(x, task)
        full = np.zeros(model.nq)
        out = np.empty((len(task.times), 3))
        for j in range(len(task.times)):
            full[list(task.joint_indices)] = q[j]
            pin.framesForwardKinematics(model, data, full)
            out[j] = data.oMf[fid].translation - task.reference[j]
        return out

    def tracking_rms(self, x: np.ndarray, tasks: Sequence[TaskTranscription] | None = None) -> float:
        """RMS of the end-effector position error over all samples [m] (Table 4.1)."""
        errors = np.concatenate([self.tracking_errors(x, t) for t in (tasks or self.tasks)])
        return float(np.sqrt(np.mean(np.sum(errors**2, axis=1))))


def _dm_to_csc(M: ca.DM) -> sp.csc_matrix:
    """CasADi sparse DM -> scipy CSC (same pattern)."""
    sparsity = M.sparsity()
    return sp.csc_matrix(
        (np.asarray(M.nonzeros()), np.asarray(sparsity.row()), np.asarray(sparsity.colind())),
        shape=M.shape,
    )
