"""
Real rclpy + DDS for the node tests: a private context and domain, spun nodes, a probe.

Each test module picks its own ``ROS_DOMAIN_ID`` (10-29) and passes it to
:class:`Graph`; a graph is one rclpy context on that domain with a ``probe``
node that plays the rest of the system (publishes samples, references,
e-stops; records commands, states and ``/diagnostics``; calls services and
parameter services).  Nodes under test run on the production executor
(:func:`pma_epsmc.nodes.common.make_executor`) in their own threads.

Waiting is always for a condition, with a generous timeout: the machine is
shared and loaded, so no test depends on how fast anything runs.
"""

from __future__ import annotations

import gc
import os
import threading
import time
from typing import Any, Callable, Optional

from diagnostic_msgs.msg import DiagnosticArray
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import QoSProfile

from pma_epsmc.nodes.common import make_executor, spin_until, to_sec

#: Longest wait for a condition [s]; only reached when a test fails.
TIMEOUT = 20.0


def wait_for(cond: Callable[[], Any], what: str, timeout: float = TIMEOUT) -> Any:
    """Poll ``cond`` until it gives a true value (returned); fail after ``timeout``."""
    deadline = time.monotonic() + timeout
    while True:
        value = cond()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.002)


def settle(seconds: float = 0.3) -> None:
    """Let messages that should *not* arrive have their chance to (negative checks)."""
    time.sleep(seconds)


class Graph:
    """
    One rclpy context on ``domain_id``, nodes spun in threads, and a probe node.

    Its nodes run in the test process, beside pytest's heap (165 000 objects by
    test_node_reference in a full run): a full garbage collection of it holds
    every thread, the nodes' included, for 63 ms on an idle machine, longer
    with a core busy (a CI run saw a 122 ms gap in the commands of a controller
    there, its watchdog silent too: the whole process held).  So the heap is
    moved out of the collector's view while the graph lives, as the nodes'
    own processes do once built (``main_for``'s ``gc.freeze``).
    """

    def __init__(self, domain_id: int) -> None:
        gc.collect()
        gc.freeze()
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=domain_id)
        self._stop = threading.Event()
        self._executors: list[Any] = []
        self._threads: list[threading.Thread] = []
        self._nodes: list[Any] = []
        self.probe = rclpy.create_node("probe", context=self.ctx)
        self._nodes.append(self.probe)
        self.statuses = self.collect(DiagnosticArray, "/diagnostics", depth=1000)
        # the probe creates clients while spinning: the plain executor takes new entities
        self._spin(SingleThreadedExecutor(context=self.ctx), self.probe)

    # --- nodes under test ---------------------------------------------------------------

    def start(self, cls: type, namespace: str = "", args: Optional[list[str]] = None,
              **params: Any) -> Any:
        """Create node ``cls`` with parameter overrides ``params`` and spin it in a thread."""
        kwargs: dict[str, Any] = {
            "context": self.ctx,
            "parameter_overrides": [Parameter(k, value=v) for k, v in params.items()],
        }
        if namespace:
            kwargs["namespace"] = namespace
        if args is not None:
            kwargs["cli_args"] = args
        node = cls(**kwargs)
        self._nodes.append(node)
        self._spin(make_executor(self.ctx), node)
        return node

    def _spin(self, executor: Any, node: Any) -> None:
        executor.add_node(node)
        thread = threading.Thread(
            target=spin_until, args=(executor, self._stop, self.ctx), daemon=True
        )
        thread.start()
        self._executors.append(executor)
        self._threads.append(thread)

    def close(self) -> None:
        """Stop every spin, destroy the executors and nodes, shut the context down."""
        self._stop.set()
        for thread in self._threads:
            thread.join(timeout=10.0)
        for executor in self._executors:
            executor.shutdown()
        for node in self._nodes:
            node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)
        gc.unfreeze()

    # --- the probe ----------------------------------------------------------------------

    def publisher(self, msg_type: type, topic: str, qos: Any = 10) -> Any:
        """Create a probe publisher; default QoS as ``ros2 topic pub`` (reliable, depth 10)."""
        return self.probe.create_publisher(msg_type, topic, qos)

    def collect(self, msg_type: type, topic: str, depth: int = 10,
                qos: Optional[QoSProfile] = None) -> list[Any]:
        """Return a list that receives every message on ``topic`` from now on."""
        received: list[Any] = []
        self.probe.create_subscription(
            msg_type, topic, received.append, qos if qos is not None else depth
        )
        return received

    def collect_timed(self, msg_type: type, topic: str, depth: int = 10) -> list[Any]:
        """Return a list that receives ``(arrival time on the probe's steady clock, msg)``."""
        received: list[Any] = []
        self.probe.create_subscription(
            msg_type, topic, lambda m: received.append((time.monotonic(), m)), depth
        )
        return received

    def wait_matched(self, pub: Any, what: str, count: int = 1) -> None:
        """Wait until ``pub`` has ``count`` matched subscriptions (discovery done)."""
        wait_for(lambda: pub.get_subscription_count() >= count, f"{what} matched")

    def call(self, srv_type: type, name: str, request: Any) -> Any:
        """Call a service and wait for its response."""
        client = self.probe.create_client(srv_type, name)
        try:
            wait_for(client.service_is_ready, f"service {name}")
            future = client.call_async(request)
            wait_for(future.done, f"response of {name}")
            return future.result()
        finally:
            self.probe.destroy_client(client)

    def param_client(self, node: str) -> AsyncParameterClient:
        """Return a parameter client for the node with fully qualified name ``node``."""
        client = AsyncParameterClient(self.probe, node)
        wait_for(client.services_are_ready, f"parameter services of {node}")
        return client

    def set_params(self, node: str, atomic: bool = True, **values: Any) -> list[Any]:
        """Set parameters of ``node`` over its parameter service; return the results."""
        client = self.param_client(node)
        params = [Parameter(k, value=v) for k, v in values.items()]
        future = (client.set_parameters_atomically if atomic else client.set_parameters)(params)
        wait_for(future.done, f"set_parameters on {node}")
        response = future.result()
        return [response.result] if atomic else list(response.results)

    def get_params(self, node: str, *names: str) -> dict[str, Any]:
        """Get current values of parameters of ``node`` over its parameter service."""
        client = self.param_client(node)
        future = client.get_parameters(list(names))
        wait_for(future.done, f"get_parameters on {node}")
        values = future.result().values
        return {n: parameter_value_to_python(v) for n, v in zip(names, values)}

    def diag(self, node: str) -> Optional[dict[str, str]]:
        """Key values (plus ``level`` and ``message``) of the newest status of ``node``."""
        for array in reversed(list(self.statuses)):
            for status in array.status:
                if status.name.startswith(f"{node}: "):
                    values = {kv.key: kv.value for kv in status.values}
                    values["level"] = str(ord(status.level))
                    values["message"] = status.message
                    return values
        return None

    def wait_diag(self, node: str, cond: Callable[[dict[str, str]], bool], what: str
                  ) -> dict[str, str]:
        """Wait for a status of ``node`` that satisfies ``cond``; return its values."""
        def check() -> Optional[dict[str, str]]:
            values = self.diag(node)
            return values if values is not None and cond(values) else None
        return wait_for(check, what)


