"""Tests of the serial-chain inverse dynamics and its analytic derivatives.

The reference everywhere is Pinocchio's ``rnea`` on a model rebuilt from the
same design (independent of the recursion); derivatives are checked against
central differences of that reference on rebuilt, perturbed models (joint
frame ``T_i <- exp(eta) T_i``, link inertias fixed in the base frame).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import casadi as ca
import example_robot_data
import numpy as np
import pinocchio as pin
import pytest
from finite_differences import assert_jacobian_close, central_difference, samplewise_central_difference

from codesign_nlp.model.design import Design, Frame, design_from_pinocchio_model
from codesign_nlp.dynamics import compiled
from codesign_nlp.dynamics.chain import (
    METHODS,
    auto_method,
    ChainBodies,
    base_frame_inertias,
    chain_derivatives,
    chain_frames,
    chain_inverse_dynamics,
    joint_frame_inertias,
    pinocchio_chain_dynamics,
    serial_chain_derivatives,
    serial_chain_inverse_dynamics,
    spatial_inertia_matrix,
)
from codesign_nlp.dynamics.symbolic import casadi_chain_jacobian_function, casadi_chain_torque_function
from codesign_nlp.exceptions import CodesignError, DesignError, DynamicsError, InputShapeError, InputValueError
from codesign_nlp.model.spatial import Ad, exp6

GRAVITY = np.array([0.0, 0.0, -9.81])
FD_STEP = 1e-6
FD_RTOL = 1e-6


# ----------------------------------------------------------------- scenarios
@dataclass(frozen=True)
class Scenario:
    """A chain of a design, its inertias (base frame) and a batch of states."""

    design: Design
    joint_names: tuple[str, ...]
    inertias: np.ndarray  # (n, 10) in the base frame
    q: np.ndarray  # (T, n)
    dq: np.ndarray
    ddq: np.ndarray
    base_pose: pin.SE3  # trunk pose in the world (its rotation enters gravity)
    base_velocity: np.ndarray  # (T, 6) body twist
    base_spatial_acceleration: np.ndarray  # (T, 6) d V_0 / dt (gravity not included)
    tip_wrench: np.ndarray  # (T, 6) in link frame {n}

    @property
    def screws(self) -> np.ndarray:
        return self.design.screws(self.joint_names)

    @property
    def base_acceleration(self) -> np.ndarray:
        """dV_0/dt - (R_0^T g, 0): gravity as a base acceleration."""
        g_body = self.base_pose.rotation.T @ GRAVITY
        return self.base_spatial_acceleration - np.concatenate([g_body, np.zeros(3)])

    def derivatives(self, method: str = "closed_form"):
        return serial_chain_derivatives(
            self.screws, self.inertias, self.q, self.dq, self.ddq,
            self.base_acceleration, self.base_velocity, self.tip_wrench, method=method,
        )


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    return pin.exp3(rng.normal(size=3) * 2.0)


def random_inertia(rng: np.random.Generator) -> np.ndarray:
    """Dynamic parameters of a physical random body (about the frame origin)."""
    L = rng.normal(size=(3, 3)) * 0.2
    I_c = L @ L.T + 0.01 * np.eye(3)
    return pin.Inertia(rng.uniform(0.5, 2.0), rng.normal(0.0, 0.3, 3), I_c).toDynamicParameters()


def random_chain_design(rng: np.random.Generator, n: int) -> Design:
    frames = [Frame("base", "base", None, np.eye(4))]
    for i in range(n):
        T = np.eye(4)
        T[:3, :3] = random_rotation(rng)
        T[:3, 3] = rng.uniform(-0.6, 0.6, 3)
        frames.append(Frame(f"joint{i}", "joint", "base" if i == 0 else f"joint{i - 1}", T))
    return Design(frames)


def random_scenario(n: int, samples: int = 3, seed: int = 0, moving_base: bool = True, tip: bool = True) -> Scenario:
    rng = np.random.default_rng(seed)
    design = random_chain_design(rng, n)
    six = lambda: rng.normal(size=(samples, 6)) if moving_base else np.zeros((samples, 6))  # noqa: E731
    return Scenario(
        design=design,
        joint_names=design.joint_names,
        inertias=np.array([random_inertia(rng) for _ in range(n)]),
        q=rng.uniform(-np.pi, np.pi, (samples, n)),
        dq=rng.normal(size=(samples, n)),
        ddq=rng.normal(size=(samples, n)),
        base_pose=pin.SE3(random_rotation(rng), rng.normal(size=3)) if moving_base else pin.SE3.Identity(),
        base_velocity=six(),
        base_spatial_acceleration=six(),
        tip_wrench=rng.normal(size=(samples, 6)) * 5.0 if tip else np.zeros((samples, 6)),
    )


def robot_scenario(robot: str, end_effector: str, samples: int = 3, seed: int = 1) -> Scenario:
    """One chain of an example-robot-data model (the Laikago leg on a moving trunk)."""
    model = example_robot_data.load(robot).model
    design, joint_inertias, _ = design_from_pinocchio_model(model, [end_effector])
    names = design.chain(end_effector)
    rng = np.random.default_rng(seed)
    n = len(names)
    floating = model.joints[1].shortname() == "JointModelFreeFlyer"
    return Scenario(
        design=design,
        joint_names=names,
        inertias=base_frame_inertias(design, joint_inertias, names),
        q=rng.uniform(-1.5, 1.5, (samples, n)),
        dq=rng.normal(size=(samples, n)),
        ddq=rng.normal(size=(samples, n)),
        base_pose=pin.SE3(random_rotation(rng), rng.normal(size=3)) if floating else pin.SE3.Identity(),
        base_velocity=rng.normal(size=(samples, 6)) if floating else np.zeros((samples, 6)),
        base_spatial_acceleration=rng.normal(size=(samples, 6)) if floating else np.zeros((samples, 6)),
        tip_wrench=rng.normal(size=(samples, 6)) * 5.0,
    )


# ----------------------------------------------------- Pinocchio reference
def rnea_reference(s: Scenario, design: Design | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(tau, base wrench) by pin.rnea on a free-flyer model rebuilt from the design.

    Gravity is Pinocchio's (model.gravity = g), the trunk is at ``base_pose``
    with body twist ``base_velocity`` and acceleration
    ``base_spatial_acceleration``; the tip wrench is applied as fext of the
    chain's last joint (converted from link frame {n} to the joint frame);
    the base wrench is ``liMi[j1].act(f[j1])`` for the chain's first joint.
    Link inertias are fixed in the base frame: ``SE3(T_i).actInv(I_i)``.
    """
    design = s.design if design is None else design
    inertias = {
        name: pin.SE3(design.placement(name)).actInv(pin.Inertia.FromDynamicParameters(phi))
        for name, phi in zip(s.joint_names, s.inertias)
    }
    model = design.to_model(inertias, floating_base=True)
    model.gravity = pin.Motion(GRAVITY, np.zeros(3))
    data = model.createData()
    ids = [model.getJointId(name) for name in s.joint_names]
    idx_q = [model.joints[j].idx_q for j in ids]
    idx_v = [model.joints[j].idx_v for j in ids]
    T_last = pin.SE3(design.placement(s.joint_names[-1]))
    samples = s.q.shape[0]
    tau = np.empty(s.q.shape)
    base = np.empty((samples, 6))
    for t in range(samples):
        q = pin.neutral(model)
        q[:7] = pin.SE3ToXYZQUAT(s.base_pose)
        q[idx_q] = s.q[t]
        v = np.zeros(model.nv)
        a = np.zeros(model.nv)
        v[:6], a[:6] = s.base_velocity[t], s.base_spatial_acceleration[t]
        v[idx_v], a[idx_v] = s.dq[t], s.ddq[t]
        fext = [pin.Force.Zero() for _ in range(model.njoints)]
        fext[ids[-1]] = T_last.actInv(pin.Force(s.tip_wrench[t]))
        tau[t] = pin.rnea(model, data, q, v, a, fext)[idx_v]
        base[t] = data.liMi[ids[0]].act(data.f[ids[0]]).vector
    return tau, base


