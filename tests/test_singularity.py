"""Singularity margins (codesign_nlp.nlp.singularity) and their rows in the NLP (codesign_nlp.nlp.tracking)."""

from __future__ import annotations

import warnings
from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest
import scipy.sparse as sp

from codesign_nlp.dynamics.chain import chain_frames
from codesign_nlp.nlp.robot import CodesignNLP
from codesign_nlp.nlp.singularity import (
    SINGULARITY_MEASURES,
    elementary_symmetric_casadi,
    gram_matrix,
    position_jacobians,
    singularity_measure,
)
from codesign_nlp.problem.load import load_problem, load_problem_text
from codesign_nlp.problem.spec import SINGULARITY_KINDS
from finite_differences import central_difference, directional_difference
from small_problems import SMALL_2R, write_small_2r

ROOT = Path(__file__).resolve().parents[1]
HELIX = ROOT / "problems" / "spatial_3r_helix.toml"


def _with_margin(text: str, kind: str, margin: float) -> str:
    """A problem text (without a [constraints] table) with ``[constraints.singularity]`` appended."""
    assert "[constraints" not in text
    return text + f'\n[constraints.singularity]\nkind = "{kind}"\nmargin = {margin}\n'


def _nlp(tmp_path, kind: str, margin: float = 0.3, text: str = SMALL_2R) -> CodesignNLP:
    return CodesignNLP(load_problem(write_small_2r(tmp_path, _with_margin(text, kind, margin))))


def _perturbed(nlp: CodesignNLP, seed: int) -> np.ndarray:
    x = nlp.initial_guess()
    return x + 0.01 * np.random.default_rng(seed).standard_normal(x.size)


# ------------------------------------------------------------ the measures
@pytest.mark.parametrize("r", [1, 2, 3, 4])
def test_elementary_symmetric_polynomials_match_the_eigenvalues(r):
    """e_k(A) by Newton's identities equals the k-th elementary symmetric polynomial of A's eigenvalues."""
    rng = np.random.default_rng(r)
    M = rng.standard_normal((r, r))
    A = M + M.T
    lam = np.linalg.eigvalsh(A)
    expected = np.poly(lam)[1:] * (-1.0) ** np.arange(1, r + 1)  # prod (t - l_i) = sum (-1)^k e_k t^(r-k)
    got = [float(e) for e in elementary_symmetric_casadi(ca.DM(A))]
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("shape", [(2, 2), (2, 3), (3, 2), (3, 3), (1, 4)])
def test_min_singular_value_rows_hold_exactly_when_sigma_min_clears_the_margin(shape):
    """Every row e_k(G - mu^2 I) >= 0 holds iff sigma_min(J) >= mu; det(G) >= mu^2 iff the manipulability >= mu."""
    rng = np.random.default_rng(sum(shape))
    for _ in range(100):
        J = rng.standard_normal(shape)
        sigma = np.linalg.svd(J, compute_uv=False)
        margin = float(rng.uniform(0.0, 1.5 * sigma.max()))
        rows, bounds, _ = SINGULARITY_MEASURES["min_singular_value"].rows(ca.DM(gram_matrix(J)), margin)
        holds = all(float(row) >= bound for row, bound in zip(rows, bounds))
        if abs(sigma.min() - margin) > 1e-9:
            assert holds == (sigma.min() >= margin)
        (row,), (bound,), _ = SINGULARITY_MEASURES["manipulability"].rows(ca.DM(gram_matrix(J)), margin)
        np.testing.assert_allclose(float(row), np.prod(sigma) ** 2, rtol=1e-10, atol=1e-12 * sigma.max() ** (2 * sigma.size))
        assert bound == margin**2
        assert singularity_measure("min_singular_value", J) == pytest.approx(sigma.min())
        assert singularity_measure("manipulability", J) == pytest.approx(np.prod(sigma))


