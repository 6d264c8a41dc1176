"""Process lifetime of the bearing-as nodes: the executor they spin on, init, spin one or more nodes, clean
exit; the parent-death signal and the orphan check that keep a node from outliving the bringup that started it.
"""
from __future__ import annotations

import ctypes
import os
import signal
import sys
import time
from typing import Any, Callable


# ------------------------------------------------------------------------------------------- executor
def make_executor(context=None):
    """The EventsExecutor where present (measured ~5x cheaper per message than the default one,
    docs/performance.md); the SingleThreadedExecutor otherwise. Returns (executor, name)."""
    try:
        from rclpy.experimental import EventsExecutor

        return EventsExecutor(context=context), "EventsExecutor"
    except (ImportError, AttributeError, TypeError):  # pragma: no cover - older rclpy
        from rclpy.executors import SingleThreadedExecutor

        return SingleThreadedExecutor(context=context), "SingleThreadedExecutor"


# ----------------------------------------------------------------------------------- process lifetime
PR_SET_PDEATHSIG = 1


def set_parent_death_signal(sig: int = signal.SIGTERM, check_parent: bool = True) -> bool:
    """Ask Linux to send `sig` to this process when its parent dies (prctl PR_SET_PDEATHSIG), so that a
    node whose bringup was SIGKILLed does not live on. The signal reaches run_nodes' stop handler, which
    shuts down cleanly (and removes the shared-memory files). Returns False where prctl is unavailable."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(PR_SET_PDEATHSIG, int(sig), 0, 0, 0) != 0:
            return False
    except (OSError, AttributeError):  # pragma: no cover - not Linux
        return False
    # If the parent died before prctl took effect we were re-parented already: honour it now.
    expected = os.environ.get("BEARING_AS_PARENT_PID") if check_parent else None
    if expected and expected.isdigit() and os.getppid() != int(expected):
        os.kill(os.getpid(), sig)
    return True


def orphaned(expected_parent: str | None = None) -> bool:
    """Whether the process that started this one (BEARING_AS_PARENT_PID) is gone: we were re-parented. The
    parent-death signal normally ends the node first; this is the spin loop's second line of defence."""
    expected = os.environ.get("BEARING_AS_PARENT_PID") if expected_parent is None else expected_parent
    return bool(expected) and expected.isdigit() and os.getppid() != int(expected)


# A node whose clean-up (destroying DDS entities, flushing results) has not ended after this long is killed by
# the kernel (SIGALRM's default action): a stuck shutdown must not leave a stray process behind.
CLEANUP_TIMEOUT_S = 30


# The stop signals received (SIGINT, SIGTERM), in order. A list the handler appends to: the handler never
# raises, so no frame (an import, the executor's C++ code, the clean-up) is left half done.
STOP_SIGNALS: list[int] = []


def _note_stop(signum, _frame) -> None:
    STOP_SIGNALS.append(signum)


def catch_stop_signals() -> None:
    """From now on SIGINT and SIGTERM only note the stop (STOP_SIGNALS); run_nodes acts on it. An entry module
    calls this before its heavy imports (rclpy, numpy, scipy take seconds on a loaded machine), so that a stop
    during start-up ends the process with exit 0 once it is up, instead of a KeyboardInterrupt traceback."""
    signal.signal(signal.SIGINT, _note_stop)
    signal.signal(signal.SIGTERM, _note_stop)


def run_node(make_node: Callable[[], Any], args=None) -> int:
    """Process lifetime of one node: run_nodes with a list of one."""
    return run_nodes(lambda: [make_node()], args)


