"""Real-time helpers of the loop: absolute-deadline sleep and the process settings.

:func:`sleep_until` sleeps with ``clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)`` (libc via
ctypes, which releases the GIL) to ``spin`` before the deadline, then busy-waits on
``time.monotonic_ns`` to the deadline: the wake-up latency is the kernel's timer slack plus the
scheduling delay, not an accumulated relative-sleep error. :func:`enter_realtime` turns the
garbage collector off and asks for SCHED_FIFO, CPU affinity and locked memory, reporting
which the OS refused; :func:`leave_realtime` undoes what it can.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import gc
import os
import sys
import time

__all__ = ["sleep_until", "enter_realtime", "leave_realtime", "RealtimeState",
           "helper_thread_priority", "join_the_loops_cpu", "ordinary_priority",
           "loading_priority", "LOADING_PRIORITY", "loop_cpu"]

#: SCHED_FIFO priority of a builder thread's short in-process step (below the helpers' 10 and
#: the loop's 50): :func:`loading_priority`.
LOADING_PRIORITY = 5

CLOCK_MONOTONIC = 1
TIMER_ABSTIME = 1
MCL_CURRENT, MCL_FUTURE = 1, 2


class _Timespec(ctypes.Structure):
    _fields_ = [("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long)]


_libc = None
_nanosleep = None
try:
    _libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
    _nanosleep = _libc.clock_nanosleep
    _nanosleep.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.POINTER(_Timespec),
                           ctypes.c_void_p]
    _nanosleep.restype = ctypes.c_int
except (OSError, AttributeError):  # not Linux/glibc: relative sleep below
    _nanosleep = None

_ts = _Timespec()
_ts_ref = ctypes.byref(_ts)


def sleep_until(deadline_ns: int, *, spin_ns: int = 60_000) -> int:
    """Sleep to the ``time.monotonic_ns()`` instant ``deadline_ns``; returns the wake-up time
    [ns] (>= the deadline)."""
    target = deadline_ns - spin_ns
    now = time.monotonic_ns()
    if target > now:
        if _nanosleep is not None:
            _ts.tv_sec, _ts.tv_nsec = divmod(target, 1_000_000_000)
            _nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, _ts_ref, None)  # EINTR: spin covers it
        else:
            time.sleep((target - now) * 1e-9)
    now = time.monotonic_ns()
    while now < deadline_ns:
        now = time.monotonic_ns()
    return now


class RealtimeState:
    """What :func:`enter_realtime` got and what it was refused."""

    def __init__(self) -> None:
        self.granted: list[str] = []
        self.refused: dict[str, str] = {}
        self.gc_was_enabled = gc.isenabled()
        self.switch_interval = sys.getswitchinterval()
        self.policy = None
        self.affinity = None

    def line(self) -> str:
        """One line: what the loop runs with and what the OS refused."""
        got = ", ".join(self.granted) or "nothing"
        if not self.refused:
            return f"real-time: {got}"
        no = "; ".join(f"{k} ({v})" for k, v in self.refused.items())
        return f"real-time: {got}; refused: {no}"

    def as_dict(self) -> dict:
        return {"granted": self.granted, "refused": self.refused}


def loop_cpu() -> int:
    """The CPU the loop takes by default (:func:`enter_realtime`): the last one allowed."""
    return sorted(os.sched_getaffinity(0))[-1]


def enter_realtime(*, priority: int = 50, cpu: int | None = None, lock_memory: bool = True,
                   fifo: bool = True) -> RealtimeState:
    """GC off, a short GIL switch interval (the loop thread gets the interpreter back within
    ~50 us of waking), SCHED_FIFO at ``priority``, pinned to ``cpu`` (default: the last CPU
    allowed), ``mlockall``. Each refusal is recorded, never fatal."""
    st = RealtimeState()
    gc.collect()
    gc.disable()
    st.granted.append("gc off")
    sys.setswitchinterval(5e-5)
    try:
        allowed = sorted(os.sched_getaffinity(0))
        st.affinity = allowed
        target = loop_cpu() if cpu is None else cpu
        os.sched_setaffinity(0, {target})
        st.granted.append(f"cpu {target}")
    except (AttributeError, OSError) as exc:
        st.refused["affinity"] = str(exc)
    if fifo:
        try:
            st.policy = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            st.granted.append(f"SCHED_FIFO {priority}")
        except (AttributeError, OSError) as exc:
            st.refused["SCHED_FIFO"] = getattr(exc, "strerror", None) or str(exc)
    if lock_memory:
        if _libc is None:
            st.refused["mlockall"] = "no libc"
        elif _libc.mlockall(MCL_CURRENT | MCL_FUTURE) != 0:
            st.refused["mlockall"] = os.strerror(ctypes.get_errno())
        else:
            st.granted.append("memory locked")
    return st


def leave_realtime(st: RealtimeState) -> None:
    sys.setswitchinterval(st.switch_interval)
    if st.policy is not None:
        try:
            os.sched_setscheduler(0, st.policy[0], os.sched_param(st.policy[1]))
        except OSError:
            pass
    if st.affinity is not None:
        try:
            os.sched_setaffinity(0, set(st.affinity))
        except OSError:
            pass
    if "memory locked" in st.granted and _libc is not None:
        _libc.munlockall()
    if st.gc_was_enabled:
        gc.enable()


def join_the_loops_cpu() -> None:
    """Pin the calling helper thread (control server, recorder) to the loop's CPU
    (``enter_realtime``'s default, the last one allowed). On another core, a stall of that core
    (a shared VM stops whole cores for ~100 ms) while the helper holds the interpreter would
    stop the loop on the interpreter lock while the rig, on the loop's core, runs on: the ball
    drops. On the loop's core a stall stops both (and the virtual rig, whose clock skips it),
    and at its lower SCHED_FIFO priority the helper runs only while the loop sleeps."""
    try:
        os.sched_setaffinity(0, {loop_cpu()})
    except (AttributeError, OSError):
        pass


def helper_thread_priority(priority: int = 10) -> bool:
    """Give the calling helper thread (recorder, control server) SCHED_FIFO at a priority
    below the loop's, when permitted. A helper holding the GIL while an ordinary process
    preempts it would stall the loop thread for a scheduler slice (~100 ms measured on a
    loaded machine); a real-time helper is never preempted by ordinary processes, and the
    short switch interval makes it hand the GIL back within 50 us. Returns whether granted."""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        return True
    except (AttributeError, OSError):
        return False


@contextlib.contextmanager
def _policy(policy: int, priority: int):
    """Run the block with the calling thread at scheduling ``policy`` (flags included) and
    ``priority``, then put its policy back; refused (no permission) or already there: the block
    runs as it is. The one mechanism of :func:`ordinary_priority` and :func:`loading_priority`."""
    try:
        before = (os.sched_getscheduler(0), os.sched_getparam(0))
    except (AttributeError, OSError):
        yield
        return
    changed = False
    if (before[0], before[1].sched_priority) != (policy, priority):
        try:
            os.sched_setscheduler(0, policy, os.sched_param(priority))
            changed = True
        except OSError:
            pass
    try:
        yield
    finally:
        if changed:
            try:
                os.sched_setscheduler(0, before[0], before[1])
            except OSError:
                pass


def ordinary_priority():
    """Run the block with the calling thread at the ordinary policy (SCHED_OTHER), then put
    its policy back: a long job of a helper thread (a C compiler it starts inherits the
    thread's policy) must not run real-time beside the loop."""
    return _policy(os.SCHED_OTHER, 0)


def loading_priority(priority: int = LOADING_PRIORITY):
    """Run a short, bounded block of a builder thread (loading a library the build worker made:
    a few ms of interpreter work) at SCHED_FIFO ``priority`` (below the helper threads and the
    loop), with ``SCHED_RESET_ON_FORK`` (a process it started would run at the ordinary
    policy), then put its policy back. At the ordinary policy an ordinary process may preempt
    the thread while it holds the interpreter lock, and the loop then waits for the lock until
    the thread runs again (priority inversion; :mod:`maglab.rig.worker`). Never for long work:
    real-time threads of a core share its real-time budget (``sched_rt_runtime_us``), and a
    long one would get the loop throttled with it. Refused (no permission): the block runs
    as it is."""
    return _policy(os.SCHED_FIFO | getattr(os, "SCHED_RESET_ON_FORK", 0), priority)
