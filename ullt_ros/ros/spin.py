"""The ``main()`` shared by the package's nodes: init, spin, clean shutdown on Ctrl-C/SIGTERM."""
from __future__ import annotations

import functools
import os
import signal
import sys

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

from ullt_ros.formats import allocator


def make_executor():
    """rclpy's EventsExecutor (several times less overhead per message than the default
    executor at kHz rates), or the SingleThreadedExecutor with ULLT_EXECUTOR=single."""
    if os.environ.get("ULLT_EXECUTOR", "events") != "single":
        try:
            from rclpy.experimental import EventsExecutor
            return EventsExecutor()
        except ImportError:                     # pragma: no cover - older rclpy
            pass
    return SingleThreadedExecutor()


class _CtrlC:
    """Ctrl-C handled as SIGTERM is: no KeyboardInterrupt raised wherever the main thread is.

    Python's own SIGINT handler raises one at the next bytecode, now and then inside a
    subscription callback (about one Ctrl-C in eight on a streaming loads_node): the executor
    then logs it as a FATAL callback exception with a traceback, and the sample in hand is
    half processed (inside rclpy's deserializer it even comes out as a TypeError). This
    handler only notes the request; rclpy's handler, which runs before it, wakes the
    executor, and the spin loop stops between callbacks. A second Ctrl-C raises
    KeyboardInterrupt as usual (a shutdown that hangs)."""

    def __init__(self) -> None:
        self.requested = False

    def install(self) -> None:
        signal.signal(signal.SIGINT, self._handle)       # before rclpy.init, which chains it

    def _handle(self, signum, frame) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True


def quiet_at_shutdown(node, fn):
    """``fn`` as a callback of ``node`` that ends quietly, returning None, when it fails
    because the context was shut down under it: SIGINT/SIGTERM shut it down from rclpy's
    signal thread while the main thread may be inside a callback, whose next publish then
    raises "publisher's context is invalid" (the executor would log it as a FATAL callback
    exception with a traceback). Any other failure is raised as before. ``fn``'s signature
    is kept (rclpy reads it: a timer callback with a parameter gets a TimerInfo)."""
    @functools.wraps(fn)
    def callback(*args):
        try:
            return fn(*args)
        except Exception:
            if node.context.ok():
                raise
            return None
    return callback


def spin_node(factory, args=None) -> None:
    """Create the node with ``factory()`` and spin it until shutdown (SIGINT/SIGTERM) or until
    its ``done`` attribute becomes true; ``destroy_node`` always runs (it finalizes files).
    The allocator is tuned first (``allocator.tune``: flat resident memory over hours)."""
    allocator.tune()
    ctrl_c = _CtrlC()
    ctrl_c.install()
    rclpy.init(args=args)
    node = None
    try:
        try:
            node = factory()
        except (ValueError, RuntimeError, ParameterException) as exc:
            # a refused configuration: one line naming the reason, exit status 2
            name = os.path.basename(sys.argv[0]) or "node"
            print(f"{name}: error: {exc}".replace("\n", " "), file=sys.stderr, flush=True)
            raise SystemExit(2) from None
        executor = make_executor()
        executor.add_node(node)
        # spin_once in a loop: it returns on shutdown for every executor type
        while rclpy.ok() and not getattr(node, "done", False) and not ctrl_c.requested:
            try:
                executor.spin_once(timeout_sec=0.1)
            except Exception:
                if rclpy.ok():
                    raise
                break             # SIGTERM/SIGINT shut the context down inside a callback
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
