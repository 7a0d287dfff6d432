"""Spinning a node until SIGINT or SIGTERM, with a clean exit (status 0) every time.

rclpy's own handlers chain to Python's, which raises ``KeyboardInterrupt`` wherever the main
thread happens to be; inside the conversion of a message being taken, pybind11 turns it into a
``RuntimeError`` and the node dies with status 1 (seen here under load, and reported for
joint_state_publisher on busy CI machines). So the nodes start rclpy without signal handlers and
install these: a signal only sets a flag, and the loop ends between two callbacks.

The executor is rclpy's ``EventsExecutor`` (C++): it hands each message to its callback without
rebuilding a wait set in Python for every one, which is most of what a lockstep period spent in
ROS (``benchmarks/ros_lockstep.py``). It has no guard conditions, so a signal cannot wake it;
the loop looks at the flag at least every ``STOP_POLL_S`` instead.
"""
from __future__ import annotations

import argparse
import signal
import sys
from collections.abc import Callable
from types import FrameType
from typing import TypeVar

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future
from rclpy.utilities import remove_ros_args

from snakebot_ros.cli.common import USER_ERRORS, UsageError, fail

NodeT = TypeVar('NodeT', bound=Node)

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
STOP_POLL_S = 0.1
"""Longest wait for a callback before the loop looks at the stop flag again. Seconds."""


class _StopRequest:
    """A signal handler that asks the spin loop to end."""

    def __init__(self) -> None:
        self.requested = False

    def __call__(self, signum: int, frame: FrameType | None) -> None:
        self.requested = True


def spin(node: Node, *, until: Future | None = None) -> None:
    """Handle ``node``'s callbacks until SIGINT or SIGTERM, an external shutdown, or ``until``
    is done."""
    stop = _StopRequest()
    # Left installed after the loop too: a second Ctrl-C must not break the clean-up either.
    for number in STOP_SIGNALS:
        signal.signal(number, stop)
    executor = EventsExecutor(context=node.context)
    executor.add_node(node)
    try:
        while (rclpy.ok(context=node.context) and not stop.requested
               and not (until is not None and until.done())):
            executor.spin_once(timeout_sec=STOP_POLL_S)
    finally:
        executor.shutdown()


def run_node(prog: str, argv: list[str] | None, parser: argparse.ArgumentParser,
             make_node: Callable[[argparse.Namespace], NodeT], *,
             until: Callable[[NodeT], Future | None] | None = None) -> None:
    """The ``main()`` of a node executable: parse options (ROS arguments left to rclpy), build
    the node (a user error ends with one line and status 2), spin it, shut down cleanly."""
    args = list(sys.argv if argv is None else [prog, *argv])
    options = parser.parse_args(remove_ros_args(args=args)[1:])
    # Signals are handled by spin, between callbacks (see the module docstring).
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = make_node(options)
    except (*USER_ERRORS, UsageError) as error:
        rclpy.try_shutdown()
        fail(prog, str(error))
    try:
        spin(node, until=until(node) if until is not None else None)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
