"""
The one bridge from declared spec dataclasses to ROS 2 parameters.

Every ROS parameter of the package is a field of a frozen spec dataclass
(:func:`pma_epsmc.params.spec.param`), declared on a node under a prefix.  This
module turns those declarations into parameters with descriptors, reads them
back into validated dataclasses, and validates live changes atomically.

Usage in a node::

    params = Params(node)
    loop = params.declare("loop.", LoopConfig())       # declares loop.p_min, ...
    rig = params.declare("", RigParams())              # nested: plant.K0, valve.tau, ...
    params.start(check=my_cross_checks)                # after the last declare
    ...
    # at the top of every sample callback (between two samples):
    changed = params.take()                            # {key: new object} or {}

or, where several threads write outputs (the driver), ``start(check, apply=...)``
applies each accepted change at once instead.

API (kept small and stable; the driver node uses it too):

- :class:`Params` ``(node)``: ``declare(prefix, obj, key=None, read_only=False)
  -> obj``, ``get(key)``, ``start(check=None, apply=None)``, ``take() -> {key: obj}``.
- :func:`descriptor` ``(spec, name) -> ParameterDescriptor``.
- :func:`replace_values` ``(obj, values) -> obj``: a validated copy with
  (dotted) values applied, e.g. defaults from a shipped file.
- :func:`ros_values` ``(prefix, obj) -> {name: value}``: the parameters a
  declaration makes, as ROS holds them (for generated parameter files).

Naming: a spec field ``H`` declared with prefix ``"epsmc."`` is the parameter
``epsmc.H``; a field holding a nested spec dataclass (e.g. ``RigParams.plant``)
is declared recursively as ``plant.<field>``.  Tuples of numbers become
double-array parameters.  Types are static, as everywhere in ROS 2: a float
parameter takes ``30.0``, not ``30``.
"""

from __future__ import annotations

import dataclasses
import math
import threading
from typing import Any, Callable, Mapping, Optional, TypeVar

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.node import Node
from rclpy.parameter import Parameter

from pma_epsmc.params.spec import ParamSpec
from pma_epsmc.params.values import flatten, from_ros, is_number_tuple, replace_values, to_ros

T = TypeVar("T")

#: Largest magnitudes a ROS range can carry (an infinite bound means "unbounded").
_FLOAT_MAX = 1.7976931348623157e308
_INT_MAX = 2**63 - 1

#: Checks across groups before a change is accepted; raise ValueError to reject.
Check = Callable[[Mapping[str, Any]], None]
#: Takes the groups an accepted change changed (``{key: new object}``); must not raise.
Apply = Callable[[Mapping[str, Any]], None]


def descriptor(spec: ParamSpec, name: str) -> ParameterDescriptor:
    """Build the ROS descriptor of one declared field (description with unit, range, choices)."""
    text = spec.description or spec.name
    if spec.unit:
        text += f" [{spec.unit}]"
    desc = ParameterDescriptor(name=name, read_only=spec.read_only)
    if spec.choices:
        allowed = "one of: " + ", ".join(spec.choices)
        text += f" ({allowed})"
        desc.additional_constraints = allowed
    elif spec.type is float or is_number_tuple(spec.default):
        if math.isfinite(spec.lo) or math.isfinite(spec.hi):
            desc.floating_point_range = [
                FloatingPointRange(
                    from_value=max(float(spec.lo), -_FLOAT_MAX),
                    to_value=min(float(spec.hi), _FLOAT_MAX),
                    step=0.0,
                )
            ]
            if spec.type is not float:
                desc.additional_constraints = (
                    f"every element in [{spec.lo:g}, {spec.hi:g}]"
                )
    elif spec.type is int:
        if math.isfinite(spec.lo) or math.isfinite(spec.hi):
            desc.integer_range = [
                IntegerRange(
                    from_value=int(max(spec.lo, -_INT_MAX)),
                    to_value=int(min(spec.hi, _INT_MAX)),
                    step=1,
                )
            ]
    desc.description = text
    return desc