def read_steal() -> tuple[float, ...]:
    """Return each CPU's steal time so far [s] (/proc/stat: time the host ran something else)."""
    tick = 1.0 / os.sysconf("SC_CLK_TCK")
    with open("/proc/stat", encoding="ascii") as f:
        return tuple(int(line.split()[8]) * tick for line in f
                     if line.startswith("cpu") and line[3] != " ")


def stamp_of(msg: Any) -> float:
    """Return the header stamp of ``msg`` in seconds."""
    return to_sec(msg.header.stamp)


class Feed:
    """
    The probe as a position sensor: ``joint_state`` every ``period`` on the probe's clock.

    Published with default QoS (reliable, keep last 10: what ``ros2 topic pub``
    uses).  ``position`` may be changed at any time; ``running`` stops and
    resumes the stream; ``stamps`` holds the stamp of every sample sent.
    """

    def __init__(self, graph: Graph, position: float = 0.0, period: float = 0.002,
                 topic: str = "joint_state") -> None:
        from sensor_msgs.msg import JointState

        self._msg_type = JointState
        self.graph = graph
        self.position = position
        self.running = True
        self.stamps: list[float] = []
        self.pub = graph.publisher(JointState, topic)
        graph.probe.create_timer(period, self._tick)

    def _tick(self) -> None:
        if not self.running:
            return
        msg = self._msg_type(name=["muscle"], position=[self.position])
        msg.header.stamp = self.graph.probe.get_clock().now().to_msg()
        self.pub.publish(msg)
        self.stamps.append(stamp_of(msg))

    def stop(self) -> float:
        """Stop the stream; return the stamp of the last sample sent."""
        self.running = False
        settle(0.05)  # a tick in progress finishes
        return self.stamps[-1]
