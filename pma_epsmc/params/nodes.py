"""
What each node of the package declares, in plain Python (no rclpy).

The nodes (:mod:`pma_epsmc.nodes`) declare these dataclasses as their
parameters; the generators of docs/parameters.md and of the shipped
``config/*.yaml`` read them here, without starting ROS.
"""

from __future__ import annotations

from dataclasses import dataclass
import re
from typing import Any, Mapping, Sequence

from pma_epsmc.control.allocation import AllocationSpec
from pma_epsmc.control.interaction import InteractionConfig
from pma_epsmc.control.laws import LoopConfig, REGISTRY
from pma_epsmc.control.model import PmaModel
from pma_epsmc.control.reference import (
    Chirp,
    Gait,
    KneeGait,
    MultiSine,
    Ramp,
    Reference,
    Sinusoid,
    Step,
    StepSequence,
)
from pma_epsmc.control.safety import SafetyConfig
from pma_epsmc.control.transmission import Transmission
from pma_epsmc.params.files import load_param_file, section
from pma_epsmc.params.shipped import CONTROLLER_NODE, GAINS_FILE, MODEL_FILE, resolve
from pma_epsmc.params.spec import param
from pma_epsmc.params.values import replace_values

#: Prefix of the antagonistic pair's parameters: :class:`PairSwitch` on the sim, the
#: controller and the driver, with the sim's :class:`~pma_epsmc.sim.pair.PairParams` and the
#: controller's :class:`~pma_epsmc.control.allocation.AllocationSpec` under it.
PAIR_PREFIX = "pair."


@dataclass(frozen=True)
class PairSwitch:
    """Whether the joint is an antagonistic pair: two muscles, two valves, one angle."""

    enabled: bool = param(
        False, read_only=True,
        description="antagonistic pair: two valves, commanded on pressure_command/agonist and "
        "pressure_command/antagonist (not pressure_command); the sim then simulates the pair "
        "of pair.* and publishes the angle [rad]",
    )


#: Prefix of the joint's transmission (:class:`Transmission`), declared alike by the sim,
#: the controller and the driver (whose ``DriverParams.joint`` is the same group).
JOINT_PREFIX = "joint."

# --- controller ----------------------------------------------------------------------


@dataclass(frozen=True)
class ControllerFiles:
    """Where the defaults come from (read first: they give the other parameters' defaults)."""

    model_file: str = param(
        "", read_only=True,
        description="model parameter file from pma-epsmc identify ('' = shipped identified model)",
    )
    gains_file: str = param(
        "", read_only=True,
        description="parameter file of default gains ('' = shipped gains, tuned over rig family)",
    )


@dataclass(frozen=True)
class ControllerNodeConfig:
    """Top-level parameters of the controller node (no prefix)."""

    controller: str = param(
        "epsmc", choices=REGISTRY.keys(),
        description="active control law; switching at run time is bumpless",
    )
    joint_name: str = param(
        "", read_only=True,
        description="joint to control in joint_state and joint_command ('' = the message's "
        "only joint)",
    )
    enable_on_start: bool = param(
        True, read_only=True, description="run the law as soon as samples arrive"
    )
    use_measured_velocity: bool = param(
        False, description="use joint_state velocity where the sample has one, not the observer"
    )
    reference_bandwidth_hz: float = param(
        2.0, 0.01, 100.0, "smoothing of set-points that come as positions only", "Hz",
        read_only=True,
    )
    reference_horizon: float = param(
        0.1, 0.0, 10.0, "longest extrapolation of a streamed set-point with derivatives; a"
        " position-only stream silent for longer (and for three of its intervals) holds its"
        " last set-point", "s",
        read_only=True,
    )
    reference_timeout: float = param(
        0.0, 0.0, 3600.0,
        "no fresh reference for this long: hold the set-point at rest where it is, as "
        "JointTrajectoryController's cmd_timeout (0 = off)", "s",
    )
    state_decimation: int = param(1, 1, 100000, "publish ~/state every N samples")
    diagnostics_period: float = param(
        1.0, 0.05, 60.0, "period of /diagnostics", "s", read_only=True
    )


def shipped_defaults(gains_file: str) -> dict[str, Any]:
    """Return the default parameter values from the gains file (or the shipped one)."""
    return load_param_file(resolve(gains_file, GAINS_FILE), CONTROLLER_NODE)


def load_model(model_file: str) -> tuple[PmaModel, str]:
    """Return the model of ``model_file`` (or the shipped one) and its path; missing: an error."""
    path = resolve(model_file, MODEL_FILE)
    return PmaModel.load(path), str(path)


#: Groups whose defaults come from the files (``model_file``, ``gains_file``), not the code.
FILE_GROUPS = ("model.", *REGISTRY)