def reference_jacobians(s: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """Central differences of :func:`rnea_reference`: (T, n, 9n) and (T, 6, 9n)."""
    samples, n = s.q.shape

    def of_eta(eta):
        design = s.design.perturbed({name: eta[6 * i : 6 * i + 6] for i, name in enumerate(s.joint_names)})
        tau, base = rnea_reference(s, design)
        return np.concatenate([tau, base], axis=1)

    eta_jac = central_difference(of_eta, np.zeros(6 * n), FD_STEP).reshape(samples, n + 6, 6 * n)

    def motion_block(field):
        def f(x):
            tau, base = rnea_reference(replace(s, **{field: x}))
            return np.concatenate([tau, base], axis=1)

        return samplewise_central_difference(f, getattr(s, field), FD_STEP)

    jac = np.concatenate([eta_jac] + [motion_block(field) for field in ("q", "dq", "ddq")], axis=2)
    return jac[:, :n], jac[:, n:]


def reference_tip_jacobians(s: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """Central differences w.r.t. the tip wrench: (T, n, 6) and (T, 6, 6)."""
    n = s.q.shape[1]

    def f(x):
        tau, base = rnea_reference(replace(s, tip_wrench=x))
        return np.concatenate([tau, base], axis=1)

    jac = samplewise_central_difference(f, s.tip_wrench, FD_STEP)
    return jac[:, :n], jac[:, n:]


@pytest.fixture(scope="module")
def ur5_model():
    return example_robot_data.load("ur5").model


@pytest.fixture(scope="module")
def laikago_model():
    return example_robot_data.load("laikago").model


# ---------------------------------------------------------- inverse dynamics
@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("n", range(1, 8))
@pytest.mark.parametrize("tip", [False, True])
def test_tau_matches_rnea_on_random_chains(n, tip, method):
    """tau and base wrench equal pin.rnea of the rebuilt model (random chains, moving base, gravity)."""
    s = random_scenario(n, seed=n, tip=tip)
    tau, base = rnea_reference(s)
    out = s.derivatives(method)
    np.testing.assert_allclose(out.tau, tau, rtol=0, atol=1e-11 * max(1.0, np.abs(tau).max()))
    np.testing.assert_allclose(out.base_wrench, base, rtol=0, atol=1e-11 * max(1.0, np.abs(base).max()))


@pytest.mark.parametrize("tip", [False, True])
def test_tau_matches_rnea_of_ur5(ur5_model, tip):
    """UR5: tau equals pin.rnea of the original and of the rebuilt model; gravity (0,0,-9.81) is (0,0,9.81,0,0,0)."""
    model = ur5_model
    design, joint_inertias, _ = design_from_pinocchio_model(model, ["tool0"])
    names = design.chain("tool0")
    rebuilt = design.to_model(joint_inertias)
    rng = np.random.default_rng(3)
    samples = 4
    q, dq, ddq = rng.uniform(-3, 3, (3, samples, model.nv))
    tip_wrench = rng.normal(size=(samples, 6)) * 10.0 if tip else np.zeros((samples, 6))
    out = serial_chain_derivatives(
        design.screws(names), base_frame_inertias(design, joint_inertias, names), q, dq, ddq,
        np.array([0, 0, 9.81, 0, 0, 0.0]), tip_wrench=tip_wrench,
    )
    data0 = model.createData()
    pin.forwardKinematics(model, data0, pin.neutral(model))
    M_last = data0.oMi[model.njoints - 1].copy()  # last joint frame at q = 0 (original model)
    for m, M in ((model, M_last), (rebuilt, pin.SE3(design.placement(names[-1])))):
        data = m.createData()
        for t in range(samples):
            fext = [pin.Force.Zero() for _ in range(m.njoints)]
            fext[-1] = M.actInv(pin.Force(tip_wrench[t]))
            ref = pin.rnea(m, data, q[t], dq[t], ddq[t], fext)
            np.testing.assert_allclose(out.tau[t], ref, rtol=0, atol=1e-10 * np.abs(ref).max())


def test_laikago_leg_on_moving_trunk_matches_full_model(laikago_model):
    """Laikago FR leg on a moving, turning trunk: tau and transmitted wrench equal rnea of the full model."""
    model = laikago_model
    design, joint_inertias, _ = design_from_pinocchio_model(model, ["FR_foot"])
    names = design.chain("FR_foot")
    ids = [model.getJointId(nm) for nm in names]
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    M_foot_joint = data.oMi[ids[-1]].copy()  # calf joint frame at q = 0 in the trunk frame
    rng = np.random.default_rng(4)
    for _ in range(3):
        q = pin.randomConfiguration(model, -np.ones(model.nq), np.ones(model.nq))
        v, a = rng.normal(size=(2, model.nv))
        F_tip = rng.normal(size=6) * 20.0
        fext = [pin.Force.Zero() for _ in range(model.njoints)]
        fext[ids[-1]] = M_foot_joint.actInv(pin.Force(F_tip))
        ref = pin.rnea(model, data, q, v, a, fext)
        base_ref = data.liMi[ids[0]].act(data.f[ids[0]]).vector
        R0 = pin.XYZQUATToSE3(q[:7]).rotation
        leg_q = np.array([q[model.joints[j].idx_q] for j in ids])[None]
        leg_v = np.array([v[model.joints[j].idx_v] for j in ids])[None]
        leg_a = np.array([a[model.joints[j].idx_v] for j in ids])[None]
        out = serial_chain_derivatives(
            design.screws(names), base_frame_inertias(design, joint_inertias, names), leg_q, leg_v, leg_a,
            a[:6] - np.concatenate([R0.T @ model.gravity.linear, np.zeros(3)]), v[:6], F_tip,
        )
        np.testing.assert_allclose(out.tau[0], ref[[model.joints[j].idx_v for j in ids]], rtol=0, atol=1e-10 * np.abs(ref).max())
        np.testing.assert_allclose(out.base_wrench[0], base_ref, rtol=0, atol=1e-10 * np.abs(base_ref).max())


def test_pinocchio_chain_dynamics_matches_reference():
    """pinocchio_chain_dynamics (zero gravity, free-flyer at the identity) equals the test's own rnea reference."""
    s = random_scenario(4, seed=11)
    tau, base = pinocchio_chain_dynamics(
        s.design, s.inertias, s.q, s.dq, s.ddq, s.base_acceleration, s.base_velocity, s.tip_wrench
    )
    ref_tau, ref_base = rnea_reference(s)
    np.testing.assert_allclose(tau, ref_tau, atol=1e-10)
    np.testing.assert_allclose(base, ref_base, atol=1e-10)


def test_inverse_dynamics_only_matches_derivatives():
    """serial_chain_inverse_dynamics returns the same tau and base wrench as serial_chain_derivatives."""
    s = random_scenario(5, seed=12)
    tau, base = serial_chain_inverse_dynamics(
        s.screws, s.inertias, s.q, s.dq, s.ddq, s.base_acceleration, s.base_velocity, s.tip_wrench
    )
    out = s.derivatives()
    np.testing.assert_allclose(tau, out.tau, rtol=0, atol=1e-12)
    np.testing.assert_allclose(base, out.base_wrench, rtol=0, atol=1e-12)


def test_chain_frames_match_pinocchio_placements():
    """chain_frames(q)[i] @ T_i equals Pinocchio's joint placement oMi at q."""
    s = random_scenario(5, seed=13, moving_base=False)
    model = s.design.to_model()
    data = model.createData()
    frames = chain_frames(s.screws, s.q)
    for t in range(s.q.shape[0]):
        pin.forwardKinematics(model, data, s.q[t])
        for i, name in enumerate(s.joint_names):
            np.testing.assert_allclose(frames[t, i] @ s.design.placement(name), data.oMi[i + 1].homogeneous, atol=1e-12)


# ------------------------------------------------------------- derivatives
DERIVATIVE_CASES = {
    "random n=1": lambda: random_scenario(1, seed=21),
    "random n=3": lambda: random_scenario(3, seed=22),
    "random n=7": lambda: random_scenario(7, seed=23),
    "random n=4 fixed base no tip": lambda: random_scenario(4, seed=24, moving_base=False, tip=False),
    "ur5": lambda: robot_scenario("ur5", "tool0"),
    "laikago leg": lambda: robot_scenario("laikago", "FR_foot"),
}


@pytest.mark.parametrize("case", sorted(DERIVATIVE_CASES))
def test_jacobians_match_finite_differences(case):
    """Every block (eta, q, dq, ddq) of d tau and d base_wrench matches central differences of pin.rnea (rel. 1e-6)."""
    s = DERIVATIVE_CASES[case]()
    tau_fd, base_fd = reference_jacobians(s)
    n = s.q.shape[1]
    blocks = {"eta": slice(0, 6 * n), "q": slice(6 * n, 7 * n), "dq": slice(7 * n, 8 * n), "ddq": slice(8 * n, 9 * n)}
    tau_scale, base_scale = np.abs(tau_fd).max(), np.abs(base_fd).max()
    for method in METHODS:
        out = s.derivatives(method)
        for name, cols in blocks.items():
            assert_jacobian_close(
                out.jacobian[:, :, cols], tau_fd[:, :, cols], FD_RTOL, f"{method} d tau/d {name}", tau_scale
            )
            assert_jacobian_close(
                out.base_wrench_jacobian[:, :, cols], base_fd[:, :, cols], FD_RTOL, f"{method} d base/d {name}",
                base_scale,
            )


@pytest.mark.parametrize("case", ["random n=3", "laikago leg"])
def test_tip_jacobians_match_finite_differences(case):
    """d tau/d F_tip and d base_wrench/d F_tip match central differences of pin.rnea."""
    s = DERIVATIVE_CASES[case]()
    tau_fd, base_fd = reference_tip_jacobians(s)
    out = s.derivatives()
    assert_jacobian_close(out.tip_jacobian, tau_fd, FD_RTOL, "d tau/d F_tip")
    assert_jacobian_close(out.base_wrench_tip_jacobian, base_fd, FD_RTOL, "d base/d F_tip")


def test_methods_agree():
    """The closed form and the link-frame recursion give the same outputs to rounding."""
    s = random_scenario(7, samples=6, seed=31)
    a, b = s.derivatives("closed_form"), s.derivatives("recursive")
    for field in a.__dataclass_fields__:
        x, y = getattr(a, field), getattr(b, field)
        np.testing.assert_allclose(x, y, rtol=0, atol=1e-12 * max(1.0, np.abs(y).max()), err_msg=field)


@pytest.mark.parametrize("method", METHODS)
def test_batched_equals_single_sample(method):
    """A batch of T samples gives the same numbers as T one-sample calls."""
    s = random_scenario(6, samples=5, seed=32)
    batch = s.derivatives(method)
    for t in range(5):
        one = serial_chain_derivatives(
            s.screws, s.inertias, s.q[t : t + 1], s.dq[t : t + 1], s.ddq[t : t + 1],
            s.base_acceleration[t], s.base_velocity[t], s.tip_wrench[t], method=method,
        )
        for field in batch.__dataclass_fields__:
            x, y = getattr(batch, field)[t], getattr(one, field)[0]
            np.testing.assert_allclose(x, y, rtol=0, atol=1e-14 * max(1.0, np.abs(y).max()), err_msg=field)


# -------------------------------------------------------------- regressors
def _dynamic_parameter_map(M: pin.SE3) -> np.ndarray:
    """10x10 matrix L with toDyn(M.actInv(I)) = L toDyn(I) (linear; fitted on 10 random bodies)."""
    rng = np.random.default_rng(0)
    basis = np.array([random_inertia(rng) for _ in range(10)]).T
    images = np.array([M.actInv(pin.Inertia.FromDynamicParameters(phi)).toDynamicParameters() for phi in basis.T]).T
    return images @ np.linalg.inv(basis)


def test_regressor_matches_pinocchio_joint_torque_regressor(ur5_model):
    """Y equals pin.computeJointTorqueRegressor of the rebuilt model mapped to base-frame parameters."""
    design, joint_inertias, _ = design_from_pinocchio_model(ur5_model, ["tool0"])
    names = design.chain("tool0")
    model = design.to_model(joint_inertias)
    data = model.createData()
    rng = np.random.default_rng(41)
    q, dq, ddq = rng.uniform(-2, 2, (3, 3, 6))
    phi = base_frame_inertias(design, joint_inertias, names)
    out = serial_chain_derivatives(design.screws(names), phi, q, dq, ddq, np.array([0, 0, 9.81, 0, 0, 0.0]))
    L = np.zeros((60, 60))
    for i, name in enumerate(names):
        L[10 * i : 10 * i + 10, 10 * i : 10 * i + 10] = _dynamic_parameter_map(pin.SE3(design.placement(name)))
    for t in range(3):
        Y_pin = pin.computeJointTorqueRegressor(model, data, q[t], dq[t], ddq[t])
        np.testing.assert_allclose(out.regressor[t], Y_pin @ L, rtol=0, atol=1e-9 * np.abs(Y_pin).max())


def test_regressors_reproduce_torques_and_base_wrench():
    """tau = Y Phi + dtau/dF F_tip and base_wrench = Y0 Phi + dF0/dF F_tip."""
    s = random_scenario(5, samples=4, seed=42)
    out = s.derivatives()
    phi = s.inertias.ravel()
    tau = out.regressor @ phi + (out.tip_jacobian @ s.tip_wrench[..., None])[..., 0]
    base = out.base_wrench_regressor @ phi + (out.base_wrench_tip_jacobian @ s.tip_wrench[..., None])[..., 0]
    np.testing.assert_allclose(tau, out.tau, rtol=0, atol=1e-12 * np.abs(out.tau).max())
    np.testing.assert_allclose(base, out.base_wrench, rtol=0, atol=1e-12 * np.abs(out.base_wrench).max())


def test_inertia_frame_conversions_round_trip():
    """joint_frame_inertias inverts base_frame_inertias; a zero inertia stays zero."""
    s = random_scenario(3, seed=43)
    phi = s.inertias.copy()
    phi[1] = 0.0
    back = base_frame_inertias(s.design, joint_frame_inertias(s.design, phi))
    np.testing.assert_allclose(back, phi, atol=1e-12)


def test_inertia_frame_conversions_follow_the_zero_mass_rule():
    """A massless link keeps its rotational inertia; a massless link with a first moment is refused."""
    s = random_scenario(3, seed=44)
    phi = s.inertias.copy()
    phi[1, :4] = 0.0  # no mass, no first moment, rotational inertia kept
    back = base_frame_inertias(s.design, joint_frame_inertias(s.design, phi))
    np.testing.assert_allclose(back, phi, atol=1e-12)
    phi[1, 2] = 0.1
    with pytest.raises(DesignError, match="body of joint 'joint1' has zero mass but a non-zero first moment"):
        joint_frame_inertias(s.design, phi)


# ------------------------------------------------------------------ CasADi
def _casadi_args(s: Scenario, t: int, eta=None):
    n = s.q.shape[1]
    return [
        s.screws.ravel(), s.inertias.ravel(), s.q[t], s.dq[t], s.ddq[t],
        s.base_acceleration[t], s.base_velocity[t], s.tip_wrench[t], np.zeros(6 * n) if eta is None else eta,
    ]


@pytest.mark.parametrize("n", [1, 3, 6])
def test_casadi_function_matches_numpy(n):
    """The CasADi SX inverse dynamics gives the numpy tau and base wrench."""
    s = random_scenario(n, seed=50 + n)
    f = casadi_chain_torque_function(n)
    out = s.derivatives()
    for t in range(s.q.shape[0]):
        tau, base = f(*_casadi_args(s, t))
        np.testing.assert_allclose(np.asarray(tau).ravel(), out.tau[t], rtol=0, atol=1e-11)
        np.testing.assert_allclose(np.asarray(base).ravel(), out.base_wrench[t], rtol=0, atol=1e-11)


@pytest.mark.parametrize("n", [2, 5])
def test_casadi_ad_jacobian_matches_analytic(n):
    """CasADi AD of tau and base wrench w.r.t. (eta, q, dq, ddq) equals the analytic Jacobians."""
    s = random_scenario(n, seed=60 + n)
    jac = casadi_chain_jacobian_function(n)
    out = s.derivatives()
    for t in range(s.q.shape[0]):
        _, _, J, J0 = (np.asarray(x) for x in jac(*_casadi_args(s, t)))
        np.testing.assert_allclose(J, out.jacobian[t], rtol=0, atol=1e-11 * np.abs(J).max())
        np.testing.assert_allclose(J0, out.base_wrench_jacobian[t], rtol=0, atol=1e-11 * np.abs(J0).max())


def test_casadi_eta_input_perturbs_screws():
    """At eta != 0 the CasADi function equals the numpy dynamics with screws Ad(exp(eta_i)) A_i."""
    s = random_scenario(3, seed=70)
    rng = np.random.default_rng(71)
    eta = rng.normal(size=18) * 0.5
    eta[6:12] *= 1e-5  # exercise the small-angle branch of exp
    screws = np.array([Ad(exp6(eta[6 * i : 6 * i + 6])) @ A for i, A in enumerate(s.screws)])
    tau, base = serial_chain_inverse_dynamics(
        screws, s.inertias, s.q, s.dq, s.ddq, s.base_acceleration, s.base_velocity, s.tip_wrench
    )
    f = casadi_chain_torque_function(3)
    for t in range(s.q.shape[0]):
        tau_c, base_c = f(*_casadi_args(s, t, eta))
        np.testing.assert_allclose(np.asarray(tau_c).ravel(), tau[t], rtol=0, atol=1e-10)
        np.testing.assert_allclose(np.asarray(base_c).ravel(), base[t], rtol=0, atol=1e-10)


def test_casadi_keyword_call_defaults_optional_inputs_to_zero():
    """Leaving eta, base_velocity and tip_wrench out of a keyword call means zero."""
    s = random_scenario(2, seed=72, moving_base=False, tip=False)
    f = casadi_chain_torque_function(2)
    res = f(screws=s.screws.ravel(), inertias=s.inertias.ravel(), q=s.q[0], dq=s.dq[0], ddq=s.ddq[0],
            base_acceleration=s.base_acceleration[0])
    np.testing.assert_allclose(np.asarray(res["tau"]).ravel(), s.derivatives().tau[0], atol=1e-11)
    assert isinstance(res["tau"], ca.DM)


# -------------------------------------------------------------- bad inputs
def _good_inputs(n=2, samples=5):
    s = random_scenario(n, samples=samples, seed=80)
    return dict(screws=s.screws, inertias=s.inertias, q=s.q, dq=s.dq, ddq=s.ddq,
                base_acceleration=s.base_acceleration[0])


@pytest.mark.parametrize(
    "change, match",
    [
        (dict(q=np.zeros((5, 3))), r"q has shape \(5, 3\) but screws imply n = 2"),
        (dict(q=np.zeros(2)), r"q has shape \(2,\): samples are rows, so one sample .* is shape \(1, 2\)"),
        (dict(q=np.full((5, 2), "0.1")), r"q must hold real numbers, got dtype <U3"),
        (dict(q=np.zeros((5, 2), dtype=complex)), r"q must hold real numbers, got dtype complex128"),
        (dict(screws=[["a"] * 6] * 2), r"screws must hold real numbers"),
        (dict(dq=np.zeros((4, 2))), r"dq has shape \(4, 2\) but q has 5 samples"),
        (dict(ddq=np.zeros((5, 1))), r"ddq has shape \(5, 1\) but screws imply n = 2"),
        (dict(inertias=np.zeros((3, 10))), r"inertias has shape \(3, 10\) but screws imply \(2, 10\)"),
        (dict(screws=np.zeros((2, 5))), r"screws has shape \(2, 5\) but must be \(n, 6\)"),
        (dict(screws=np.array([[0, 0, 0, 0, 0, 2.0], [0, 0, 0, 0, 0, 1.0]])), r"screws\[0\] has a rotational part of norm 2"),
        (dict(base_acceleration=np.zeros(5)), r"base_acceleration has shape \(5,\) but must be \(6,\) or \(5, 6\)"),
        (dict(base_velocity=np.zeros((4, 6))), r"base_velocity has shape \(4, 6\)"),
        (dict(tip_wrench=np.zeros((5, 3))), r"tip_wrench has shape \(5, 3\)"),
        (dict(dq=np.full((5, 2), np.nan)), r"dq holds NaN or inf"),
        (dict(tip_wrench=np.array([0, 0, np.inf, 0, 0, 0])), r"tip_wrench holds NaN or inf"),
    ],
)
def test_bad_inputs_raise_input_shape_error(change, match):
    """Mismatched shapes, NaN/inf and non-unit screw axes raise InputShapeError naming the argument."""
    inputs = _good_inputs()
    inputs.update(change)
    with pytest.raises(InputShapeError, match=match):
        serial_chain_derivatives(**inputs)
    with pytest.raises(InputShapeError, match=match):
        serial_chain_inverse_dynamics(**inputs)


def _with_inertia(row: int, phi) -> dict:
    inputs = _good_inputs()
    inertias = np.array(inputs["inertias"], dtype=float)
    inertias[row] = phi
    return dict(inputs, inertias=inertias)


@pytest.mark.parametrize(
    "change, match",
    [
        (lambda inputs: dict(inputs, screws=np.array([[0.0, 0, 0.5, 0, 0, 1.0], [0, 0, 0, 0, 0, 1.0]])),
         r"screws\[0\] \(joint 0\): linear part \[0\.0, 0\.0, 0\.5\] is not perpendicular to the axis"),
        (lambda inputs: _with_inertia(1, [-1.0, 0, 0, 0, 1, 0, 1, 0, 0, 1]),
         r"inertias\[1\] \(joint 1\): mass -1 kg is negative"),
        (lambda inputs: _with_inertia(0, [1.0, 0, 0, 0, -1, 0, 1, 0, 0, 1]),
         r"inertias\[0\] \(joint 0\): rotational inertia about the centre of mass is not positive semi-definite"),
        (lambda inputs: _with_inertia(0, [0.0, 0.1, 0, 0, 1, 0, 1, 0, 0, 1]),
         r"inertias\[0\] \(joint 0\): zero mass but a non-zero first moment"),
    ],
)
def test_unphysical_inputs_raise_input_value_error(change, match):
    """A screw whose linear part is not perpendicular to its axis, a negative mass, or an inertia that is not
    positive semi-definite about the centre of mass raise InputValueError naming the argument and the joint."""
    inputs = change(_good_inputs())
    with pytest.raises(InputValueError, match=match):
        serial_chain_derivatives(**inputs)
    with pytest.raises(InputValueError, match=match):
        serial_chain_inverse_dynamics(**inputs)
    assert issubclass(InputValueError, CodesignError) and issubclass(InputValueError, ValueError)


@pytest.mark.parametrize("method", METHODS)
def test_checked_bodies_give_the_same_dynamics(method):
    """chain_derivatives and chain_inverse_dynamics of ChainBodies.checked(screws, inertias) equal the
    serial_chain_* functions of the arrays, and the bodies hold the spatial inertia matrices."""
    s = random_scenario(4, samples=6, seed=81)
    bodies = ChainBodies.checked(s.screws, s.inertias)
    assert bodies.n_joints == 4
    np.testing.assert_array_equal(bodies.spatial_inertias, spatial_inertia_matrix(s.inertias))
    motion = (s.q, s.dq, s.ddq, s.base_acceleration, s.base_velocity, s.tip_wrench)
    _assert_same_outputs(chain_derivatives(bodies, *motion, method=method), s.derivatives(method), tol=0.0)
    for ours, reference in zip(chain_inverse_dynamics(bodies, *motion),
                               serial_chain_inverse_dynamics(s.screws, s.inertias, *motion)):
        np.testing.assert_array_equal(ours, reference)


@pytest.mark.parametrize(
    "change, error, match",
    [
        (dict(screws=np.zeros((2, 5))), InputShapeError, r"screws has shape \(2, 5\) but must be \(n, 6\)"),
        (dict(inertias=np.zeros((3, 10))), InputShapeError, r"inertias has shape \(3, 10\) but screws imply"),
        (dict(inertias=np.full((2, 10), np.nan)), InputShapeError, r"inertias holds NaN or inf"),
        (dict(inertias=[[-1.0, 0, 0, 0, 1, 0, 1, 0, 0, 1]] * 2), InputValueError,
         r"inertias\[0\] \(joint 0\): mass -1 kg is negative"),
    ],
)
def test_chain_bodies_check_like_the_dynamics(change, error, match):
    """ChainBodies.checked raises the errors (and messages) of serial_chain_derivatives for bad screws or
    inertias."""
    inputs = _good_inputs()
    inputs.update(change)
    with pytest.raises(error, match=match):
        ChainBodies.checked(inputs["screws"], inputs["inertias"])
    with pytest.raises(error, match=match):
        serial_chain_derivatives(**inputs)


def test_checked_bodies_still_check_the_motion():
    """The dynamics of checked bodies still refuse a motion that does not match them (InputShapeError naming
    it) and an unknown method (DynamicsError)."""
    inputs = _good_inputs()
    bodies = ChainBodies.checked(inputs["screws"], inputs["inertias"])
    with pytest.raises(InputShapeError, match=r"q has shape \(5, 3\) but screws imply n = 2"):
        chain_derivatives(bodies, np.zeros((5, 3)), inputs["dq"], inputs["ddq"], inputs["base_acceleration"])
    with pytest.raises(InputShapeError, match=r"dq holds NaN or inf"):
        chain_inverse_dynamics(bodies, inputs["q"], np.full((5, 2), np.nan), inputs["ddq"],
                               inputs["base_acceleration"])
    with pytest.raises(DynamicsError, match="method must be one of"):
        chain_derivatives(bodies, inputs["q"], inputs["dq"], inputs["ddq"], inputs["base_acceleration"],
                          method="fast")


def test_unknown_method_raises():
    """An unknown method name raises DynamicsError (a ValueError) listing the methods."""
    with pytest.raises(DynamicsError, match="method must be one of"):
        serial_chain_derivatives(**_good_inputs(), method="fast")
    assert issubclass(DynamicsError, CodesignError) and issubclass(DynamicsError, ValueError)


# ------------------------------------------------------------ compiled kernel
def _assert_same_outputs(a, b, tol=1e-12):
    for field in a.__dataclass_fields__:
        x, y = getattr(a, field), getattr(b, field)
        np.testing.assert_allclose(x, y, rtol=0, atol=tol * max(1.0, np.abs(y).max()), err_msg=field)


@pytest.mark.skipif(not compiled.available(), reason="the C kernels could not be built (no C compiler)")
@pytest.mark.parametrize("n", range(1, 13))
def test_compiled_kernel_equals_numpy_reference_on_random_chains(n):
    """The compiled kernel gives every output of the NumPy closed form to 1e-12 (relative to its largest entry)."""
    s = random_scenario(n, samples=5, seed=40 + n)
    _assert_same_outputs(s.derivatives("compiled"), s.derivatives("closed_form"))


@pytest.mark.skipif(not compiled.available(), reason="the C kernels could not be built (no C compiler)")
def test_compiled_kernel_equals_numpy_reference_on_ur5():
    """On the UR5 (example-robot-data) the compiled kernel equals the NumPy closed form to 1e-12."""
    s = robot_scenario("ur5", "tool0", samples=9, seed=3)
    _assert_same_outputs(s.derivatives("compiled"), s.derivatives("closed_form"))


@pytest.mark.skipif(not compiled.available(), reason="the C kernels could not be built (no C compiler)")
def test_compiled_inverse_dynamics_equals_numpy_reference():
    """The compiled torques-only kernel equals the NumPy closed form's torques and base wrench."""
    s = random_scenario(7, samples=6, seed=50)
    out = s.derivatives("closed_form")
    tau, base = compiled.chain_inverse_dynamics(
        s.screws, s.inertias, s.q, s.dq, s.ddq,
        s.base_acceleration, s.base_velocity, s.tip_wrench,
    )
    np.testing.assert_allclose(tau, out.tau, rtol=0, atol=1e-12 * np.abs(out.tau).max())
    np.testing.assert_allclose(base, out.base_wrench, rtol=0, atol=1e-12 * np.abs(out.base_wrench).max())


def _clearly_valid(inputs) -> bool:
    """The compiled value test on checked-shape copies of ``serial_chain_derivatives`` keyword inputs."""
    samples = np.shape(inputs["q"])[0]
    six = [np.ascontiguousarray(np.broadcast_to(np.asarray(inputs.get(k, np.zeros(6)), dtype=float), (samples, 6)))
           for k in ("base_acceleration", "base_velocity", "tip_wrench")]
    joint = [np.ascontiguousarray(inputs[k], dtype=float) for k in ("screws", "inertias", "q", "dq", "ddq")]
    return compiled.inputs_clearly_valid(*joint, *six, 1e-6)


@pytest.mark.skipif(not compiled.available(), reason="the C kernels could not be built (no C compiler)")
@pytest.mark.parametrize("n", [1, 6, 12])
def test_compiled_input_test_passes_valid_chains(n):
    """The compiled value test passes random physical chains and the UR5 (so the NumPy checks are skipped)."""
    s = random_scenario(n, samples=4, seed=60 + n)
    assert _clearly_valid(dict(screws=s.screws, inertias=s.inertias, q=s.q, dq=s.dq, ddq=s.ddq,
                               base_acceleration=s.base_acceleration, base_velocity=s.base_velocity,
                               tip_wrench=s.tip_wrench))
    u = robot_scenario("ur5", "tool0", samples=3, seed=3)
    assert _clearly_valid(dict(screws=u.screws, inertias=u.inertias, q=u.q, dq=u.dq, ddq=u.ddq,
                               base_acceleration=u.base_acceleration))


@pytest.mark.skipif(not compiled.available(), reason="the C kernels could not be built (no C compiler)")
@pytest.mark.parametrize(
    "change",
    [
        lambda inputs: dict(inputs, dq=np.full((5, 2), np.nan)),
        lambda inputs: dict(inputs, tip_wrench=np.array([0, 0, np.inf, 0, 0, 0])),
        lambda inputs: dict(inputs, screws=np.array([[0, 0, 0, 0, 0, 2.0], [0, 0, 0, 0, 0, 1.0]])),
        lambda inputs: dict(inputs, screws=np.array([[0.0, 0, 0.5, 0, 0, 1.0], [0, 0, 0, 0, 0, 1.0]])),
        lambda inputs: _with_inertia(1, [-1.0, 0, 0, 0, 1, 0, 1, 0, 0, 1]),
        lambda inputs: _with_inertia(0, [1.0, 0, 0, 0, -1, 0, 1, 0, 0, 1]),
        lambda inputs: _with_inertia(0, [0.0, 0.1, 0, 0, 1, 0, 1, 0, 0, 1]),
        lambda inputs: _with_inertia(0, [2.0, 0.2, 0, 0, 1, 0, 1, 0, 0, 0.015]),  # I_c zz = 0.015 - 0.02 < 0
    ],
)
def test_compiled_input_test_refuses_invalid_inputs(change):
    """NaN/inf, non-unit or non-perpendicular screws and unphysical inertias fail the compiled value test."""
    assert not _clearly_valid(change(_good_inputs()))


@pytest.mark.skipif(not compiled.available(), reason="the C kernels could not be built (no C compiler)")
def test_compiled_body_test_agrees_with_the_input_test():
    """bodies_clearly_valid (screws and inertias alone, ChainBodies.checked's fast path) passes random physical
    chains and refuses a non-unit axis, a non-perpendicular screw, a negative mass and an unphysical inertia."""
    for n in (1, 6, 12):
        s = random_scenario(n, samples=1, seed=70 + n)
        assert compiled.bodies_clearly_valid(s.screws, s.inertias, 1e-6)
    good = _good_inputs()
    bad = [
        (np.array([[0, 0, 0, 0, 0, 2.0], [0, 0, 0, 0, 0, 1.0]]), good["inertias"]),
        (np.array([[0.0, 0, 0.5, 0, 0, 1.0], [0, 0, 0, 0, 0, 1.0]]), good["inertias"]),
        (good["screws"], _with_inertia(1, [-1.0, 0, 0, 0, 1, 0, 1, 0, 0, 1])["inertias"]),
        (good["screws"], _with_inertia(0, [2.0, 0.2, 0, 0, 1, 0, 1, 0, 0, 0.015])["inertias"]),
        (good["screws"], np.full((2, 10), np.nan)),
    ]
    for screws, inertias in bad:
        assert not compiled.bodies_clearly_valid(screws, inertias, 1e-6)


def test_inputs_within_the_margin_get_the_numpy_checks():
    """An inertia whose smallest eigenvalue about the centre of mass is -0.7e-9 (inside the 1e-9 tolerance, outside
    the compiled test's half margin) fails the compiled test and is still accepted by the NumPy checks."""
    inputs = _with_inertia(0, [1.0, 0, 0, 0, -0.7e-9, 0, 1, 0, 0, 1])
    if compiled.available():
        assert not _clearly_valid(inputs)
    out = serial_chain_derivatives(**inputs)
    reference = serial_chain_derivatives(**inputs, method="closed_form")
    np.testing.assert_allclose(out.tau, reference.tau, rtol=0, atol=1e-12 * np.abs(reference.tau).max())


def test_auto_method_is_the_compiled_kernel_where_available():
    """``method="auto"`` resolves to the compiled kernel exactly when the C kernels are loaded."""
    assert auto_method() == ("compiled" if compiled.available() else "closed_form")
