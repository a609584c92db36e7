"""
Several joints in one process: ``multi_controller`` and ``multi_sim``.

As a ROS composition container does, one process holds one node per joint,
all spun by one executor (:func:`pma_epsmc.nodes.common.main_for`): the
joints of ``joints`` (default ``[hip, knee]``), each the package's single-joint
node (:class:`~pma_epsmc.nodes.controller_node.ControllerNode`,
:class:`~pma_epsmc.nodes.sim_node.SimNode`) in namespace
``<process namespace>/<joint>``, under its usual name (``controller``,
``sim``).  So ``/hip/controller`` is the same node, with the same topics,
services and parameters, as ``ros2 run pma_epsmc controller --ros-args -r
__ns:=/hip`` would start.

The process's own node (named after the executable, e.g. ``/multi_controller``)
declares ``joints``; its namespace (``-r __ns:=/left_leg``, a launch file's
``namespace``) is the joints' base.  A joint node is pinned to its namespace
and name by remaps of its own, which rcl applies before the process's global
ones, while the process's parameter files and ``-p`` overrides reach every
node as usual: each joint's parameters sit in the same file under its
fully qualified name (``/**/hip/controller: ros__parameters: ...``,
config/leg.yaml).

``multi_sim`` staggers its joints: joint ``i`` of ``n`` samples ``i/n`` of a
period after the others (:func:`staggered`), so that no joint's sample waits
behind another's, in the sim's process or in the controller's.
"""

from __future__ import annotations

from typing import Any, Callable, Optional, Sequence

from rclpy.context import Context
from rclpy.node import Node

from pma_epsmc.nodes import controller_node, sim_node
from pma_epsmc.nodes.common import main_for
from pma_epsmc.nodes.params import Params
from pma_epsmc.params.nodes import joint_namespaces, JointsConfig


def staggered(index: int, count: int) -> dict[str, Any]:
    """
    Return a sim joint's own arguments: joint ``index`` of ``count`` samples at ``index/count``.

    So no joint's sample waits behind another's, neither for the sim's GIL nor
    in the controller's executor: with two joints, aligned instants gave a
    stamp-to-command p50 of 0.43-0.51 ms and staggered ones 0.35-0.40
    (BENCHMARKS.md, section 13).
    """
    return {"phase": index / count}


def unstaggered(index: int, count: int) -> dict[str, Any]:
    """Return a joint's own arguments: none (a controller answers whenever its sample comes)."""
    return {}


#: The hosting executables: name -> (the node class of a joint, its node name, each
#: joint's own arguments from its index and the number of joints).
HOSTS: dict[str, tuple[Callable[..., Node], str, Callable[[int, int], dict[str, Any]]]] = {
    "multi_controller": (controller_node.ControllerNode, controller_node.NODE_NAME,
                         unstaggered),
    "multi_sim": (sim_node.SimNode, sim_node.NODE_NAME, staggered),
}


class JointHost(Node):
    """The process's own node: declares ``joints``; its namespace is the joints' base."""

    def __init__(self, name: str, **kwargs: Any) -> None:
        super().__init__(name, **kwargs)
        params = Params(self)
        self.cfg: JointsConfig = params.declare("", JointsConfig(), key="node")
        params.start()
        #: Namespace of each joint, in the order of ``joints``.
        self.namespaces = joint_namespaces(self.get_namespace(), self.cfg.joints)


def pinned(namespace: str, name: str) -> list[str]:
    """Node-local arguments that keep a joint's node at ``namespace/name`` whatever the remaps."""
    return ["--ros-args", "-r", f"__ns:={namespace}", "-r", f"__node:={name}"]


def build(host: str, joint: Callable[..., Node], joint_node: str,
          context: Optional[Context] = None,
          own: Callable[[int, int], dict[str, Any]] = unstaggered) -> list[Node]:
    """
    Return the host node ``host`` and one ``joint`` node per joint, in that order.

    All on ``context`` (rclpy's default if None); joint ``i`` of ``n`` also
    gets the arguments ``own(i, n)``.

    A joint that fails to build (a bad parameter) destroys the nodes built
    before it and raises, so no half-built leg runs; a ValueError then names
    the joint's node. Each joint's controller knows the others (``peers``): its
    watchdog's wait for a due vent keeps answering them.
    """
    nodes: list[Node] = [JointHost(host, context=context)]
    try:
        namespaces = nodes[0].namespaces
        for i, ns in enumerate(namespaces):
            try:
                nodes.append(joint(node_name=joint_node, cli_args=pinned(ns, joint_node),
                                   context=context, **own(i, len(namespaces))))
            except ValueError as exc:
                raise ValueError(f"{ns}/{joint_node}: {exc}") from exc
    except BaseException:
        for node in reversed(nodes):
            node.destroy_node()
        raise
    for node in nodes[1:]:
        if isinstance(node, controller_node.ControllerNode):
            node.peers = [other for other in nodes[1:] if other is not node]
    return nodes


def main_of(host: str) -> Callable[[Optional[Sequence[str]]], int]:
    """Return the ``main(args)`` of the hosting executable ``host``."""
    joint, joint_node, own = HOSTS[host]

    def main(args: Optional[Sequence[str]] = None) -> int:
        return main_for(lambda: build(host, joint, joint_node, own=own), args)

    main.__doc__ = f"Console script ``{host}`` (``ros2 run pma_epsmc {host}``)."
    return main


#: Console script ``multi_controller``: one controller per joint in one process.
controller_main = main_of("multi_controller")
#: Console script ``multi_sim``: one simulated rig per joint in one process.
sim_main = main_of("multi_sim")
