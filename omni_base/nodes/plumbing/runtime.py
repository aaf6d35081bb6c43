"""Running a node safely: the Jazzy spin/shutdown idiom, and callbacks that cannot crash it.

``spin_node`` is the one ``main`` every executable shares: ``--help`` prints the node's usage and
starts nothing; Ctrl-C, SIGTERM (any number of them, at any moment) or an external shutdown ends
it quietly with exit code 0, and a configuration error found while the node is built is one fatal
log line (naming the parameter) and exit code 1, not a traceback.

``fail_safe`` wraps a callback. An exception escaping into the executor would end the node with
the wheels wherever they were; instead it is logged with its traceback, the node's
``_fail_safe()`` stops the motion, and the node carries on.
"""

from __future__ import annotations

import contextlib
import functools
import math
import sys
import time
import traceback
from collections.abc import Callable, Iterator
from typing import Any, TypeVar

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.logging import get_logger
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from omni_base.nodes.plumbing import shutdown
from omni_base.nodes.plumbing.usage import wants_help

F = TypeVar("F", bound=Callable[..., Any])
LOG_EVERY_S = 1.0
SPIN_TIMEOUT_S = 0.1  # longest a Ctrl-C waits to be seen if waking the executor failed
# What a bad params file raises while a node is built: rclpy's descriptor checks, and our own
# validation (ValueError, which DaqConfigError and the other config errors derive from).
CONFIG_ERRORS: tuple[type[Exception], ...] = (ValueError, ParameterException)


class NodeConfigError(ValueError):
    """A configuration error of one node, with the node's fully qualified name for the log."""

    def __init__(self, node_name: str, message: str) -> None:
        super().__init__(f"{node_name}: {message}")
        self.node_name = node_name


@contextlib.contextmanager
def naming_config_errors(
    node: Node, errors: tuple[type[Exception], ...] = CONFIG_ERRORS
) -> Iterator[None]:
    """Re-raise a configuration error found while ``node`` is built with the node's name."""
    try:
        yield
    except NodeConfigError:
        raise
    except errors as exc:
        raise NodeConfigError(node.get_fully_qualified_name(), str(exc)) from exc


def fail_safe(callback: F) -> F:
    """Decorate a node method used as a subscription, timer or service callback."""

    # Throttled per callback (rclpy's throttle is per call site, which all wrappers share): a
    # callback failing at 50 Hz logs once a second, and another one's failure still shows.
    last_logged_s = [-math.inf]

    @functools.wraps(callback)
    def guarded(self: Node, *args: Any) -> Any:
        try:
            return callback(self, *args)
        except Exception as exc:  # the executor would end the node: stop the robot instead
            now_s = time.monotonic()
            if now_s - last_logged_s[0] >= LOG_EVERY_S:
                last_logged_s[0] = now_s
                self.get_logger().error(
                    f"{callback.__name__} failed, motion stopped:\n{traceback.format_exc()}"
                )
            try:
                self._fail_safe()
            except Exception:
                self.get_logger().fatal(f"fail-safe stop failed:\n{traceback.format_exc()}")
            if len(args) == 2 and hasattr(args[1], "success"):  # service: report the failure
                args[1].success = False
                args[1].message = f"{type(exc).__name__}: {exc}"
                return args[1]
            return None

    return guarded  # type: ignore[return-value]


def spin_node(
    make_node: Callable[[], Node],
    args: list[str] | None = None,
    config_errors: tuple[type[Exception], ...] = CONFIG_ERRORS,
    usage: Callable[[], str] | None = None,
) -> None:
    """init, build the node, spin until Ctrl-C or shutdown, destroy, try_shutdown.

    ``-h``/``--help`` (outside ``--ros-args``) prints ``usage()`` and returns before anything
    starts (it must not start the node).

    ``config_errors`` raised while the node is built (a value out of its descriptor's range in
    the params file is rclpy's ParameterException; our own checks raise ValueError) end the
    program with one fatal line, under the node's name, and exit code 1.

    Ctrl-C and SIGTERM end the spin between two spins, never inside an rcl call: the signal
    handler (``shutdown``) only records the request and wakes the executor, the loop sees it and
    ends, and the session destroys the node and shuts rclpy down in that order; more signals
    during the teardown are absorbed (a terminal's Ctrl-C signals the whole process group and
    ``ros2 launch`` forwards another). rclpy's own handlers (Jazzy, src/rclpy/signal_handler.cpp)
    shut the contexts down from a separate thread while the main thread may be taking a message
    (1 Ctrl-C in 50 of the launched controller died of SIGSEGV), and a handler that raises
    KeyboardInterrupt lands wherever Python code runs, inside pybind11 conversions too: so
    neither is used. Any exception once the context is shut down is a shutdown race, not a
    fault, and ends the program as quietly as Ctrl-C does (exit code 0).
    """
    if usage is not None and wants_help(sys.argv if args is None else args):
        print(usage(), end="")
        return
    with ros_session(args) as executor:
        node = None
        try:
            node = make_node()
            executor.add_node(node)
            while rclpy.ok() and not shutdown.requested():
                executor.spin_once(timeout_sec=SPIN_TIMEOUT_S)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        except config_errors as exc:
            if node is not None:  # raised while spinning: a bug, not a configuration problem
                if not rclpy.ok():
                    return
                raise
            name = getattr(exc, "node_name", None) or getattr(make_node, "__name__", "omni_base")
            get_logger(name.strip("/").replace("/", ".")).fatal(str(exc))
            raise SystemExit(1) from exc
        except Exception:
            if rclpy.ok():
                raise


@contextlib.contextmanager
def ros_session(args: list[str] | None) -> Iterator[SingleThreadedExecutor]:
    """rclpy.init without its signal handlers, and the executor, built before any node (one
    built after Ctrl-C shut the context down prints an ``Executor.__del__`` traceback). At the
    end the executor is shut down, every node added to it destroyed and rclpy shut down, in that
    order, even when destroying a node raised. Shared by every node (spin_node)
    and tool (one_shot.run_tool)."""
    init_without_signal_handlers(args)
    executor = SingleThreadedExecutor()
    shutdown.set_wake(executor.wake)
    try:
        yield executor
    finally:
        shutdown.set_wake(None)
        nodes = executor.get_nodes()
        try:
            executor.shutdown(timeout_sec=1.0)
            for node in nodes:
                node.destroy_node()
        finally:
            rclpy.try_shutdown()


def init_without_signal_handlers(args: list[str] | None) -> None:
    """rclpy.init without rclpy's signal handlers; SIGINT and SIGTERM are recorded as a
    shutdown request (see spin_node for why)."""
    shutdown.install()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