def test_position_jacobians_match_pinocchio(tmp_path):
    """position_jacobians equals Pinocchio's LOCAL_WORLD_ALIGNED frame Jacobian (linear rows) of the tool."""
    problem = load_problem(HELIX)
    design = problem.build_design()
    frame = problem.tasks[0].end_effector
    chain = design.chain(frame)
    model = design.to_model()
    data = model.createData()
    q = np.random.default_rng(3).uniform(-2.0, 2.0, size=(5, len(chain)))
    screws = design.screws(chain)
    frames = chain_frames(screws, q)
    point = (frames[:, -1] @ np.append(design[frame].position, 1.0))[:, :3]
    got = position_jacobians(frames, screws, point)
    frame_id = model.getFrameId(frame)
    for k in range(q.shape[0]):
        expected = pin.computeFrameJacobian(model, data, q[k], frame_id, pin.LOCAL_WORLD_ALIGNED)[:3]
        np.testing.assert_allclose(got[k], expected, atol=1e-12)


# ------------------------------------------------------------ rows in the NLP
@pytest.mark.parametrize("kind", ["manipulability", "min_singular_value"])
def test_margin_rows_are_the_measure_of_the_tracked_jacobian(tmp_path, kind):
    """The margin rows equal det(J J^T) (or e_k(J J^T - mu^2 I)) of an independent numerical Jacobian."""
    margin = 0.3
    nlp = _nlp(tmp_path, kind, margin)
    x = _perturbed(nlp, 0)
    rows = nlp.constraints(x)[nlp.kinematic_rows.margin_rows].reshape(-1, 1 if kind == "manipulability" else 2)
    kinematic = nlp.constraints(x)[: nlp.kinematic_rows.n_rows]  # the reference expression; the solver's rows agree
    np.testing.assert_allclose(nlp.kinematic_rows.values(x), kinematic, rtol=1e-13, atol=1e-13)
    task = nlp.tasks[0]
    design = nlp.design(x)
    q = task.basis[0] @ nlp.control_points(x, task)
    points = (chain_frames(design.screws(task.chain), q)[:, -1] @ np.append(design["ee"].position, 1.0))[:, :3]
    J = np.stack([  # d p / d q by central differences of the numerical forward kinematics
        central_difference(lambda qq: (chain_frames(design.screws(task.chain), qq[None])[0, -1]
                                       @ np.append(design["ee"].position, 1.0))[:2], qj, 1e-6)
        for qj in q
    ])
    G = J @ J.transpose(0, 2, 1)
    if kind == "manipulability":
        expected = np.linalg.det(G)[:, None]
    else:
        A = G - margin**2 * np.eye(2)
        expected = np.stack([np.trace(A, axis1=1, axis2=2), np.linalg.det(A)], axis=1)
    assert points.shape[0] == rows.shape[0]
    np.testing.assert_allclose(rows, expected, rtol=1e-7, atol=1e-8)
    names = [n for n, m in zip(nlp.constraint_names, nlp.kinematic_rows.margin_rows) if m]
    assert names[0] == ("circle.singularity[0].manipulability" if kind == "manipulability"
                        else "circle.singularity[0].e1")


@pytest.mark.parametrize(("kind", "axes"), [("manipulability", '["x", "y"]'), ("min_singular_value", '["x", "y"]'),
                                            ("manipulability", '["x", "y", "z"]')])
def test_margin_jacobian_matches_finite_differences(tmp_path, kind, axes):
    """The margin rows' Jacobian w.r.t. design and control points matches central differences (3 tracked
    axes of a planar 2-R: J is 3 x 2 and the Gram matrix J^T J)."""
    text = SMALL_2R.replace('axes = ["x", "y"]', f"axes = {axes}")
    nlp = _nlp(tmp_path, kind, text=text)
    x = _perturbed(nlp, 1)
    rows = nlp.kinematic_rows.margin_rows
    J = nlp.constraint_jacobian(x).toarray()[: rows.size][rows]
    numeric = central_difference(lambda y: nlp.constraints(y)[: rows.size][rows], x, step=1e-6)
    assert np.abs(numeric[:, : nlp.n_design]).max() > 0.1  # the design moves the margin
    assert np.abs(J - numeric).max() <= 1e-7 * max(1.0, np.abs(numeric).max())


