"""The ``main()`` shared by the package's nodes: init, spin, clean shutdown on Ctrl-C/SIGTERM."""
from __future__ import annotations

import functools
import os
import signal
import sys
import threading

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
    handler only notes the request. rclpy's handler, which runs before it, shuts the context
    down and wakes the executor, which ends the spin loop between callbacks; the flag ends
    it where rclpy's handler was not installed yet. A second Ctrl-C raises KeyboardInterrupt
    as usual (a shutdown that hangs). ``restore`` puts the previous handler back."""

    def __init__(self) -> None:
        self.requested = False
        self._previous: object = None

    def install(self) -> None:
        """Before rclpy.init, which chains its handler to this one (main thread only)."""
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.getsignal(signal.SIGINT)
            signal.signal(signal.SIGINT, self._handle)

    def restore(self) -> None:
        if self._previous is not None and signal.getsignal(signal.SIGINT) == self._handle:
            signal.signal(signal.SIGINT, self._previous)  # type: ignore[arg-type]
        self._previous = None

    def _handle(self, signum, frame) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True


def or_at_shutdown(node, default, fn, *args):
    """``fn(*args)``, or ``default`` when it fails once ``node``'s context is shut down:
    SIGINT/SIGTERM shut it down from rclpy's signal thread while the main thread may be
    inside a callback, whose next publish or graph query then raises "context is invalid".
    While the context is ok, every failure is raised as before; after, every Exception gives
    ``default`` (whatever its cause: the process is stopping)."""
    try:
        return fn(*args)
    except Exception:
        if node.context.ok():
            raise
        return default


def quiet_at_shutdown(node, fn):
    """``fn`` as a callback of ``node`` that ends quietly, returning None, when it fails once
    the context is shut down (``or_at_shutdown``; the executor would log the failure as a
    FATAL callback exception with a traceback). ``fn``'s signature is kept for rclpy to read
    (newer rclpy passes a TimerInfo to a timer callback that takes a parameter)."""
    @functools.wraps(fn)
    def callback(*args):
        return or_at_shutdown(node, None, fn, *args)
    return callback


def spin_node(factory, args=None) -> None:
    """Create the node with ``factory()`` and spin it until shutdown (SIGINT/SIGTERM) or until
    its ``done`` attribute becomes true; ``destroy_node`` always runs (it finalizes files).
    The allocator is tuned first (``allocator.tune``: flat resident memory over hours) and the
    heap frozen once the node is built (``allocator.freeze``: short full collections)."""
    allocator.tune()
    ctrl_c = _CtrlC()
    ctrl_c.install()
    rclpy.init(args=args)
    node = None
    try:
        if ctrl_c.requested:                   # Ctrl-C before rclpy's handler was installed
            return
        try:
            node = factory()
        except (ValueError, RuntimeError, ParameterException) as exc:
            if ctrl_c.requested or not rclpy.ok():
                return                         # Ctrl-C/SIGTERM while building: no error
            # a refused configuration: one line naming the reason, exit status 2
            name = os.path.basename(sys.argv[0]) or "node"
            print(f"{name}: error: {exc}".replace("\n", " "), file=sys.stderr, flush=True)
            raise SystemExit(2) from None
        executor = make_executor()
        executor.add_node(node)
        allocator.freeze()                     # (the built node: no full-collection stalls)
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
        ctrl_c.restore()
