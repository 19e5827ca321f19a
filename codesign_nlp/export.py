"""Export designs as URDF (for Pinocchio, ROS, ...) and MJCF (for MuJoCo).

URDF layout of a design:

* link ``<base>`` (the base frame; with the base inertia if given);
* per joint frame ``J``: a ``revolute`` joint ``J`` about ``0 0 1`` from its
  parent link (nearest joint ancestor's link, or the base) to link
  ``J_link``, with ``<origin>`` = ``T_parent^-1 T_J`` (xyz [m], rpy [rad],
  fixed-axis roll-pitch-yaw as in the URDF spec), and an ``<inertial>`` block
  (centre of mass, mass, rotational inertia about the centre of mass, all in
  the joint frame); position limits ``+-POSITION_LIMIT`` and large effort and
  velocity limits, since a design carries none (a ``continuous`` joint would
  become a 2-coordinate joint in Pinocchio);
* per end-effector ``E``: a ``fixed`` joint ``E_fixed`` to a massless link
  ``E`` (so Pinocchio has a BODY frame named ``E`` at the end-effector).

Numbers are written in their shortest exact form (``repr``: exact round trip).
URDF parsers (urdfdom, used by Pinocchio) order sibling sub-trees by joint
name, so a loaded model may list the joints of a branching design in another
order than :attr:`Design.joint_names`; serial chains and name-sorted siblings
(e.g. FL, FR, RL, RR legs) keep it. Match joints by name.

MJCF is the :func:`~codesign_nlp.verify.mujoco_model.build_mujoco_spec` spec saved
with ``MjSpec.to_xml`` (written as specified, every number exact).

:func:`export_result_design` (``codesign export``) writes either design of a
solve folder, read through :func:`~codesign_nlp.results.store.load_result`,
with its design-rule inertias.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import pinocchio as pin

from codesign_nlp.exceptions import CodesignError, DesignError
from codesign_nlp.io import write_text_atomic
from codesign_nlp.model.design import Design
from codesign_nlp.results.store import DESIGN_LABELS, load_result
from codesign_nlp.verify.mujoco_model import build_mujoco_spec, compile_spec, relative_placement

__all__ = [
    "EFFORT_LIMIT",
    "EXPORT_FORMATS",
    "POSITION_LIMIT",
    "VELOCITY_LIMIT",
    "design_to_mjcf",
    "design_to_urdf",
    "export_result_design",
    "urdf_link_name",
]

POSITION_LIMIT = 1e6  # [rad] "no limit" for revolute joints
EFFORT_LIMIT = 1e6  # [N m]
VELOCITY_LIMIT = 1e6  # [rad/s]
EXPORT_FORMATS = {"urdf": "urdf", "mjcf": "xml"}  # format -> file extension


def _fmt(values) -> str:
    """Space-separated numbers, shortest exact form (``repr``), no ``-0``."""
    return " ".join(repr(float(x) + 0.0) for x in np.atleast_1d(values))


def urdf_link_name(design: Design, frame: str | None) -> str:
    """URDF link that carries a design frame (None: the base)."""
    if frame is None or frame == design.base_name:
        return design.base_name
    if design[frame].kind == "joint":
        return f"{frame}_link"
    return frame


def _check_unique_names(design: Design) -> None:
    """URDF link and joint names must be unique; derived names must not clash."""
    links = [urdf_link_name(design, name) for name in design.names]
    joints = list(design.joint_names) + [f"{ee}_fixed" for ee in design.end_effector_names]
    for kind, names in (("link", links), ("joint", joints)):
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise DesignError(f"URDF {kind} names {duplicates} would be defined twice; rename the design's frames")


def _add_origin(parent: ET.Element, T: np.ndarray) -> None:
    ET.SubElement(parent, "origin", xyz=_fmt(T[:3, 3]), rpy=_fmt(pin.rpy.matrixToRpy(T[:3, :3])))


def _add_inertial(link: ET.Element, inertia: pin.Inertia) -> None:
    inertial = ET.SubElement(link, "inertial")
    ET.SubElement(inertial, "origin", xyz=_fmt(inertia.lever), rpy="0 0 0")
    ET.SubElement(inertial, "mass", value=_fmt(inertia.mass))
    I = np.asarray(inertia.inertia)
    ET.SubElement(
        inertial,
        "inertia",
        ixx=_fmt(I[0, 0]),
        ixy=_fmt(I[0, 1]),
        ixz=_fmt(I[0, 2]),
        iyy=_fmt(I[1, 1]),
        iyz=_fmt(I[1, 2]),
        izz=_fmt(I[2, 2]),
    )


def _add_joint(robot: ET.Element, name: str, kind: str, parent: str, child: str, T: np.ndarray) -> ET.Element:
    joint = ET.SubElement(robot, "joint", name=name, type=kind)
    ET.SubElement(joint, "parent", link=parent)
    ET.SubElement(joint, "child", link=child)
    _add_origin(joint, T)
    return joint


def design_to_urdf(
    design: Design,
    joint_inertias: Mapping[str, pin.Inertia] | None = None,
    *,
    floating_base: bool = False,
    base_inertia: pin.Inertia | None = None,
    name: str = "robot",
) -> str:
    """URDF text of a design (layout in the module docstring).

    Args:
        design: The design.
        joint_inertias: joint name -> inertia in that joint's frame (missing
            joints get a massless link).
        floating_base: Only documents intent: URDF has no floating joint, so
            load with a free-flyer root (``pin.buildModelFromXML(text,
            pin.JointModelFreeFlyer())``). The base link's inertia is written
            either way when given.
        base_inertia: Inertia of the base link in the base frame.
        name: Robot name.

    Returns:
        The URDF document (UTF-8 text with an XML declaration).

    Raises:
        DesignError: inertias for frames that are not joints, or frame names
            whose derived URDF names clash.
    """
    del floating_base  # the root joint is chosen by the loader
    joint_inertias = dict(joint_inertias or {})
    unknown = set(joint_inertias) - set(design.joint_names)
    if unknown:
        raise DesignError(f"inertias given for frames that are not joints: {sorted(unknown)}")
    _check_unique_names(design)
    robot = ET.Element("robot", name=name)
    base_link = ET.SubElement(robot, "link", name=design.base_name)
    if base_inertia is not None:
        _add_inertial(base_link, base_inertia)
    for joint_name in design.joint_names:
        parent = design.parent_joint(joint_name)
        T = relative_placement(design, joint_name)
        joint = _add_joint(robot, joint_name, "revolute", urdf_link_name(design, parent), urdf_link_name(design, joint_name), T)
        ET.SubElement(joint, "axis", xyz="0 0 1")
        ET.SubElement(
            joint,
            "limit",
            lower=_fmt(-POSITION_LIMIT),
            upper=_fmt(POSITION_LIMIT),
            effort=_fmt(EFFORT_LIMIT),
            velocity=_fmt(VELOCITY_LIMIT),
        )
        link = ET.SubElement(robot, "link", name=urdf_link_name(design, joint_name))
        if joint_name in joint_inertias:
            _add_inertial(link, joint_inertias[joint_name])
    for ee in design.end_effector_names:
        parent = design.parent_joint(ee)
        _add_joint(robot, f"{ee}_fixed", "fixed", urdf_link_name(design, parent), ee, relative_placement(design, ee))
        ET.SubElement(robot, "link", name=ee)
    ET.indent(robot, space="  ")
    return ET.tostring(robot, encoding="unicode", xml_declaration=True) + "\n"


def design_to_mjcf(
    design: Design,
    joint_inertias: Mapping[str, pin.Inertia] | None = None,
    *,
    name: str = "robot",
    **spec_options: Any,
) -> str:
    """MJCF text of a design.

    Args:
        design: The design.
        joint_inertias: joint name -> inertia in that joint's frame.
        name: Model name.
        **spec_options: Further keyword arguments of
            :func:`~codesign_nlp.verify.mujoco_model.build_mujoco_spec`
            (``floating_base``, ``base_inertia``, ``gravity``, ``settings``,
            ``foot_radius``, ``floor``).

    The spec is compiled first, so a design MuJoCo rejects raises
    :class:`DesignError` here rather than when the file is loaded.
    """
    spec = build_mujoco_spec(design, joint_inertias, name=name, **spec_options)
    compile_spec(spec, design, floating_base=bool(spec_options.get("floating_base", False)))
    return spec.to_xml()


def export_result_design(
    result_dir: str | Path,
    fmt: str,
    design_label: str = "optimised",
    output: str | Path | None = None,
) -> Path:
    """Write one design of a solve, with its design-rule inertias, as URDF or MJCF.

    Args:
        result_dir: A ``codesign solve`` output folder (read with
            :func:`~codesign_nlp.results.store.load_result`).
        fmt: ``"urdf"`` or ``"mjcf"`` (:data:`EXPORT_FORMATS`).
        design_label: ``"initial"`` or ``"optimised"``.
        output: Destination file (default ``result_dir/design_<label>.urdf``
            or ``.xml``); its folder is created if missing.

    Returns:
        The written path (written atomically).

    Raises:
        CodesignError: an unknown format or design label, missing or invalid
            result files.
    """
    if fmt not in EXPORT_FORMATS:
        raise CodesignError(f"unknown export format '{fmt}' (expected one of {sorted(EXPORT_FORMATS)})")
    if design_label not in DESIGN_LABELS:
        raise CodesignError(f"unknown design '{design_label}' (expected one of {sorted(DESIGN_LABELS)})")
    loaded = load_result(result_dir)
    problem = loaded.problem
    design = loaded.designs[design_label]
    rule = loaded.design_rule(design_label)
    inertias = rule.joint_inertias(design)
    floating = problem.floating_base
    base_inertia = rule.base_body_inertia(design) if floating else None
    name = f"{problem.name}_{design_label}"
    if fmt == "urdf":
        text = design_to_urdf(design, inertias, floating_base=floating, base_inertia=base_inertia, name=name)
    else:
        text = design_to_mjcf(
            design, inertias, floating_base=floating, base_inertia=base_inertia, name=name,
            gravity=problem.gravity, floor=floating,
        )
    path = Path(output) if output is not None else loaded.directory / f"design_{design_label}.{EXPORT_FORMATS[fmt]}"
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_text_atomic(path, text)
