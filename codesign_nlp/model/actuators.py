"""Joint actuators: a motor from the catalogue behind a gear of ratio N.

An actuator drives one or more joints (joints listed together share one gear
ratio, e.g. a left leg's joint and its mirror image). Per joint ``j`` with a
motor of torque constant ``k_t`` [N m/A], terminal resistance ``R`` [Ohm] and
rotor inertia ``J_m`` [kg m^2] behind a gear of ratio ``N`` (ideal,
lossless)::

    tau_j   = ID_j(q, dq, ddq) + N^2 J_m ddq_j     joint torque, rotor reflected as armature
    tau_m   = tau_j / N                            motor torque [N m]
    i       = tau_m / k_t                          motor current [A]
    P_J     = R i^2                                Joule losses [W]
    P_mech  = tau_j dq_j                           mechanical power at the joint [W]
    P_el    = P_J + P_mech                         electrical power of the motor [W]

(the reflected rotor inertia is the diagonal "armature" term of MuJoCo: the
rotor's gyroscopic coupling with the moving links is neglected). A gear ratio
is either fixed or a design variable with bounds; the design variables of the
gears form their own block of x after the frame variables
(:class:`ActuatorSet`).

The catalogue (:func:`motor_catalogue`) is ``codesign_nlp/data/motors.toml``:
approximate datasheet values of a few real motors.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from importlib import resources
from typing import Mapping, Sequence

import numpy as np

from codesign_nlp.exceptions import ProblemFileError

__all__ = [
    "Actuator",
    "ActuatorSet",
    "MOTOR_FIELDS",
    "Motor",
    "energy_figures",
    "motor_catalogue",
]

MOTOR_FIELDS = (
    "mass", "torque_constant", "resistance", "rotor_inertia", "peak_torque", "nominal_torque", "no_load_speed",
)
"""Numeric keys of a catalogue entry (all required, all > 0; units in :class:`Motor`)."""


@dataclass(frozen=True)
class Motor:
    """One catalogue motor (approximate datasheet values at nominal voltage).

    Attributes:
        name: Catalogue key.
        mass: Motor mass [kg] (not added to the design rule by itself).
        torque_constant: k_t [N m/A].
        resistance: Terminal resistance R [Ohm].
        rotor_inertia: J_m [kg m^2].
        peak_torque: Largest motor torque the peak-torque constraint allows [N m].
        nominal_torque: Max. continuous torque [N m] (reported).
        no_load_speed: [rad/s] (reported).
        source: The datasheet.
    """

    name: str
    mass: float
    torque_constant: float
    resistance: float
    rotor_inertia: float
    peak_torque: float
    nominal_torque: float
    no_load_speed: float
    source: str = ""


def motor_catalogue() -> dict[str, Motor]:
    """The shipped catalogue ``codesign_nlp/data/motors.toml``: name -> :class:`Motor`.

    Raises:
        ProblemFileError: an entry with a missing, non-numeric or non-positive
            field (names the file and the key).
    """
    path = resources.files("codesign_nlp") / "data" / "motors.toml"
    data = tomllib.loads(path.read_text(encoding="utf-8"))
    motors = {}
    for name, entry in data.items():
        values = {}
        for key in MOTOR_FIELDS:
            value = entry.get(key) if isinstance(entry, dict) else None
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0.0:
                raise ProblemFileError(f"{path}: {name}.{key} must be a number > 0, got {value!r}")
            values[key] = float(value)
        motors[name] = Motor(name=name, source=str(entry.get("source", "")), **values)
    return motors


@dataclass(frozen=True)
class Actuator:
    """``[[actuators]]``: one motor type and one gear ratio for the listed joints.

    Attributes:
        name: Names the gear-ratio design variable (and the metrics).
        joints: Joint names driven (each by its own motor of this type).
        motor: The :class:`Motor`.
        gear_ratio: Fixed ratio, or the initial value of the variable [-] (> 0).
        lower, upper: Bounds of the gear ratio as a design variable, or None
            (fixed ratio).
    """

    name: str
    joints: tuple[str, ...]
    motor: Motor
    gear_ratio: float
    lower: float | None = None
    upper: float | None = None

    @property
    def is_variable(self) -> bool:
        """True if the gear ratio is a design variable."""
        return self.lower is not None


class ActuatorSet:
    """The actuators of a design as arrays over its joints, and the gear-ratio block of x.

    Args:
        joint_names: The design's joints (:attr:`Design.joint_names` order).
        actuators: The :class:`Actuator` records (a joint in at most one).
        offset: Index in x of the first gear-ratio variable (after the frame
            design variables).

    Attributes:
        names: Names of the gear-ratio variables, in x order.
        lower, upper, initial: Their bounds and initial values [-].
        has_motor: (n_joints,) True where a joint has a motor.
        resistance, torque_constant, rotor_inertia, peak_torque, no_load_speed:
            (n_joints,) motor data (resistance 0, torque constant 1, inertia
            0, peak torque and speed inf where a joint has none).
        variable: (n_joints,) index of the joint's gear variable in the block,
            or -1 (fixed ratio or no motor).
        fixed_ratio: (n_joints,) the fixed ratio (1 where none).
    """

    def __init__(self, joint_names: Sequence[str], actuators: Sequence[Actuator], offset: int):
        self.joint_names = tuple(joint_names)
        self.actuators = tuple(actuators)
        self.offset = int(offset)
        n = len(self.joint_names)
        index = {name: i for i, name in enumerate(self.joint_names)}
        self.has_motor = np.zeros(n, dtype=bool)
        self.resistance = np.zeros(n)
        self.torque_constant = np.ones(n)
        self.rotor_inertia = np.zeros(n)
        self.peak_torque = np.full(n, np.inf)
        self.no_load_speed = np.full(n, np.inf)
        self.variable = np.full(n, -1, dtype=np.int64)
        self.fixed_ratio = np.ones(n)
        self.joint_actuator: dict[str, str] = {}
        names, lower, upper, initial = [], [], [], []
        for actuator in self.actuators:
            g = -1
            if actuator.is_variable:
                g = len(names)
                names.append(actuator.name)
                lower.append(actuator.lower)
                upper.append(actuator.upper)
                initial.append(actuator.gear_ratio)
            for joint in actuator.joints:
                j = index[joint]
                self.has_motor[j] = True
                self.resistance[j] = actuator.motor.resistance
                self.torque_constant[j] = actuator.motor.torque_constant
                self.rotor_inertia[j] = actuator.motor.rotor_inertia
                self.peak_torque[j] = actuator.motor.peak_torque
                self.no_load_speed[j] = actuator.motor.no_load_speed
                self.variable[j] = g
                self.fixed_ratio[j] = actuator.gear_ratio
                self.joint_actuator[joint] = actuator.name
        self.names = tuple(names)
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.asarray(upper, dtype=float)
        self.initial = np.asarray(initial, dtype=float)

    @property
    def n_variables(self) -> int:
        """Gear-ratio design variables."""
        return len(self.names)

    def gear_values(self, x: np.ndarray) -> np.ndarray:
        """The gear-ratio block of x (n_variables,) [-]."""
        return np.asarray(x)[self.offset : self.offset + self.n_variables]

    def ratios(self, x: np.ndarray) -> np.ndarray:
        """(n_joints,) gear ratio N of every joint at x [-] (1 where a joint has no motor)."""
        values = self.gear_values(x)
        out = self.fixed_ratio.copy()
        free = self.variable >= 0
        out[free] = values[self.variable[free]]
        return out

    def armature(self, x: np.ndarray) -> np.ndarray:
        """(n_joints,) reflected rotor inertia ``N^2 J_m`` [kg m^2] (MuJoCo's joint armature)."""
        return self.ratios(x) ** 2 * self.rotor_inertia

    def ratio_by_actuator(self, x: np.ndarray) -> dict[str, float]:
        """Actuator name -> its gear ratio at x [-]."""
        ratios = self.ratios(x)
        index = {name: i for i, name in enumerate(self.joint_names)}
        return {a.name: float(ratios[index[a.joints[0]]]) for a in self.actuators}


def energy_figures(tau: np.ndarray, dq: np.ndarray, ratios: np.ndarray, resistance: np.ndarray,
                   torque_constant: np.ndarray, has_motor: np.ndarray, weights: np.ndarray,
                   regeneration: float) -> dict[str, float]:
    """Energy figures of one chain's torques at quadrature points [J].

    Args:
        tau: (M, n) joint torques (armature included) [N m].
        dq: (M, n) joint velocities [rad/s].
        ratios, resistance, torque_constant: (n,) N [-], R [Ohm], k_t [N m/A].
        has_motor: (n,) joints counted.
        weights: (M,) quadrature weights [s].
        regeneration: Share ``eta`` of negative electrical power recovered [-].

    Returns:
        ``joule_j = sum_q w_q sum_j R (tau/(k_t N))^2``, ``positive_work_j =
        sum_q w_q sum_j max(0, tau_j dq_j)`` and ``electrical_j = sum_q w_q
        (max(P, 0) + eta min(P, 0))`` of the chain's electrical power ``P =
        sum_j (R i_j^2 + tau_j dq_j)`` (one supply per chain).
    """
    current = tau / (torque_constant * ratios)
    joule = np.where(has_motor, resistance * current**2, 0.0)
    mechanical = np.where(has_motor, tau * dq, 0.0)
    power = np.sum(joule + mechanical, axis=1)
    return {
        "joule_j": float(weights @ np.sum(joule, axis=1)),
        "positive_work_j": float(weights @ np.sum(np.maximum(mechanical, 0.0), axis=1)),
        "electrical_j": float(weights @ (np.maximum(power, 0.0) + regeneration * np.minimum(power, 0.0))),
    }