def parameter_groups(files: ControllerFiles) -> tuple[list[tuple[str, Any, str]], str]:
    """
    ``[(prefix, defaults, key)]`` the node declares after ``files``, and the model's source.

    Defaults are the declared ones with the gains file's values over them;
    the model is the one in the model file.  Raises ValueError on an unknown
    section or an invalid value in the files.
    """
    defaults = shipped_defaults(files.gains_file)
    sections = ("loop", "safety", "model", "interaction", *REGISTRY)
    unknown = {k for k, v in defaults.items() if isinstance(v, Mapping)} - set(sections)
    if unknown:
        raise ValueError(f"gains file: unknown section(s) {sorted(unknown)}")
    scalars = {k: v for k, v in defaults.items() if not isinstance(v, Mapping)}
    model, source = load_model(files.model_file)
    groups = [
        ("", replace_values(ControllerNodeConfig(), scalars), "node"),
        ("loop.", replace_values(LoopConfig(), section(defaults, "loop")), "loop."),
        ("safety.", replace_values(SafetyConfig(), section(defaults, "safety")), "safety."),
        ("model.", replace_values(model, section(defaults, "model")), "model."),
        (JOINT_PREFIX, Transmission(), "joint"),
        ("interaction.", replace_values(InteractionConfig(), section(defaults, "interaction")),
         "interaction."),
        (PAIR_PREFIX, PairSwitch(), "pair_switch"),
        (PAIR_PREFIX, AllocationSpec(), "pair"),
    ]
    groups += [
        (f"{name}.", replace_values(cls.Gains(), section(defaults, name)), name)
        for name, cls in REGISTRY.items()
    ]
    return groups, source


# --- sim -----------------------------------------------------------------------------


@dataclass(frozen=True)
class SimNodeConfig:
    """Top-level parameters of the sim node (no prefix); the rig's are ``plant.*`` etc."""

    rig_file: str = param(
        "", read_only=True,
        description="RigParams parameter file ('' = the shipped config/rig_nominal.yaml)",
    )
    lockstep: bool = param(
        False, read_only=True,
        description="one plant step per answered sample, stamped with sim time on /clock",
    )
    joint_name: str = param("muscle", read_only=True, description="joint name in joint_state")
    resend_period: float = param(
        0.1, 1e-3, 10.0, "lockstep: publish the pending sample again after this silence", "s",
        read_only=True,
    )
    external_force: float = param(
        0.0, -1e4, 1e4, "external force on the muscle, positive toward contraction", "N"
    )
    hold: bool = param(False, description="hold the joint rigidly where it is (a patient)")
    patient_torque: float = param(
        0.0, -1e3, 1e3,
        "antagonistic pair (pair.enabled): the patient's torque on the joint, positive towards "
        "flexion (external_force and hold are the single muscle's)", "N m",
    )
    diagnostics_period: float = param(
        1.0, 0.05, 60.0, "period of /diagnostics", "s", read_only=True
    )


# --- reference -----------------------------------------------------------------------

#: kind -> reference class; its declared fields are the parameter group ``<kind>.*``.
KINDS: dict[str, type[Reference]] = {
    "sinusoid": Sinusoid,
    "step": Step,
    "ramp": Ramp,
    "chirp": Chirp,
    "multisine": MultiSine,
    "steps": StepSequence,
    "gait": Gait,
    "knee_gait": KneeGait,
}


@dataclass(frozen=True)
class ReferenceNodeConfig:
    """Top-level parameters of the reference node (no prefix)."""

    kind: str = param("sinusoid", choices=tuple(KINDS), description="which reference")
    mode: str = param(
        "stream", choices=("stream", "trajectory"), read_only=True,
        description="stream points on reference, or windows on reference_trajectory",
    )
    rate_hz: float = param(
        100.0, 0.1, 10000.0, "points per second (stream) or knots per second (trajectory)",
        "Hz", read_only=True,
    )
    horizon: float = param(
        2.0, 0.01, 3600.0, "trajectory mode: length of each published window", "s",
        read_only=True,
    )


# --- several joints in one process -----------------------------------------------------

#: A ROS name token: what one joint's namespace may be.
_TOKEN = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


@dataclass(frozen=True)
class JointsConfig:
    """Parameters of a process that hosts several joints (``multi_controller``, ``multi_sim``)."""

    joints: tuple[str, ...] = param(
        ("hip", "knee"), read_only=True,
        description="the joints this process hosts: one node per joint, in namespace "
        "<process namespace>/<joint>, its parameters under that name in the parameter files",
    )


def joint_namespaces(base: str, joints: Sequence[str]) -> list[str]:
    """
    Return the namespace of each joint: ``<base>/<joint>``; raise ValueError on a bad list.

    A joint is one ROS name token (letters, digits, underscores; not a digit
    first), named once: two joints in one namespace would share every topic.
    """
    if not joints:
        raise ValueError("joints: no joint given")
    bad = [j for j in joints if not _TOKEN.fullmatch(j)]
    if bad:
        raise ValueError(f"joints: {bad} not ROS name tokens (letters, digits, underscores)")
    twice = sorted({j for j in joints if list(joints).count(j) > 1})
    if twice:
        raise ValueError(f"joints: {twice} given more than once")
    root = base.rstrip("/")
    return [f"{root}/{j}" for j in joints]