@pytest.mark.parametrize("kind", ["manipulability", "min_singular_value"])
def test_margin_rows_on_a_spatial_chain_with_band_points(kind):
    """On spatial_3r_helix (3 x 3 Jacobian, Gauss rule: rows at the samples and the band points), the margin
    rows' Jacobian matches central differences and their Hessian term matches differences of J^T lam."""
    text = _with_margin(HELIX.read_text(), kind, 0.05)
    nlp = CodesignNLP(load_problem_text(text, HELIX))
    task = nlp.tasks[0]
    rows = nlp.kinematic_rows.margin_rows
    per_point = 1 if kind == "manipulability" else 3
    assert rows.sum() == per_point * (len(task.times) + task.band_basis.shape[0])
    x = _perturbed(nlp, 2)
    n_rows = rows.size
    J = nlp.constraint_jacobian(x).toarray()[:n_rows]
    rng = np.random.default_rng(4)
    for v in rng.standard_normal((2, x.size)):  # directional derivatives of the margin rows
        numeric = directional_difference(lambda y: nlp.constraints(y)[:n_rows][rows], x, v, 1e-6)
        assert np.abs(J[rows] @ v - numeric).max() <= 1e-6 * max(1.0, np.abs(numeric).max())
    lam = np.zeros(nlp.constraint_lower.size)
    lam[:n_rows][rows] = rng.standard_normal(int(rows.sum()))
    n, keys = nlp.n_variables, nlp.kinematic_rows.keys
    H = sp.csc_matrix((nlp.kinematic_hessian_values(x, lam), (keys % n, keys // n)), shape=(n, n))
    H = H + sp.triu(H, 1).T
    for v in rng.standard_normal((2, x.size)):
        numeric = directional_difference(lambda y: nlp.constraint_jacobian(y).T @ lam, x, v, 1e-5)
        assert np.abs(H @ v - numeric).max() <= 1e-5 * max(1.0, np.abs(numeric).max())


def test_metrics_report_the_smallest_margin(tmp_path):
    """metrics() holds singularity_margin_min: the smallest measure over the samples of the constrained chains."""
    nlp = _nlp(tmp_path, "min_singular_value")
    x = _perturbed(nlp, 5)
    metrics = nlp.metrics(x)
    assert "singularity_margin_min" in nlp.metric_names
    assert metrics["singularity_margin_min"] == pytest.approx(nlp.singularity_margins(x, nlp.tasks[0]).min())
    assert "singularity_margin_min" not in CodesignNLP(load_problem(write_small_2r(tmp_path))).metric_names


def test_initial_fit_leaves_margin_rows_to_the_solver(tmp_path):
    """An initial design that violates the margin still gets a motion inside the tracking band, with no warning."""
    text = SMALL_2R.replace("n_control = 8", "n_control = 11")  # 8 cannot fit the band at all
    nlp = _nlp(tmp_path, "manipulability", margin=10.0, text=text)  # far above any 2-R of these link lengths
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        x = nlp.fit_inside_band(nlp.initial_guess())
    g = nlp.constraints(x)[: nlp.kinematic_rows.n_rows]
    track = ~nlp.kinematic_rows.margin_rows
    lower, upper = nlp.constraint_lower[: track.size], nlp.constraint_upper[: track.size]
    assert np.all((g[track] >= lower[track]) & (g[track] <= upper[track]))
    assert np.all(g[~track] < lower[~track])


def test_problem_file_kinds_are_the_registered_measures():
    """constraints.singularity.kind accepts exactly the measures the NLP knows."""
    assert SINGULARITY_KINDS == tuple(SINGULARITY_MEASURES)