class Params:
    """
    Spec dataclasses declared as parameters on one node, with atomic live updates.

    Parameters
    ----------
    node:
        The node that owns the parameters.

    """

    def __init__(self, node: Node) -> None:
        self._node = node
        self._groups: dict[str, Any] = {}
        self._names: dict[str, tuple[str, str, ParamSpec]] = {}  # name -> key, prefix, spec
        self._pending: set[str] = set()
        self._check: Optional[Check] = None
        self._apply: Optional[Apply] = None
        self._lock = threading.Lock()

    def declare(
        self, prefix: str, obj: T, key: Optional[str] = None, read_only: bool = False
    ) -> T:
        """
        Declare every field of ``obj`` under ``prefix``; return it as read back.

        ``obj`` supplies the defaults (e.g. the dataclass defaults, or values
        from a shipped file); ``--ros-args -p``/``--params-file`` overrides
        win over them.  ``key`` names the group in :meth:`get`/:meth:`take`
        (default: the prefix; give one when two groups share a prefix).
        ``read_only`` makes every parameter of the group read-only.  Raises
        ValueError naming the parameter if an override has the wrong type or
        is outside its declaration.
        """
        key = prefix if key is None else key
        if key in self._groups:
            raise ValueError(f"parameter group {key!r} declared twice")
        read: dict[str, Any] = {}
        for name, (spec, value) in flatten(obj, prefix).items():
            if read_only:
                spec = dataclasses.replace(spec, read_only=True)
            try:
                param = self._node.declare_parameter(
                    name, to_ros(value), descriptor(spec, name)
                )
                read[name[len(prefix):]] = from_ros(spec, param.value)
            except Exception as exc:  # rclpy raises several unrelated types here
                raise ValueError(f"parameter {name}: {exc}") from exc
            self._names[name] = (key, prefix, spec)
        result = replace_values(obj, read)
        self._groups[key] = result
        return result

    def get(self, key: str) -> Any:
        """Return the current (last accepted) object of group ``key``."""
        with self._lock:
            return self._groups[key]

    def start(self, check: Optional[Check] = None, apply: Optional[Apply] = None) -> None:
        """
        Accept live changes from now on (call after the last :meth:`declare`).

        ``check(candidate)`` gets ``{key: object}`` for every group as it
        would be after the change, and raises ValueError to reject the batch
        (cross-group rules, e.g. that the law accepts its new gains).
        ``apply(changed)``, if given, gets the changed groups of each accepted
        batch before the change is reported accepted, one batch at a time and
        in order (for a node that writes from several threads, where waiting
        for the next :meth:`take` would leave a write between acceptance and
        the next sample on the old values).
        """
        self._check = check
        self._apply = apply
        self._node.add_on_set_parameters_callback(self._on_set)

    def take(self) -> dict[str, Any]:
        """
        ``{key: new object}`` of the groups changed since the last call (may be empty).

        Call it at the top of a sample callback, so that a change takes
        effect between two samples, never in the middle of one.  Nothing pending
        (the common case) is answered without the lock: a batch being accepted
        meanwhile is taken whole by the next call, as it would be had it taken
        the lock first.
        """
        if not self._pending:
            return {}
        with self._lock:
            changed = {p: self._groups[p] for p in self._pending}
            self._pending.clear()
        return changed

    def _refuse_loosening(self, name: str, value: Any) -> None:
        """Raise ValueError if setting ``name`` to ``value`` loosens a declared limit."""
        key, prefix, spec = self._names[name]
        if not spec.tighten:
            return
        obj = self._groups[key]
        for part in name[len(prefix):].split("."):
            obj = getattr(obj, part)
        why = spec.loosened(obj, value)
        if why:
            raise ValueError(f"{name}: {why}; restart the node to loosen it")

    def _on_set(self, parameters: list[Parameter]) -> SetParametersResult:
        """Validate a whole batch; accept all of it or none of it."""
        by_key: dict[str, dict[str, Any]] = {}
        try:
            for p in parameters:
                if p.name == "use_sim_time":
                    raise ValueError(
                        "use_sim_time is fixed while the node runs (its clock is every "
                        "watchdog's time base); restart the node with the new value"
                    )
                if p.name not in self._names:
                    continue  # not ours
                key, prefix, spec = self._names[p.name]
                by_key.setdefault(key, {})[p.name[len(prefix):]] = from_ros(spec, p.value)
            with self._lock:
                for p in parameters:
                    if p.name in self._names:
                        self._refuse_loosening(p.name, from_ros(self._names[p.name][2], p.value))
                candidate = dict(self._groups)
                for key, values in by_key.items():
                    candidate[key] = replace_values(candidate[key], values)
                if self._check is not None and by_key:
                    self._check(candidate)
                self._groups = candidate
                self._pending.update(by_key)
                if self._apply is not None and by_key:
                    self._apply({key: candidate[key] for key in by_key})
        except (ValueError, TypeError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)
