"""Co-design NLP of a legged robot on a prescribed gait (thesis section 4.2).

The trunk motion and the world foot paths are prescribed by the quasi-static
gait (:mod:`codesign_nlp.problem.gait`); each leg is a serial chain on the moving
trunk, whose frame is the design's base (reference) frame.

Variables ``x = [xi, c_FR, c_FL, c_RR, c_RL, f_FR, f_FL, f_RR, f_RL]``:

* ``xi``: the reduced design variables (:mod:`codesign_nlp.model.design_variables`);
* ``c_leg``: B-spline control points of the leg's joints over the whole gait,
  shape ``(n_control, n_joints)`` flattened row-major (control point m, joint
  i at ``m * n_joints + i``);
* ``f_leg``: the ground reaction force on the foot [N], world frame, at every
  sample where the leg is in stance (lift-off and touchdown instants
  included), stacked sample-major, ``(f_x, f_y, f_z)``-minor. Swing samples
  have no force variable (the force is zero).

Dynamics of leg l at sample t_j (docs/conventions.md): base velocity = trunk
body twist ``V_b``, base acceleration ``a_0 = dV_b - (R_b^T g, 0)``, and the
tip wrench on the last link, in link frame {n}::

    f_n = R_n(q)^T R_b^T f,     F_tip = (f_n, p_ee x f_n)           (1)

with ``R_n(q)`` the rotation of link frame {n} in the trunk frame and
``p_ee`` the foot's position in {n} (= its position in the trunk frame at the
zero configuration, a design quantity). Then ``tau = ID - J_n^T F_tip =
ID - J_foot^T R_b^T f`` (``J_foot`` the trunk-frame position Jacobian of the
foot).

Objective (thesis eq. 4.2.1, discretised as eq. 3.3.22)::

    effort = 1/2 w dt sum_legs sum_j tau_lj^T tau_lj = 1/2 r^T r,
    r = stack_l sqrt(w dt) tau_l   (leg-major, then sample, then joint)

Constraints:

* foot tracking: ``|p_foot,a(t_j) - p_ref,a(t_j)| <= tolerance`` on every
  axis, both in the trunk frame, ``p_ref = R_b^T (p_w - p_b)``; the foot
  kinematics through the design frames are one CasADi SX function of
  ``(xi, q)`` per leg, mapped over the samples in an MX graph;
* friction pyramid (CasADi, linear, thesis eqs. 3.2.18, 4.2.1):
  ``mu f_z - f_x >= 0``, ``mu f_z + f_x >= 0``, same for y; ``f_z >= 0`` is
  a variable bound;
* the trunk's Newton-Euler equation (appendix A.3.2, eq. A.3.16), 6 rows per
  sample, in the trunk frame::

      h = G_b a_0 - ad(V_b)^T G_b V_b + sum_legs F_0,l = 0              (2)

  where ``F_0,l`` is the wrench the trunk exerts on leg l's first link (the
  base wrench of :func:`codesign_nlp.dynamics.chain.serial_chain_derivatives`), so
  that the leg exerts ``-F_0,l`` on the trunk, and ``G_b a_0`` contains the
  trunk's gravity wrench ``-G_b (R_b^T g, 0)``. ``G_b`` is the design rule's
  base inertia (trunk + the motors on it). ``h`` equals the free-flyer rows
  of ``pin.rnea`` of the whole robot with the foot forces as ``fext``. Its
  derivative (eq. A.3.17, completed with the design rule and the foot
  forces) comes from the recursive differential dynamics; it is an external
  CasADi function (a ``casadi.Callback``) with an analytic sparse Jacobian.

Derivatives of (1) (proved by finite differences in tests/test_legged.py):
with ``S_n`` the body Jacobian of {n} (``tip_jacobian = -S_n^T``) and
``dw`` the body rotation increment of {n}: ``d f_n = [f_n] dw`` and
``d m = p_ee x d f_n + d p_ee x f_n = [p_ee][f_n] dw - [f_n] d p_ee``, where
``dw = S_n[3:] dq`` for the motion and, for the design twist ``eta_i`` of
joint i, ``dw`` is the angular part of ``(Ad(T_0n^-1 T_0,i-1) - Ad(T_0n^-1
T_0,i)) eta_i`` (thesis eq. A.3.15); the foot moves as ``d p_ee = v + w x
p_ee``. The total derivatives are ``jacobian + tip_jacobian dF_tip`` and
``base_wrench_jacobian + base_wrench_tip_jacobian dF_tip``.

Solver interface (as :class:`codesign_nlp.nlp.transcription.CodesignNLP`):
``constraint_function`` is an MX function ``x -> g`` (the kinematic rows and
the trunk-equation Callback, :class:`codesign_nlp.nlp.callbacks.SparseFunction`);
``constraint_hessian_function(x, lam)`` is the upper triangle of the
constraint part of Ipopt's ``hess_lag`` (the solver adds ``lam_f J_r^T
J_r``), chosen by ``constraint_curvature``:

* ``"none"`` (default): no constraint curvature, i.e. a pure Gauss-Newton
  Hessian, positive semi-definite, so Ipopt needs no inertia correction;
* ``"kinematic"``: the exact Hessian of the foot-tracking rows, assembled from
  per-sample SX Hessians with a fixed sparsity (the trunk equation's
  curvature neglected);
* ``"full"``: that plus the trunk equation's Hessian by structured forward
  differences of its analytic Jacobian (one dynamics evaluation per design
  variable and per (leg, joint, control point mod p1) colour,
  :meth:`LeggedCodesignNLP.trunk_hessian_values`).

Measured on laikago_quasistatic_legs.toml (+-30% bounds; a loaded 2-core
machine, OPENBLAS_NUM_THREADS=1): ``"none"`` Solve_Succeeded in 36
iterations / 18 s (3.7 s once the machine was quiet), effort 1803.45 -> 956.37; ``"kinematic-convex"`` (the
per-sample kinematic Hessians' positive part) the same optimum in 131
iterations / 95 s; ``"kinematic"`` (the former behaviour) 279 iterations
(old bounds) with an inertia correction at every iteration (lg(rg) ~ 0.5)
and a worse local optimum (980.35 against 966.92 with pure Gauss-Newton on
the same old bounds); ``"full"`` (52 dynamics evaluations per Hessian) the
same optimum in 38 iterations / 142 s. So the trunk curvature is not what
slowed the solve: the
kinematic curvature ``lam^T d2p/dx2`` alone is indefinite, and Ipopt's
regularisation (probably) then damps the weakly-curved force directions; dropping it
(Ipopt's filter line search keeps global convergence, only the local rate
can suffer) was the change that helped. On laikago_quasistatic_free.toml
(48 frame twists, most ending on a bound) only ``"full"`` converged
(Solve_Succeeded, 255 iterations / 1128 s loaded); ``"none"`` stops at 500
iterations (see that file). A separate
``design_damping`` (default 0) adds a constant to the design block's
diagonal of the Hessian approximation (steps in the weakly-curved design
directions, e.g. a joint frame sliding along its own axis, are damped; the
solution is unchanged).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Sequence

import casadi as ca
import numpy as np
import scipy.sparse as sp
from scipy.optimize import minimize

from codesign_nlp.nlp.callbacks import FixedPattern, SparseFunction
from codesign_nlp.model.symbolic_spatial import revolute_z_casadi
from codesign_nlp.model.design import Design
from codesign_nlp.dynamics.chain import chain_frames, serial_chain_derivatives, spatial_inertia_matrix
from codesign_nlp.exceptions import ProblemFileError
from codesign_nlp.model.kinematics import track_positions
from codesign_nlp.model.spatial import Ad, ad, hat3
from codesign_nlp.nlp.transcription import VariableLayout

__all__ = [
    "LegTranscription",
    "LeggedCodesignNLP",
]

_PARAMETER_BASIS = spatial_inertia_matrix(np.eye(10))  # (10, 6, 6): G(phi) = sum_k phi_k G(e_k)


@dataclass(frozen=True)
class LegTranscription:
    """The sampled data of one leg inside the legged NLP (a "task" for the results).

    Attributes:
        name: Leg name (``"FR"``, ``"FL"``, ``"RR"``, ``"RL"``).
        end_effector: Foot frame.
        chain: Joint names from the trunk to the foot.
        joint_indices: Positions of ``chain`` in ``Design.joint_names``.
        times: (N,) sample times [s].
        dt: Sample step [s] (eq. 3.3.22).
        reference: (N, 3) prescribed foot positions in the trunk frame [m].
        world_reference: (N, 3) prescribed foot positions in the world [m].
        axes: Tracked components (0, 1, 2).
        tolerance: Tracking band half-width [m].
        basis: (3, N, n_control) value, first and second derivative basis.
        offset: Index of the leg's first control point in x.
        n_control: Control points per joint.
        weight: Objective weight.
        stance: (N,) True where the foot is on the ground.
        force_offset: Index of the leg's first force variable in x.
        stance_samples: (S,) sample indices with a force variable.
        joint_limits: Always None (no joint limits in the gait problems).
    """

    name: str
    end_effector: str
    chain: tuple[str, ...]
    joint_indices: tuple[int, ...]
    times: np.ndarray
    dt: float
    reference: np.ndarray
    world_reference: np.ndarray
    axes: tuple[int, ...]
    tolerance: float
    basis: np.ndarray
    offset: int
    n_control: int
    weight: float
    stance: np.ndarray
    force_offset: int
    stance_samples: np.ndarray
    joint_limits: None = None

    @property
    def n_joints(self) -> int:
        """Joints in the leg."""
        return len(self.chain)

    @property
    def n_variables(self) -> int:
        """Control-point entries of this leg in x."""
        return self.n_control * self.n_joints

    @property
    def n_forces(self) -> int:
        """Force entries of this leg in x (3 per stance sample)."""
        return 3 * len(self.stance_samples)


@dataclass(frozen=True)
class _Evaluation:
    """Everything the dynamics give at one x (cached)."""

    residual: np.ndarray
    residual_jacobian: sp.csc_matrix
    base: np.ndarray  # (6 N,)
    base_jacobian: sp.csc_matrix
    torques: tuple[np.ndarray, ...]  # per leg (N, n)


class _ConstraintHessian(ca.Callback):
    """Upper triangle of the Hessian of ``lam^T g`` (x, lam) -> (n, n), fixed sparsity.

    The kinematic rows' Hessian is exact (CasADi); the trunk equation's is a
    structured finite difference of its analytic Jacobian
    (:meth:`LeggedCodesignNLP.trunk_hessian_values`), or neglected when
    ``nlp.trunk_hessian == "none"``.
    """

    def __init__(self, nlp):
        ca.Callback.__init__(self)
        self.nlp = nlp
        self.construct("constraints_hess", {})

    def get_n_in(self):
        return 2

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        n = self.nlp.n_variables if i == 0 else self.nlp.n_kinematic_rows + self.nlp.n_base_rows
        return ca.Sparsity.dense(n, 1)

    def get_sparsity_out(self, i):
        return self.nlp.constraint_hessian_sparsity

    def eval(self, arg):
        values = self.nlp.constraint_hessian_values(np.asarray(arg[0]).ravel(), np.asarray(arg[1]).ravel())
        return [ca.DM(self.nlp.constraint_hessian_sparsity, values)]


class LeggedCodesignNLP(VariableLayout):
    """A legged co-design problem on a prescribed gait, transcribed to an NLP (thesis 4.2).

    Same interface as :class:`codesign_nlp.nlp.transcription.CodesignNLP` (so the
    solvers and result writers work unchanged); ``tasks`` holds one
    :class:`LegTranscription` per leg. Constraint rows, in order: foot
    tracking (leg, sample, axis), friction pyramid (leg, stance sample, face
    ``mu f_z - f_x, mu f_z + f_x, mu f_z - f_y, mu f_z + f_y``), trunk
    equation (sample, 6 wrench components (f, m)).

    Args:
        problem: A loaded :class:`codesign_nlp.problem.load.Problem` with a
            ``[gait]`` table (floating base).
        constraint_curvature: What :attr:`constraint_hessian_function` (the
            constraint part of Ipopt's ``hess_lag``) holds: ``"none"``
            (default; the Hessian is then the pure Gauss-Newton ``lam_f
            J_r^T J_r``, positive semi-definite), ``"kinematic"`` (the exact
            Hessian of the foot-tracking rows) or ``"full"`` (that plus a
            finite-difference Hessian of the trunk equation,
            :meth:`trunk_hessian_values`). See the module docstring for the
            measurements behind the default.

    Raises:
        ProblemFileError: the problem has no gait.
        ValueError: an unknown ``constraint_curvature``.
    """

    CONSTRAINT_CURVATURES = ("none", "kinematic", "kinematic-convex", "full")

    def __init__(self, problem, constraint_curvature: str = "none"):
        if constraint_curvature not in self.CONSTRAINT_CURVATURES:
            raise ValueError(
                f"constraint_curvature must be one of {self.CONSTRAINT_CURVATURES}, not {constraint_curvature!r}"
            )
        self.constraint_curvature = constraint_curvature
        if getattr(problem, "gait", None) is None or not problem.floating_base:
            raise ProblemFileError(f"{problem.path}: a legged NLP needs a floating base and a [gait] table")
        self.problem = problem
        self.design0: Design = problem.build_design()
        self.rule = problem.build_design_rule()
        self.parametrization = problem.build_parametrization(self.design0)
        self.gravity = np.asarray(problem.gravity, dtype=float)
        self.friction_coefficient = float(problem.constraints.friction_coefficient)
        self.n_design = len(self.parametrization.names)
        self.gait = problem.build_gait(self.design0)
        gait = self.gait
        spec = problem.gait
        times = gait.times
        N = len(times)
        self.times = times
        self.dt = float(spec.parameters.sample_step)
        R = gait.trunk_rotation
        self.trunk_velocity = np.asarray(gait.trunk_velocity, dtype=float)
        # a_0 = dV_b - (R_b^T g, 0)  (docs/conventions.md)
        self.base_acceleration = np.asarray(gait.trunk_acceleration, dtype=float).copy()
        self.base_acceleration[:, :3] -= np.einsum("tji,j->ti", R, self.gravity)
        spline = spec.build_spline()
        basis = np.stack([spline.basis(times, derivative=d) for d in range(3)])
        joint_names = self.design0.joint_names
        self.tasks: list[LegTranscription] = []
        offset = self.n_design
        chains = {leg: self.design0.chain(frame) for leg, frame in spec.feet.items()}
        for leg, frame in spec.feet.items():
            world = np.asarray(gait.foot_positions[leg], dtype=float)
            trunk_ref = np.einsum("tji,tj->ti", R, world - gait.trunk_position)
            self.tasks.append(
                LegTranscription(
                    name=leg, end_effector=frame, chain=chains[leg],
                    joint_indices=tuple(joint_names.index(n) for n in chains[leg]),
                    times=times, dt=self.dt, reference=trunk_ref, world_reference=world,
                    axes=(0, 1, 2), tolerance=float(spec.tolerance), basis=basis, offset=offset,
                    n_control=spline.n_control, weight=float(problem.objective.weight),
                    stance=np.asarray(gait.stance[leg], dtype=bool), force_offset=-1,
                    stance_samples=np.flatnonzero(gait.stance[leg]),
                )
            )
            offset += self.tasks[-1].n_variables
        legs = []
        for task in self.tasks:
            legs.append(replace(task, force_offset=offset))
            offset += task.n_forces
        self.tasks = legs
        self.legs = self.tasks
        self.n_variables = offset
        self.n_samples = N
        self.n_base_rows = 6 * N
        self._frame_index = {name: i for i, name in enumerate(self.design0.names)}
        self._sample_force_index = []
        for task in self.tasks:
            index = np.full(N, -1)
            index[task.stance_samples] = np.arange(len(task.stance_samples))
            self._sample_force_index.append(index)
        self._build_sparsity()
        self._build_constraints()
        self._cache_x: np.ndarray | None = None
        self._cache: _Evaluation | None = None
        self.jacobian_evaluations = 0

    # ------------------------------------------------------------ unpacking
    def stance_forces(self, x: np.ndarray, task: LegTranscription) -> np.ndarray:
        """(S, 3) world ground reaction forces at the leg's stance samples [N]."""
        return np.asarray(x)[task.force_offset : task.force_offset + task.n_forces].reshape(-1, 3)

    def forces(self, x: np.ndarray, task: LegTranscription) -> np.ndarray:
        """(N, 3) world ground reaction force on the foot at every sample [N] (zero in swing)."""
        out = np.zeros((self.n_samples, 3))
        out[task.stance_samples] = self.stance_forces(x, task)
        return out

    def initial_guess(self) -> np.ndarray:
        """x0: initial design; per leg IK at the samples + B-spline fit; least-torque stance forces.

        The forces at every sample minimise ``sum_legs |tau_l|^2`` of the
        fitted motion subject to the trunk equation (2) and the friction
        pyramid (a small QP per sample, SLSQP from the equality-constrained
        least-squares solution).

        Raises:
            UnreachableTaskError: a foot sample the initial design cannot
                reach (names the leg and the sample).
        """
        x0 = np.zeros(self.n_variables)
        x0[: self.n_design] = self.parametrization.initial
        design = self.design0
        model = design.to_model(self.rule.joint_inertias(design))
        for task in self.tasks:
            q = track_positions(
                model, task.end_effector, task.reference, np.zeros(model.nq), axes=task.axes,
                task_name=f"leg {task.name}", times=task.times,
            )[:, list(task.joint_indices)]
            control, *_ = np.linalg.lstsq(task.basis[0], q, rcond=None)  # eq. 3.2.14
            x0[task.offset : task.offset + task.n_variables] = control.ravel()
        self._initial_forces(x0)
        return x0

    def _initial_forces(self, x: np.ndarray) -> None:
        """Fill the force entries of x with the least-torque distribution (in place)."""
        design = self.design(x)
        phi_all = self.rule.link_inertias(design)
        N = self.n_samples
        h0 = self._trunk_terms(self.rule.base_inertia(design))[0]
        tau0, K_tau, K_base = [], [], []
        for task in self.tasks:
            q, dq, ddq = self.motion(x, task)
            out = serial_chain_derivatives(
                design.screws(task.chain), phi_all[list(task.joint_indices)], q, dq, ddq,
                self.base_acceleration, self.trunk_velocity,
            )
            h0 = h0 + out.base_wrench
            frames = chain_frames(design.screws(task.chain), q)
            dF_df = self._tip_force_map(
                frames[:, -1, :3, :3], design[task.end_effector].position, self.gait.trunk_rotation
            )  # (N, 6, 3)
            tau0.append(out.tau)
            K_tau.append(out.tip_jacobian @ dF_df)
            K_base.append(out.base_wrench_tip_jacobian @ dF_df)
        mu = self.friction_coefficient
        for j in range(N):
            legs = [k for k, task in enumerate(self.tasks) if task.stance[j]]
            if not legs:
                continue
            m = 3 * len(legs)
            A = np.hstack([K_base[k][j] for k in legs])  # (6, m)
            K = [K_tau[k][j] for k in legs]
            H = 1e-6 * np.eye(m)
            g = np.zeros(m)
            for s, k in enumerate(legs):
                block = slice(3 * s, 3 * s + 3)
                H[block, block] += K[s].T @ K[s]
                g[block] += K[s].T @ tau0[k][j]
            kkt = np.block([[H, A.T], [A, np.zeros((6, 6))]])
            f = np.linalg.lstsq(kkt, np.concatenate([-g, -h0[j]]), rcond=None)[0][:m]
            C = np.zeros((4 * len(legs) + len(legs), m))
            for s in range(len(legs)):
                C[4 * s : 4 * s + 4, 3 * s : 3 * s + 3] = [[-1, 0, mu], [1, 0, mu], [0, -1, mu], [0, 1, mu]]
                C[4 * len(legs) + s, 3 * s + 2] = 1.0
            if np.min(C @ f) < 0.0:
                result = minimize(
                    lambda f: 0.5 * f @ H @ f + g @ f, f, jac=lambda f: H @ f + g, method="SLSQP",
                    constraints=[
                        {"type": "eq", "fun": lambda f: A @ f + h0[j], "jac": lambda f: A},
                        {"type": "ineq", "fun": lambda f: C @ f, "jac": lambda f: C},
                    ],
                    options={"maxiter": 200, "ftol": 1e-12},
                )
                f = result.x
            for s, k in enumerate(legs):
                task = self.tasks[k]
                i = task.force_offset + 3 * self._sample_force_index[k][j]
                x[i : i + 3] = f[3 * s : 3 * s + 3]

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Variable bounds: design bounds, control points free, ``f_z >= 0`` (eq. 4.2.1)."""
        lower = np.full(self.n_variables, -np.inf)
        upper = np.full(self.n_variables, np.inf)
        lower[: self.n_design] = self.parametrization.lower
        upper[: self.n_design] = self.parametrization.upper
        for task in self.tasks:
            lower[task.force_offset + 2 : task.force_offset + task.n_forces : 3] = 0.0
        return lower, upper

    # ------------------------------------------------------------- dynamics
    def _trunk_terms(self, phi_base: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Trunk part of (2): ``G_b a_0 - ad(V_b)^T G_b V_b`` (N, 6) and its (N, 6, 10) regressor."""
        V, a0 = self.trunk_velocity, self.base_acceleration
        adT = np.swapaxes(ad(V), -1, -2)  # (N, 6, 6)
        GkV = np.einsum("kab,tb->tak", _PARAMETER_BASIS, V)  # (N, 6, 10)
        Gka = np.einsum("kab,tb->tak", _PARAMETER_BASIS, a0)
        Y = Gka - adT @ GkV
        return Y @ phi_base, Y

    @staticmethod
    def _tip_force_map(R_n: np.ndarray, p: np.ndarray, R_b: np.ndarray | None = None) -> np.ndarray:
        """(N, 6, 3) ``dF_tip / df`` of (1): ``[R_n^T; [p] R_n^T] R_b^T`` (identity trunk if R_b is None)."""
        Rt = np.swapaxes(R_n, -1, -2)
        out = np.concatenate([Rt, hat3(p) @ Rt], axis=-2)
        if R_b is not None:
            out = out @ np.swapaxes(R_b, -1, -2)
        return out

    def tip_wrench(self, design: Design, task: LegTranscription, q: np.ndarray, forces: np.ndarray) -> np.ndarray:
        """(N, 6) tip wrench (1) in link frame {n} of world foot forces (N, 3) [N, N m]."""
        frames = chain_frames(design.screws(task.chain), q)
        M = self._tip_force_map(frames[:, -1, :3, :3], design[task.end_effector].position, self.gait.trunk_rotation)
        return (M @ forces[..., None])[..., 0]

    def _leg_terms(self, design: Design, task: LegTranscription, phi: np.ndarray, q, dq, ddq, forces):
        """Chain dynamics of one leg with the tip wrench (1) and the derivatives of (1).

        Returns:
            ``(out, dF_deta, dF_dfoot, dF_dq, dF_df)``: the ChainDerivatives and
            dF_tip/d(eta_1..eta_n) (N, 6, 6n), /d eta_foot (N, 6, 6), /dq
            (N, 6, n), /df (N, 6, 3).
        """
        screws = design.screws(task.chain)
        n = len(task.chain)
        frames = chain_frames(screws, q)  # (N, n, 4, 4) T_{0,i}
        T_n = frames[:, -1]
        R_n = T_n[:, :3, :3]
        p = design[task.end_effector].position
        dF_df = self._tip_force_map(R_n, p, self.gait.trunk_rotation)
        F_tip = (dF_df @ forces[..., None])[..., 0]
        out = serial_chain_derivatives(screws, phi, q, dq, ddq, self.base_acceleration, self.trunk_velocity, F_tip)
        f_n = F_tip[:, :3]
        Hf = hat3(f_n)  # (N, 3, 3)
        Hp = hat3(p)

        def rotation_columns(dw):  # dw (N, 3, k) -> dF (N, 6, k)
            df = Hf @ dw
            return np.concatenate([df, Hp @ df], axis=-2)

        S = -np.swapaxes(out.tip_jacobian, -1, -2)  # (N, 6, n) body Jacobian of {n}
        dF_dq = rotation_columns(S[:, 3:, :])
        T_n_inv = np.linalg.inv(T_n)
        previous = np.broadcast_to(np.eye(4), T_n.shape)
        blocks = []
        for i in range(n):
            M = Ad(T_n_inv @ previous) - Ad(T_n_inv @ frames[:, i])
            blocks.append(rotation_columns(M[:, 3:, :]))
            previous = frames[:, i]
        dF_deta = np.concatenate(blocks, axis=-1)
        dp = np.hstack([np.eye(3), -Hp])  # (3, 6)
        dF_dfoot = np.concatenate([np.zeros((len(q), 3, 6)), -Hf @ dp], axis=-2)
        return out, dF_deta, dF_dfoot, dF_dq, dF_df

    def _build_sparsity(self) -> None:
        """Fixed patterns of dr/dx and dh/dx."""
        N = self.n_samples
        nd = self.n_design
        support = np.abs(self.tasks[0].basis).sum(axis=0) > 0  # (N, n_control)
        p1 = int(support.sum(axis=1).max())
        start = np.array([np.flatnonzero(s)[0] for s in support])
        self._start = np.minimum(start, self.tasks[0].n_control - p1)
        self._p1 = p1
        m_idx = self._start[:, None] + np.arange(p1)[None, :]  # (N, p1)
        self._m_idx = m_idx
        # residual rows: leg-major, sample, joint
        pattern = FixedPattern(sum(N * t.n_joints for t in self.tasks), self.n_variables)
        base = FixedPattern(6 * N, self.n_variables)
        base_rows = np.arange(6 * N).reshape(N, 6)
        base.add(base_rows[:, :, None], np.arange(nd)[None, None, :])
        row0 = 0
        self._leg_rows = []
        for task in self.tasks:
            n = task.n_joints
            rows = row0 + np.arange(N * n).reshape(N, n)
            motion_cols = task.offset + m_idx[:, :, None] * n + np.arange(n)[None, None, :]  # (N, p1, n)
            force_cols = task.force_offset + np.arange(task.n_forces).reshape(-1, 3)  # (S, 3)
            S = task.stance_samples
            pattern.add(rows[:, :, None], np.arange(nd)[None, None, :])
            pattern.add(rows[:, :, None, None], motion_cols[:, None, :, :])
            pattern.add(rows[S][:, :, None], force_cols[:, None, :])
            base.add(base_rows[:, :, None, None], motion_cols[:, None, :, :])
            base.add(base_rows[S][:, :, None], force_cols[:, None, :])
            self._leg_rows.append(row0)
            row0 += N * n
        pattern.finish()
        base.finish()
        self._residual_pattern = pattern
        self._base_pattern = base
        self.n_residuals = pattern.shape[0]
        self.residual_sparsity = pattern.sparsity
        self.base_sparsity = base.sparsity

    def _evaluate(self, x: np.ndarray) -> _Evaluation:
        """Torque residuals, trunk equation and their Jacobians at x (cached)."""
        x = self.check_shape(x)
        if self._cache_x is not None and np.array_equal(x, self._cache_x):
            return self._cache
        self.jacobian_evaluations += 1
        N = self.n_samples
        xi = self.design_values(x)
        design = self.parametrization.design(xi)
        phi_all = self.rule.link_inertias(design)
        dphi_all = self.rule.link_inertias_derivative(design)  # (n_joints, 10, 6 nf)
        eta_jac = self.parametrization.eta_jacobian(xi)  # (6 nf, n_design)
        nf6 = eta_jac.shape[0]
        phi_base = self.rule.base_inertia(design)
        h, Y_base = self._trunk_terms(phi_base)
        s_base = Y_base @ self.rule.base_inertia_derivative(design)  # (N, 6, nf6)
        rows = np.arange(N)[:, None]
        res_values, base_motion_values, residuals, torques = [], [], [], []
        for task in self.tasks:
            idx = list(task.joint_indices)
            n = task.n_joints
            q, dq, ddq = self.motion(x, task)
            forces = self.forces(x, task)
            out, dF_deta, dF_dfoot, dF_dq, dF_df = self._leg_terms(design, task, phi_all[idx], q, dq, ddq, forces)
            scale = np.sqrt(task.weight * task.dt)
            residuals.append(scale * out.tau.ravel())
            torques.append(out.tau)
            h = h + out.base_wrench
            tipJ, baseJ = out.tip_jacobian, out.base_wrench_tip_jacobian
            # design: joint twists, foot twist, inertias (eq. 3.2.21 + chain rule through (1))
            eta_tau = out.jacobian[:, :, : 6 * n] + tipJ @ dF_deta
            eta_base = out.base_wrench_jacobian[:, :, : 6 * n] + baseJ @ dF_deta
            s_tau = out.regressor @ dphi_all[idx].reshape(10 * n, nf6)
            s_base = s_base + out.base_wrench_regressor @ dphi_all[idx].reshape(10 * n, nf6)
            for a, name in enumerate(task.chain):
                f = self._frame_index[name]
                s_tau[:, :, 6 * f : 6 * f + 6] += eta_tau[:, :, 6 * a : 6 * a + 6]
                s_base[:, :, 6 * f : 6 * f + 6] += eta_base[:, :, 6 * a : 6 * a + 6]
            f = self._frame_index[task.end_effector]
            s_tau[:, :, 6 * f : 6 * f + 6] += tipJ @ dF_dfoot
            s_base[:, :, 6 * f : 6 * f + 6] += baseJ @ dF_dfoot
            # motion through the B-spline basis (eq. 3.2.12)
            jt, jb = out.jacobian, out.base_wrench_jacobian
            S_tau = [jt[:, :, 6 * n : 7 * n] + tipJ @ dF_dq, jt[:, :, 7 * n : 8 * n], jt[:, :, 8 * n : 9 * n]]
            S_base = [jb[:, :, 6 * n : 7 * n] + baseJ @ dF_dq, jb[:, :, 7 * n : 8 * n], jb[:, :, 8 * n : 9 * n]]
            d_tau = np.zeros((N, n, self._p1, n))
            d_base = np.zeros((N, 6, self._p1, n))
            for d in range(3):
                B_d = task.basis[d][rows, self._m_idx]  # (N, p1)
                d_tau += S_tau[d][:, :, None, :] * B_d[:, None, :, None]
                d_base += S_base[d][:, :, None, :] * B_d[:, None, :, None]
            S = task.stance_samples
            res_values += [
                scale * (s_tau @ eta_jac),
                scale * d_tau,
                scale * (tipJ @ dF_df)[S],
            ]
            base_motion_values += [d_base, (baseJ @ dF_df)[S]]
        J = self._residual_pattern.matrix(res_values)
        Jb = self._base_pattern.matrix([s_base @ eta_jac] + base_motion_values)
        evaluation = _Evaluation(np.concatenate(residuals), J, h.ravel(), Jb, tuple(torques))
        self._cache_x = x.copy()
        self._cache = evaluation
        return evaluation

    def residual_and_jacobian(self, x: np.ndarray) -> tuple[np.ndarray, sp.csc_matrix]:
        """r(x) = stack_legs sqrt(w dt) tau_leg and its sparse Jacobian dr/dx (fixed pattern).

        Returns:
            ``(r, J)`` with r of shape (n_residuals,) [N m s^0.5] and J a
            ``scipy.sparse.csc_matrix`` of shape (n_residuals, n_variables).
        """
        e = self._evaluate(x)
        return e.residual, e.residual_jacobian

    def effort(self, x: np.ndarray) -> float:
        """Effort 1/2 w dt sum_legs sum_j |tau_lj|^2 [N^2 m^2 s] (eqs. 4.2.1, 3.3.22)."""
        r = self._evaluate(x).residual
        return 0.5 * float(r @ r)

    def torques(self, x: np.ndarray, task: LegTranscription) -> np.ndarray:
        """(N, n_joints) joint torques of a leg [N m] (``tau = ID - J_n^T F_tip``)."""
        return self._evaluate(x).torques[self.tasks.index(task)]

    def base_equation(self, x: np.ndarray) -> np.ndarray:
        """(N, 6) trunk-equation residual (2) [N, N m], trunk frame (eq. A.3.16)."""
        return self._evaluate(x).base.reshape(self.n_samples, 6)

    def base_equation_jacobian(self, x: np.ndarray) -> sp.csc_matrix:
        """Sparse (6N, n_variables) derivative of :meth:`base_equation` (eq. A.3.17, completed)."""
        return self._evaluate(x).base_jacobian

    def trunk_inertia(self, x: np.ndarray) -> np.ndarray:
        """(6, 6) spatial inertia G_b of the trunk body (trunk + motors on it), trunk frame."""
        return spatial_inertia_matrix(self.rule.base_inertia(self.design(x)))

    # ----------------------------------------------------------- kinematics
    @staticmethod
    def _foot_position(frames, task: LegTranscription, q):
        """p_foot = (prod_i T_i Rz(q_i) T_i^-1) p_ee0 in the trunk frame (eq. A.3.11)."""
        T = ca.DM.eye(4)
        for a, name in enumerate(task.chain):
            Ti = frames[name]
            Ti_inv = ca.vertcat(ca.horzcat(Ti[:3, :3].T, -Ti[:3, :3].T @ Ti[:3, 3]), ca.DM([[0, 0, 0, 1]]))
            T = T @ Ti @ revolute_z_casadi(q[a]) @ Ti_inv
        return (T @ frames[task.end_effector][:, 3])[:3]

    def _build_constraints(self) -> None:
        """Foot tracking and friction rows (CasADi), the trunk equation (Callback), and their bounds.

        The foot kinematics are one small SX function per leg of (xi, q),
        mapped over the samples inside an MX graph (so the Jacobian and the
        Hessian keep the per-sample structure).
        """
        N = self.n_samples
        xi_s = ca.SX.sym("xi", self.n_design)
        frames = self._symbolic_design(xi_s)
        x = ca.MX.sym("x", self.n_variables)
        g, lbg, ubg, names = [], [], [], []
        self._foot_functions = []
        for task in self.tasks:
            q_s = ca.SX.sym("q", task.n_joints)
            foot = ca.Function(f"foot_{task.name}", [xi_s, q_s], [self._foot_position(frames, task, q_s)])
            self._foot_functions.append(foot)
            c = ca.reshape(x[task.offset : task.offset + task.n_variables], task.n_joints, task.n_control)
            Q = ca.mtimes(c, ca.DM(sp.csc_matrix(task.basis[0].T)))  # (n, N) joint angles at the samples
            P = foot.map(N)(x[: self.n_design], Q)  # (3, N) trunk-frame foot positions
            g.append(ca.reshape(P - ca.DM(task.reference.T), 3 * N, 1))  # sample-major, axis-minor
            lbg.append(np.full(3 * N, -task.tolerance))
            ubg.append(np.full(3 * N, task.tolerance))
            names += [f"{task.name}.tracking[{j}].{'xyz'[a]}" for j in range(N) for a in task.axes]
        self._tracking_rows = [3 * N * k for k in range(len(self.tasks))]
        mu = self.friction_coefficient
        faces = np.array([[-1.0, 0.0, mu], [1.0, 0.0, mu], [0.0, -1.0, mu], [0.0, 1.0, mu]])
        labels = ("mu_fz-fx", "mu_fz+fx", "mu_fz-fy", "mu_fz+fy")
        rows, cols, vals = [], [], []
        row = 0
        for task in self.tasks:
            for k, j in enumerate(task.stance_samples):
                for face, label in zip(faces, labels):
                    for axis in range(3):
                        if face[axis] != 0.0:
                            rows.append(row)
                            cols.append(task.force_offset + 3 * k + axis)
                            vals.append(face[axis])
                    names.append(f"{task.name}.friction[{j}].{label}")
                    row += 1
        friction = sp.csc_matrix((vals, (rows, cols)), shape=(row, self.n_variables))
        g.append(ca.mtimes(ca.DM(friction), x))
        lbg.append(np.zeros(row))
        ubg.append(np.full(row, np.inf))
        g = ca.vertcat(*g)
        self.n_kinematic_rows = int(g.shape[0])
        self.kinematic_constraint_function = ca.Function("kinematic_constraints", [x], [g])
        self.kinematic_jacobian_function = ca.Function("kinematic_constraints_jac", [x], [ca.jacobian(g, x)])
        self._build_hessian(xi_s, frames)
        self._build_trunk_hessian()
        self.constraint_hessian_function = _ConstraintHessian(self)
        # The trunk equation is an external function of the recursive dynamics.
        self._base_callback = SparseFunction(
            "trunk_equation", self.n_variables, self.n_base_rows,
            lambda x: self.base_equation(x).ravel(), self.base_equation_jacobian, self.base_sparsity,
        )
        self.constraint_function = ca.Function("constraints", [x], [ca.vertcat(g, self._base_callback(x))])
        names += [f"trunk_equation[{j}].{c}" for j in range(N) for c in ("fx", "fy", "fz", "mx", "my", "mz")]
        self.constraint_lower = np.concatenate(lbg + [np.zeros(self.n_base_rows)])
        self.constraint_upper = np.concatenate(ubg + [np.zeros(self.n_base_rows)])
        self.constraint_names = names

    def _build_hessian(self, xi_s, frames) -> None:
        """Per-sample Hessians of the foot kinematics and their fixed scatter into x.

        With ``z_j = (xi, q_j)`` and ``q_j = sum_m N_m(t_j) c_m`` (linear in x),
        ``d2/dx2 sum_a lam_ja p_a(z_j) = L_j^T H_j L_j`` where ``H_j`` is the
        (small, CasADi SX) Hessian in z and ``L_j = dz_j/dx`` (B-spline basis).
        """
        N, nd, p1 = self.n_samples, self.n_design, self._p1
        self._foot_hessians = []
        local = []  # per leg: (L (N, nd + n, K), X (N, K))
        for task, foot in zip(self.tasks, self._foot_functions):
            n = task.n_joints
            q_s = ca.SX.sym("q", n)
            lam3 = ca.SX.sym("lam", 3)
            z = ca.vertcat(xi_s, q_s)
            value = ca.dot(lam3, foot(xi_s, q_s))
            H = ca.densify(ca.hessian(value, z)[0])
            self._foot_hessians.append(ca.Function(f"foot_hessian_{task.name}", [xi_s, q_s, lam3], [H]).map(N))
            K = nd + p1 * n
            L = np.zeros((N, nd + n, K))
            L[:, np.arange(nd), np.arange(nd)] = 1.0
            X = np.empty((N, K), dtype=np.int64)
            X[:, :nd] = np.arange(nd)
            B = task.basis[0][np.arange(N)[:, None], self._m_idx]  # (N, p1)
            for s in range(p1):
                for i in range(n):
                    L[:, nd + i, nd + s * n + i] = B[:, s]
                    X[:, nd + s * n + i] = task.offset + self._m_idx[:, s] * n + i
            local.append((L, X))
        rows = np.concatenate([np.broadcast_to(X[:, :, None], (N, X.shape[1], X.shape[1])).ravel() for _, X in local])
        cols = np.concatenate([np.broadcast_to(X[:, None, :], (N, X.shape[1], X.shape[1])).ravel() for _, X in local])
        upper = rows <= cols
        keys = cols[upper] * self.n_variables + rows[upper]
        unique, inverse = np.unique(keys, return_inverse=True)
        self._hessian_local = local
        self._hessian_upper = upper
        self._hessian_inverse = inverse
        self._hessian_keys = unique
        self.hessian_sparsity = ca.Sparsity.triplet(
            self.n_variables, self.n_variables,
            (unique % self.n_variables).tolist(), (unique // self.n_variables).tolist(),
        )

    def kinematic_hessian_values(self, x: np.ndarray, lam: np.ndarray, convex: bool = False) -> np.ndarray:
        """Nonzeros (column-major, :attr:`hessian_sparsity`) of the upper triangle of
        ``d2/dx2 lam_kin^T g_kin`` (tracking rows; the friction rows are linear).

        With ``convex``, every per-sample Hessian ``H_j`` (in ``z_j = (xi, q_j)``)
        is replaced by its positive part ``V max(w, 0) V^T`` before the scatter,
        so the sum is positive semi-definite."""
        x = np.asarray(x, dtype=float).ravel()
        lam = np.asarray(lam, dtype=float).ravel()
        N = self.n_samples
        blocks = []
        for task, hess, (L, _), row0 in zip(self.tasks, self._foot_hessians, self._hessian_local, self._tracking_rows):
            q, _, _ = self.motion(x, task)
            lam3 = lam[row0 : row0 + 3 * N].reshape(N, 3)
            H = np.asarray(hess(x[: self.n_design], q.T, lam3.T))  # (nz, nz N)
            nz = H.shape[0]
            H = H.reshape(nz, N, nz).transpose(1, 0, 2)  # (N, nz, nz)
            if convex:
                w, V = np.linalg.eigh(0.5 * (H + H.transpose(0, 2, 1)))
                H = (V * np.maximum(w, 0.0)[:, None, :]) @ V.transpose(0, 2, 1)
            blocks.append(np.einsum("jzk,jzw,jwl->jkl", L, H, L, optimize=True).ravel())
        values = np.concatenate(blocks)[self._hessian_upper]
        return np.bincount(self._hessian_inverse, weights=values, minlength=self._hessian_keys.size)

    def _build_trunk_hessian(self) -> None:
        """Colouring and fixed scatter of the finite-difference Hessian of ``lam_h^T h``.

        ``h_j`` (6 rows of sample j) depends on xi, the control points of
        the window ``m_idx[j]`` of every leg and joint, and the stance
        forces at j; it is linear in the forces. One colour perturbs one
        design variable (all samples), or one (leg, joint, residue s mod
        p1) set of control points: every window holds exactly one of them,
        so the change of the per-sample gradient ``J_h,j^T lam_j`` is one
        column of that sample's Hessian. The force columns follow by
        symmetry (the force-force block is zero), so forces are not
        perturbed. Entries estimated twice (both variables perturbed) are
        averaged.
        """
        N, nd, p1, n_var = self.n_samples, self.n_design, self._p1, self.n_variables
        self.trunk_hessian_step = 1e-7
        self.hessian_evaluations = 0
        self.design_damping = 0.0
        diagonal = np.arange(nd, dtype=np.int64) * (n_var + 1)  # design block diagonal (for design_damping)
        if self.constraint_curvature != "full":
            kin_keys = self._hessian_keys if self.constraint_curvature != "none" else np.zeros(0, np.int64)
            unique = np.unique(np.concatenate([kin_keys, diagonal]))
            self._kinematic_targets = np.searchsorted(unique, kin_keys)
            self._trunk_colors = []
            self._set_constraint_hessian_keys(unique, diagonal)
            return
        pattern = self._base_pattern
        rows = pattern.indices  # CSC order of dh/dx
        cols = np.repeat(np.arange(n_var), np.diff(pattern.indptr))
        sample = rows // 6
        fixed = np.asarray(self.parametrization.lower) == np.asarray(self.parametrization.upper)
        perturbed = np.zeros(n_var, dtype=bool)
        colors = []  # (variables perturbed together, (N,) the perturbed variable of each sample)
        for d in range(nd):
            if not fixed[d]:
                colors.append((np.array([d]), np.full(N, d)))
                perturbed[d] = True
        for task in self.tasks:
            n = task.n_joints
            for i in range(n):
                for r in range(p1):
                    members = np.arange(r, task.n_control, p1)
                    m_j = self._m_idx[np.arange(N), (r - self._start) % p1]
                    colors.append((task.offset + members * n + i, task.offset + m_j * n + i))
                    perturbed[task.offset + members * n + i] = True
        keys, weights = [], []
        for _, v_of_sample in colors:
            v = v_of_sample[sample]
            lo, hi = np.minimum(cols, v), np.maximum(cols, v)
            keys.append(hi * n_var + lo)  # column-major upper triangle
            weights.append(np.where(perturbed[cols] & (cols != v), 0.5, 1.0))
        kin_keys = self._hessian_keys
        unique = np.unique(np.concatenate([kin_keys, diagonal] + keys))
        self._trunk_colors = [c for c, _ in colors]
        self._trunk_targets = [np.searchsorted(unique, k).astype(np.int64) for k in keys]
        self._trunk_weights = weights
        self._trunk_rows = rows
        self._kinematic_targets = np.searchsorted(unique, kin_keys)
        self._set_constraint_hessian_keys(unique, diagonal)

    def _set_constraint_hessian_keys(self, keys: np.ndarray, diagonal: np.ndarray) -> None:
        """Fix :attr:`constraint_hessian_sparsity` from sorted column-major upper-triangle keys."""
        n_var = self.n_variables
        self._constraint_hessian_keys = keys
        self._design_diagonal_targets = np.searchsorted(keys, diagonal)
        self.constraint_hessian_sparsity = ca.Sparsity.triplet(
            n_var, n_var, (keys % n_var).tolist(), (keys // n_var).tolist()
        )

    def trunk_hessian_values(self, x: np.ndarray, lam_h: np.ndarray) -> np.ndarray:
        """Nonzeros (:attr:`constraint_hessian_sparsity`) of the upper triangle of
        ``d2/dx2 lam_h^T h(x)`` by forward differences of the analytic dh/dx.

        Costs one dynamics evaluation per colour (design variables + joints
        x p1); the cached evaluation at x is kept.
        """
        x = self.check_shape(x)
        lam_h = np.asarray(lam_h, dtype=float).ravel()
        count = self.jacobian_evaluations
        J0 = self._evaluate(x).base_jacobian.data.copy()
        cache_x, cache = self._cache_x, self._cache
        step = self.trunk_hessian_step
        lam_nz = lam_h[self._trunk_rows] / step
        values = np.zeros(self._constraint_hessian_keys.size)
        for variables, targets, weights in zip(self._trunk_colors, self._trunk_targets, self._trunk_weights):
            xp = x.copy()
            xp[variables] += step
            dJ = self._evaluate(xp).base_jacobian.data - J0
            values += np.bincount(targets, weights=weights * lam_nz * dJ, minlength=values.size)
        self.hessian_evaluations += self.jacobian_evaluations - count
        self.jacobian_evaluations = count
        self._cache_x, self._cache = cache_x, cache
        return values

    def constraint_hessian_values(self, x: np.ndarray, lam: np.ndarray) -> np.ndarray:
        """Nonzeros (:attr:`constraint_hessian_sparsity`) of the upper triangle of the constraint
        curvature selected by :attr:`constraint_curvature`: nothing (``"none"``), the kinematic rows'
        exact ``d2/dx2 lam_kin^T g_kin`` (``"kinematic"``), or that plus the trunk equation's
        finite-difference Hessian (``"full"``)."""
        lam = np.asarray(lam, dtype=float).ravel()
        values = np.zeros(self._constraint_hessian_keys.size)
        values[self._design_diagonal_targets] = self.design_damping
        if self.constraint_curvature == "none":
            return values
        values[self._kinematic_targets] = self.kinematic_hessian_values(
            x, lam, convex=self.constraint_curvature == "kinematic-convex"
        )
        if self.constraint_curvature == "full":
            values += self.trunk_hessian_values(x, lam[self.n_kinematic_rows :])
        return values

    def constraints(self, x: np.ndarray) -> np.ndarray:
        """g(x): foot-tracking errors [m], friction faces [N], trunk equation [N, N m]."""
        x = self.check_shape(x)
        kinematic = self.kinematic_constraint_function(x).full().ravel()
        return np.concatenate([kinematic, self.base_equation(x).ravel()])

    def constraint_jacobian(self, x: np.ndarray) -> sp.csc_matrix:
        """Sparse dg/dx (kinematic rows from CasADi, trunk rows analytic)."""
        x = self.check_shape(x)
        J = self.kinematic_jacobian_function(x)
        sparsity = J.sparsity()
        Jk = sp.csc_matrix(
            (np.asarray(J.nonzeros()), np.asarray(sparsity.row()), np.asarray(sparsity.colind())), shape=J.shape
        )
        return sp.vstack([Jk, self.base_equation_jacobian(x)]).tocsc()

    def constraint_violation(self, x: np.ndarray) -> float:
        """Largest violation of the constraint bounds and variable bounds."""
        x = self.check_shape(x)
        g = self.constraints(x)
        lower, upper = self.bounds()
        v = [np.max(np.maximum(self.constraint_lower - g, g - self.constraint_upper), initial=0.0)]
        v.append(np.max(np.maximum(lower - x, x - upper), initial=0.0))
        return float(max(v))

    def friction_margin(self, x: np.ndarray) -> float:
        """Least of ``f_z`` and ``mu f_z - |f_x|``, ``mu f_z - |f_y|`` over all stance samples [N] (>= 0: inside)."""
        mu = self.friction_coefficient
        margins = []
        for task in self.tasks:
            f = self.stance_forces(x, task)
            margins += [f[:, 2], mu * f[:, 2] - np.abs(f[:, 0]), mu * f[:, 2] - np.abs(f[:, 1])]
        return float(np.min(np.concatenate(margins)))

    def foot_positions(self, x: np.ndarray, task: LegTranscription) -> np.ndarray:
        """(N, 3) foot positions in the trunk frame [m] (numerical forward kinematics)."""
        design = self.design(x)
        q, _, _ = self.motion(x, task)
        frames = chain_frames(design.screws(task.chain), q)
        p = np.append(design[task.end_effector].position, 1.0)
        return (frames[:, -1] @ p)[:, :3]

    def tracking_errors(self, x: np.ndarray, task: LegTranscription) -> np.ndarray:
        """(N, 3) foot position errors p(t_j) - p_ref(t_j) in the trunk frame [m]."""
        return self.foot_positions(x, task) - task.reference

    def tracking_rms(self, x: np.ndarray, tasks: Sequence[LegTranscription] | None = None) -> float:
        """RMS of the foot position error over all samples and legs [m]."""
        errors = np.concatenate([self.tracking_errors(x, t) for t in (tasks or self.tasks)])
        return float(np.sqrt(np.mean(np.sum(errors**2, axis=1))))
