# SPDX-License-Identifier: BSD-3-Clause
"""Spinning a node until it is done or interrupted, safe against shutdown by a signal.

:func:`run_node` is the ``main()`` of a node process; :class:`BackgroundSpinner` spins a
helper node (a test probe, a benchmark's counter) in a thread beside a main thread that
publishes and waits.
"""

from __future__ import annotations

from collections.abc import Callable
import threading

import rclpy
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

__all__ = ['BackgroundSpinner', 'run_node', 'spin_until']


def spin_until(executor: Executor, done: Callable[[], bool], period: float = 0.1) -> None:
    """Spin ``executor`` until ``done()`` is true or the context is shut down.

    rclpy shuts the context down from its own SIGINT/SIGTERM handler, which can happen between
    the ``rclpy.ok()`` check and the wait inside ``spin_once``; the wait then fails with an
    RCLError about an invalid context. That is a shutdown, not an error: stop quietly.

    Args:
        executor: the executor with the node(s) added.
        done: returns true when the node has finished its work.
        period: longest wait of one ``spin_once`` [s].
    """
    context = executor.context
    while context.ok() and not done():
        try:
            executor.spin_once(timeout_sec=period)
        except RuntimeError:  # rclpy's RCLError subclasses RuntimeError
            if context.ok():
                raise
            return


def run_node(node: Node, done: Callable[[], bool] | None = None,
             executor: Executor | None = None) -> int:
    """Spin ``node`` until Ctrl-C or shutdown (or ``done()``), then destroy it; return 0.

    The Jazzy ``main()`` shape: a signal or an external shutdown ends the spin quietly, and
    the node is destroyed and rclpy shut down whatever happened.

    Args:
        node: the node, built on the default context.
        done: stop once this returns true (None: spin until interrupted).
        executor: spin with this executor (None: ``rclpy.spin``'s single-threaded one).
    """
    try:
        if executor is not None:
            executor.add_node(node)
            executor.spin()
        elif done is None:
            rclpy.spin(node)
        else:
            executor = SingleThreadedExecutor()
            executor.add_node(node)
            spin_until(executor, done)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


class BackgroundSpinner:
    """Spin a node on a single-threaded executor of its own, in a daemon thread.

    For a probe or a benchmark's counting node beside a main thread that publishes and
    waits: callbacks run in the spinner's thread. :meth:`stop` ends it; the node and its
    context stay the caller's to destroy.

    Args:
        node: the node, on any context (the executor takes the node's).
    """

    def __init__(self, node: Node) -> None:
        self.executor = SingleThreadedExecutor(context=node.context)
        self.executor.add_node(node)
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        try:
            self.executor.spin()
        except Exception:  # the context shut down under the executor
            pass

    def stop(self, timeout: float = 5.0) -> None:
        """Shut the executor down (waiting up to ``timeout`` s), then join the thread (2 x)."""
        self.executor.shutdown(timeout_sec=timeout)
        self._thread.join(timeout=2 * timeout)
