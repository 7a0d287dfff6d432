"""Spinning a node until SIGINT or SIGTERM, with a clean exit (status 0) every time.

rclpy's own handlers chain to Python's, which raises ``KeyboardInterrupt`` wherever the main
thread happens to be; inside the conversion of a message being taken, pybind11 turns it into a
``RuntimeError`` and the node dies with status 1 (seen here under load, and reported for
joint_state_publisher on busy CI machines). So the nodes start rclpy without signal handlers and
install these: a signal only sets a flag and wakes the executor, and the loop ends between two
callbacks.
"""
from __future__ import annotations

import signal
from types import FrameType

import rclpy
from rclpy.exceptions import InvalidHandle
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.task import Future

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class _StopRequest:
    """A signal handler that asks the spin loop to end."""

    def __init__(self, node: Node) -> None:
        self.requested = False
        # Triggering it wakes the executor from its wait, so the flag is seen at once.
        self._wake = node.create_guard_condition(lambda: None)

    def __call__(self, signum: int, frame: FrameType | None) -> None:
        self.requested = True
        try:
            self._wake.trigger()
        except InvalidHandle:  # the node is already gone: nothing left to wake
            pass


def spin(node: Node, *, until: Future | None = None) -> None:
    """Handle ``node``'s callbacks until SIGINT or SIGTERM, an external shutdown, or ``until``
    is done."""
    stop = _StopRequest(node)
    # Left installed after the loop too: a second Ctrl-C must not break the clean-up either.
    for number in STOP_SIGNALS:
        signal.signal(number, stop)
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    try:
        while (rclpy.ok(context=node.context) and not stop.requested
               and not (until is not None and until.done())):
            executor.spin_once()
    finally:
        executor.shutdown()