def run_nodes(make_nodes: Callable[[], list], args=None) -> int:
    """Process lifetime of one or more nodes (STYLE.md): init, spin them all on one executor (the fastest),
    clean exit.

    Exit codes: 0 after a normal end (a node called `request_exit(0)`), a node's own code if it set one
    (e.g. the simulator after a dead agent; the first node to set one ends the process), 0 on SIGINT/SIGTERM
    (an ordered stop by the bringup), 2 on bad parameters (one line on stderr). A node may define `finish()`,
    called once before shutdown whatever the reason, to flush results. The spin loop also ends when the
    starting process is gone (`orphaned`), and a clean-up longer than CLEANUP_TIMEOUT_S ends the process.

    SIGINT and SIGTERM only note the stop; the loop ends within one spin (0.2 s) and this thread shuts the
    context down after it. Why not rclpy's handlers: they shut the context down from their own thread while a
    callback runs (its publish then raises, the executor logs the error and the process exits 1 with a
    traceback), and SIGINT also raises KeyboardInterrupt wherever the main thread is -- inside the
    executor's C++ frames or in the middle of the clean-up below, where it aborts the process or leaves
    it half torn down (measured with a second SIGINT 0-80 ms after the first: 13 of 15 agent processes
    ended by SIGABRT or an uncaught KeyboardInterrupt instead of exit 0)."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.signals import SignalHandlerOptions

    catch_stop_signals()  # again: a no-op after the entry module's call, the guard for every other caller
    set_parent_death_signal()
    stop = STOP_SIGNALS  # a stop noted during start-up ends the run before its first spin
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    nodes: list = []
    code = 0

    def exit_code():
        codes = [c for c in (getattr(n, "exit_code", None) for n in nodes) if c is not None]
        return codes[0] if codes else None

    try:
        try:
            for node in make_nodes():  # a generator or list: nodes made so far are cleaned up on an error
                nodes.append(node)
        except ValueError as exc:  # ParamError / GraphError / bad ROS parameter: one line, exit 2
            print(f"error: {' '.join(str(exc).split())}", file=sys.stderr)
            return 2
        executor, _ = make_executor()
        for node in nodes:
            executor.add_node(node)
        if not os.environ.get("BEARING_AS_NO_GC_FREEZE"):
            # Everything allocated so far (rclpy, numpy, the nodes) lives as long as the process: move it out
            # of the collector's reach so that a full collection during the run is short (a long pause is
            # a missed deadline in realtime mode).
            import gc

            gc.collect()
            gc.freeze()
        prof_dir = os.environ.get("BEARING_AS_PROFILE_DIR")  # developer aid: cProfile of the spin loop
        prof = None
        if prof_dir:
            import cProfile

            # BEARING_AS_PROFILE_CLOCK=cpu: the main thread's CPU time, not wall time (on a loaded machine a
            # call's wall time is mostly the waits for a core, which a wall-clock profile charges to the call)
            cpu = os.environ.get("BEARING_AS_PROFILE_CLOCK") == "cpu"
            prof = cProfile.Profile(time.thread_time) if cpu else cProfile.Profile()
            prof.enable()
        try:
            parent = os.environ.get("BEARING_AS_PARENT_PID")
            # the end conditions (a node's exit code, the context, the parent) are looked at every 20 ms, not
            # after every callback: a composed process runs some ten callbacks per drone and step, and the
            # checks cost microseconds each (measured: 4 % of a K = 7 process's main thread)
            next_check = 0.0
            while not stop:
                now = time.monotonic()
                if now >= next_check:
                    if not rclpy.ok() or exit_code() is not None or orphaned(parent):
                        break
                    next_check = now + 0.02
                executor.spin_once(timeout_sec=0.2)
            if not stop and orphaned(parent):
                print("error: the process that started this node is gone; stopping", file=sys.stderr)
        finally:
            if prof is not None:
                prof.disable()
                name = nodes[0].get_namespace().strip("/").replace("/", "_") + "_" + nodes[0].get_name()
                prof.dump_stats(os.path.join(prof_dir, f"{name.strip('_')}_{os.getpid()}.prof"))
        code = int(exit_code() or 0)
    except (KeyboardInterrupt, ExternalShutdownException):
        code = int(exit_code() or 0)
    finally:
        signal.signal(signal.SIGALRM, signal.SIG_DFL)
        signal.alarm(CLEANUP_TIMEOUT_S)
        for node in nodes:
            finish = getattr(node, "finish", None)
            if finish is not None:
                try:
                    finish()
                except Exception as exc:  # noqa: BLE001 - flushing must not hide the exit
                    print(f"error: while flushing results: {exc}", file=sys.stderr)
        for node in nodes:
            try:
                node.destroy_node()
            except Exception:  # noqa: BLE001 - context may already be shut down
                pass
        if rclpy.ok():
            rclpy.shutdown()
        signal.alarm(0)
    return code
