"""Strength rows of tube links: the bending stress at a link's root within an allowable stress.

With the ``tube`` design rule (:mod:`codesign_nlp.model.tube`) and
``constraints.allowable_stress`` sigma_allow, every tube ``l`` (joint ``j``
-> child frame) gets, at every effort point q of every chain that holds
joint j, the row::

    g_ql = sigma_ql / sigma_allow = s_l tau_qj / sigma_allow  in [-1, 1],
    s_l  = c / I_area = r_o / (pi/4 (r_o^4 - r_i^4))        [m^-3]

Model: the bending moment at the tube's root is taken as the joint torque
``tau_qj`` (armature included with ``[[actuators]]``; gravity, inertia and the
foot forces of the planned motion are in it): the moment about the joint
axis that the tube must carry from its root to the rest of the subtree. It is
a bending moment when the joint axis is perpendicular to the tube (the legs
and arms here); the moments about the other two axes, which the joint's
bearings carry, the axial force and torsion are not included, and a joint
with several tubes checks each with the whole joint torque. The largest
stress of a tube is at its root (the moment of the subtree's loads decreases
towards the tip), so one row per tube and point bounds it everywhere along
the tube.

Derivatives (the joint torque's blocks from the dynamics: frame twists,
tube variables through ``Y dPhi/dp``, control points, stance forces, gear
ratios)::

    dg/d(.)  = s_l / sigma_allow  dtau_qj/d(.),
    dg/dp_k += tau_qj / sigma_allow  ds_l/dp_k   (the tube's r_o, t).

Curvature (:meth:`StrengthRows.hessian`): with multipliers ``lam``, the part
of ``d2/dx2 lam^T g`` that comes from the section factor::

    sum_r lam_r [ tau_r / sigma_allow  d2s_l/dp2  +  (a_r g_r^T + g_r a_r^T) ],
    a_r = ds_l/dp (at the columns of p),   g_r = dtau_qj/dx / sigma_allow,

the torques' own second derivatives left out (as Gauss-Newton leaves out the
objective's). The rows bind where a tube is as thin as the stress allows,
and their curvature in ``p`` (``s ~ 1 / (r_o^2 t)``) is what Newton steps in
the sections need: without it Ipopt creeps along the stress boundary.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
import scipy.sparse as sp

from codesign_nlp.model.design import Design
from codesign_nlp.model.tube import TubeRule
from codesign_nlp.nlp.base import ChainTranscription
from codesign_nlp.nlp.callbacks import FixedPattern

__all__ = [
    "StrengthBlocks",
    "StrengthRows",
]


@dataclass(frozen=True)
class StrengthBlocks:
    """The strength rows of one chain and their derivative blocks (module docstring).

    Attributes:
        rows: (M, n_l) stress ratios ``sigma / sigma_allow``.
        eta: (M, n_l, 6 nf + n_p) derivative w.r.t. the frame twists and the rule's variables (before
            ``E(xi)``).
        motion: (M, n_l, p1, n) derivative w.r.t. the control points of the window.
        force: (S, n_l, 3) derivative w.r.t. the stance forces, or None.
        gear: (M, n_l, n_gear) derivative w.r.t. the gear ratios.
    """

    rows: np.ndarray
    eta: np.ndarray
    motion: np.ndarray
    force: np.ndarray | None
    gear: np.ndarray


class StrengthRows:
    """The strength rows of an NLP (one block per chain, rows ordered point-major then tube).

    Args:
        rule: The tube rule (its links at the initial design fix the rows).
        design0: The initial design.
        allowable_stress: sigma_allow [Pa].
        tasks: The NLP's chains.
        windows: Per chain, the B-spline window ``(start, p1)`` at its effort points.
        n_design: Size of the design block of x (frames, rule variables, gears).
        n_variables: Size of x.

    Attributes:
        chain_links: Per chain, the indices (in ``rule.links``) of its tubes.
        chain_joints: Per chain, the position in the chain of each tube's root joint.
        names, lower, upper: Row names and bounds (-1, 1).
        pattern: The Jacobian's :class:`~codesign_nlp.nlp.callbacks.FixedPattern`.
    """

    def __init__(self, rule: TubeRule, design0: Design, allowable_stress: float,
                 tasks: Sequence[ChainTranscription], windows: Sequence[tuple[np.ndarray, int]], n_design: int,
                 n_variables: int, rule_offset: int = 0):
        self.allowable_stress = float(allowable_stress)
        self.rule_offset = int(rule_offset)
        self.n_variables = int(n_variables)
        self.tasks = list(tasks)
        links = rule.links(design0)
        self.link_labels = tuple(f"{link.joint}->{link.child}" for link in links)
        self.chain_links: list[np.ndarray] = []
        self.chain_joints: list[np.ndarray] = []
        for task in self.tasks:
            position = {name: i for i, name in enumerate(task.chain)}
            held = [l for l, link in enumerate(links) if link.joint in position]
            self.chain_links.append(np.asarray(held, dtype=np.int64))
            self.chain_joints.append(np.asarray([position[links[l].joint] for l in held], dtype=np.int64))
        n_rows = sum(t.n_effort_points * k.size for t, k in zip(self.tasks, self.chain_links))
        pattern = FixedPattern(n_rows, n_variables)
        self.names: list[str] = []
        row0 = 0
        for task, (start, p1), held in zip(self.tasks, windows, self.chain_links):
            M, n, nl = task.n_effort_points, task.n_joints, held.size
            if nl == 0:
                continue
            rows = row0 + np.arange(M * nl).reshape(M, nl)
            m_idx = start[:, None] + np.arange(p1)[None, :]
            motion_cols = task.offset + m_idx[:, :, None] * n + np.arange(n)[None, None, :]  # (M, p1, n)
            pattern.add(rows[:, :, None], np.arange(n_design)[None, None, :])
            pattern.add(rows[:, :, None, None], motion_cols[:, None, :, :])
            if task.has_contact:
                force_cols = task.force_offset + np.arange(task.n_forces).reshape(-1, 3)
                pattern.add(rows[task.stance_samples][:, :, None], force_cols[:, None, :])
            self.names += [f"stress_ratio[{task.label}][{q}].{self.link_labels[l]}" for q in range(M) for l in held]
            row0 += M * nl
        pattern.finish()
        self.pattern = pattern
        self.lower = -np.ones(n_rows)
        self.upper = np.ones(n_rows)
        self.row_links = np.concatenate(
            [np.tile(held, t.n_effort_points) for t, held in zip(self.tasks, self.chain_links)] or [np.zeros(0, int)]
        ).astype(np.int64)
        self._build_curvature_pattern(links)

    def _build_curvature_pattern(self, links) -> None:
        """The upper-triangle keys ``col * n + row`` of :meth:`hessian` (none without section variables)."""
        n = self.n_variables
        n_p = 1 + max([max(link.variables) for link in links], default=-1)
        self.n_parameters = n_p
        self.curvature_keys = np.zeros(0, dtype=np.int64)
        if n_p == 0 or self.n_rows == 0:
            return
        link_columns = np.zeros((len(links), n_p), dtype=bool)
        for l, link in enumerate(links):
            link_columns[l, [v for v in link.variables if v >= 0]] = True
        A = sp.csr_matrix(link_columns[self.row_links].astype(float))  # (rows, n_p): where a_r can be nonzero
        A = sp.hstack([sp.csr_matrix((self.n_rows, self.rule_offset)), A,
                       sp.csr_matrix((self.n_rows, n - self.rule_offset - n_p))]).tocsr()
        P = sp.csc_matrix((np.ones(self.pattern.nnz), self.pattern.indices, self.pattern.indptr),
                          shape=self.pattern.shape)
        block = sp.csr_matrix(np.ones((n_p, n_p)))
        pp = sp.block_diag([sp.csr_matrix((self.rule_offset, self.rule_offset)), block,
                            sp.csr_matrix((n - self.rule_offset - n_p, n - self.rule_offset - n_p))])
        structure = (abs(A.T) @ abs(P)).tocoo()
        full = (sp.csr_matrix((np.ones(structure.nnz), (structure.row, structure.col)), shape=(n, n))
                + sp.csr_matrix((np.ones(structure.nnz), (structure.col, structure.row)), shape=(n, n)) + pp).tocoo()
        upper = full.row <= full.col
        self.curvature_keys = np.unique(full.col[upper].astype(np.int64) * n + full.row[upper])
        self._A_pattern = A

    def hessian(self, ratios: np.ndarray, jacobian: sp.csc_matrix, factors: np.ndarray, d_factors: np.ndarray,
                h_factors: np.ndarray, lam: np.ndarray) -> np.ndarray:
        """Values at :attr:`curvature_keys` of the section part of ``d2/dx2 lam^T g`` (module docstring).

        Args:
            ratios: (n_rows,) the rows g = s tau / sigma_allow.
            jacobian: Their Jacobian (n_rows, n).
            factors, d_factors, h_factors: ``s``, ``ds/dp``, ``d2s/dp2`` of every tube.
            lam: (n_rows,) multipliers.
        """
        if self.curvature_keys.size == 0:
            return np.zeros(0)
        n, n_p, o = self.n_variables, self.n_parameters, self.rule_offset
        s_r = factors[self.row_links]  # (rows,)
        tau_r = ratios / s_r  # tau / sigma
        a = d_factors[self.row_links]  # (rows, n_p)
        A = sp.hstack([sp.csr_matrix((self.n_rows, o)), sp.csr_matrix(a),
                       sp.csr_matrix((self.n_rows, n - o - n_p))]).tocsr()
        G = sp.diags(1.0 / s_r) @ jacobian - sp.diags(tau_r / s_r) @ A  # dtau/dx / sigma per row
        C = (A.T @ sp.diags(lam) @ G).tocsr()
        pp = np.einsum("r,rab->ab", lam * tau_r, h_factors[self.row_links])
        H = (C + C.T).tolil()
        H[o : o + n_p, o : o + n_p] = H[o : o + n_p, o : o + n_p].toarray() + pp
        H = H.tocsr()
        rows, cols = self.curvature_keys % n, self.curvature_keys // n
        return np.asarray(H[rows, cols]).ravel()

    @property
    def n_rows(self) -> int:
        """Strength rows."""
        return self.lower.size

    def ratios(self, factors: np.ndarray, k: int, tau: np.ndarray) -> np.ndarray:
        """(M, n_l) ``s_l tau_qj / sigma_allow`` of chain k (factors: ``s`` of every tube, :meth:`TubeRule.bending_factors`)."""
        return tau[:, self.chain_joints[k]] * (factors[self.chain_links[k]] / self.allowable_stress)

    def blocks(self, factors: np.ndarray, d_factors: np.ndarray, k: int, tau: np.ndarray, eta: np.ndarray,
               motion: np.ndarray, force: np.ndarray | None, gear: np.ndarray | None) -> StrengthBlocks:
        """The rows of chain k and their blocks from the joint torques' unscaled blocks.

        Args:
            factors, d_factors: ``s`` (n_links,) and ``ds/dp`` (n_links, n_p) of every tube.
            k: The chain.
            tau: (M, n) joint torques [N m].
            eta: (M, n, 6 nf + n_p) d tau / d(frame twists, rule variables).
            motion: (M, n, p1, n) d tau / d control points.
            force: (S, n, 3) d tau / d stance forces, or None.
            gear: (M, n, n_gear) d tau / d gear ratios, or None (no gear variables).
        """
        held, joints = self.chain_links[k], self.chain_joints[k]
        g = factors[held] / self.allowable_stress  # (n_l,)
        n_p = d_factors.shape[1]
        d_eta = g[None, :, None] * eta[:, joints]
        if n_p:
            d_eta[:, :, eta.shape[2] - n_p :] += tau[:, joints, None] * (d_factors[held] / self.allowable_stress)[None]
        gear_block = (np.zeros(tau.shape[:1] + (held.size, 0)) if gear is None
                      else g[None, :, None] * gear[:, joints])
        return StrengthBlocks(
            tau[:, joints] * g, d_eta, g[None, :, None, None] * motion[:, joints],
            None if force is None else g[None, :, None] * force[:, joints], gear_block,
        )
