"""A build worker: a child process that runs the slow part of an online change (export a
design to C and compile it) so that none of it runs in the loop's process.

Why a process, and why off the loop's core. Measured on this 2-core machine (two busy
processes on the loop's core, ``benchmarks/bench_rig.py --rebuilds``): while the C compiler of
an online change ran on the loop's core (it inherited the core of the builder thread that
started it), the loop woke 2-9 ms late every other sample for the whole build, the PID lost the
ball to the magnet and the run tripped on the envelope (never on the overrun rule: the misses
were not consecutive). This kernel is built without preemption (``CONFIG_PREEMPT_NONE``): a
process in the kernel (the compiler's exec, page faults, memory mapping, exit) is not preempted
by the real-time loop until it leaves the kernel, whatever its priority. Busy processes in user
space are preempted at once, so other load on the core costs little. A builder thread at the
ordinary policy is a second hazard: preempted while it holds the interpreter lock, it keeps
the loop waiting for the lock (priority inversion). The worker is a process of its own (its
own interpreter lock) pinned to the other cores (``avoid_cpu``), at the ordinary policy, as
build tools run beside a real-time target.

Protocol: length-prefixed pickles over the child's stdin/stdout, one job at a time:
``(function, args, kwargs)`` in, ``(True, result)`` or ``(False, exception)`` out (re-raised in
the parent: a design the export refuses is the same ``DesignError`` either way). The
function is pickled by reference (module and name), so it must be a module-level function.
The parent waits in ``os.read`` (the interpreter lock released).
"""

from __future__ import annotations

import os
import pickle
import struct
import subprocess
import sys
import threading

from maglab.errors import RigError

__all__ = ["BuildWorker", "NotSendable"]

_HEADER = struct.Struct("<Q")


class NotSendable(RigError):
    """A job whose arguments cannot be pickled (e.g. a design holding a solver module): the
    caller runs it in its own process instead."""


def _read_exact(fd: int, n: int) -> bytes:
    chunks, left = [], n
    while left:
        b = os.read(fd, min(left, 1 << 20))
        if not b:
            raise EOFError
        chunks.append(b)
        left -= len(b)
    return b"".join(chunks)


def _send(fd: int, obj) -> None:
    _write(fd, pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL))


def _write(fd: int, data: bytes) -> None:
    view = memoryview(_HEADER.pack(len(data)) + data)
    while view:
        view = view[os.write(fd, view):]


def _receive(fd: int):
    (n,) = _HEADER.unpack(_read_exact(fd, _HEADER.size))
    return pickle.loads(_read_exact(fd, n))


class BuildWorker:
    """One child process (``python -m maglab.rig.worker MODULE ...``) running jobs in turn;
    started at construction, it imports the ``preload`` modules (those of its jobs' functions)
    at once, so that they overlap the caller's setup instead of delaying the first job; stopped
    by :meth:`close`. ``call`` is thread-safe (jobs are serialized)."""

    def __init__(self, *, preload: tuple[str, ...] = (), avoid_cpu: int | None = None) -> None:
        env = dict(os.environ)
        src = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
        env["PYTHONPATH"] = src + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH")
                                   else "")
        if avoid_cpu is not None:
            env["MAGLAB_WORKER_AVOID_CPU"] = str(int(avoid_cpu))
        self._proc = subprocess.Popen([sys.executable, "-m", "maglab.rig.worker", *preload],
                                      stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env)
        self._lock = threading.Lock()
        #: jobs run so far (the benchmark counts them)
        self.jobs = 0

    def call(self, function, *args, **kwargs):
        """``function(*args, **kwargs)`` in the child; its result, or its exception raised
        here (a :class:`~maglab.errors.RigError` when the child died)."""
        with self._lock:
            if self._proc.poll() is not None:
                raise RigError(f"the build worker has exited (status {self._proc.returncode})")
            try:
                data = pickle.dumps((function, args, kwargs), protocol=pickle.HIGHEST_PROTOCOL)
            except (pickle.PicklingError, TypeError, AttributeError) as exc:
                raise NotSendable(f"{function.__name__}: its arguments cannot be sent to the "
                                  f"build worker ({exc})") from None
            try:
                _write(self._proc.stdin.fileno(), data)
                ok, value = _receive(self._proc.stdout.fileno())
            except (EOFError, OSError) as exc:
                raise RigError(f"the build worker died during a job "
                               f"(status {self._proc.poll()}): {exc}") from None
            self.jobs += 1
        if not ok:
            raise value
        return value

    def close(self) -> None:
        if self._proc.poll() is None:
            try:
                self._proc.stdin.close()  # end of jobs: the child returns
                self._proc.wait(5)
            except (OSError, subprocess.TimeoutExpired):
                self._proc.kill()
                self._proc.wait()
        for f in (self._proc.stdin, self._proc.stdout):
            try:
                f.close()
            except OSError:
                pass


def _serve(preload) -> None:
    """The child: the ``preload`` modules imported, then jobs from stdin until it closes."""
    import importlib

    avoid = os.environ.pop("MAGLAB_WORKER_AVOID_CPU", None)
    others = set(range(os.cpu_count() or 1)) - ({int(avoid)} if avoid else set())
    try:  # every core but the loop's (module docstring); a single core: that one
        os.sched_setaffinity(0, others)
    except (AttributeError, OSError, ValueError):
        pass
    for name in preload:
        importlib.import_module(name)
    fd_in, fd_out = sys.stdin.fileno(), sys.stdout.fileno()
    sys.stdout = sys.stderr  # a job's prints must not corrupt the replies
    while True:
        try:
            function, args, kwargs = _receive(fd_in)
        except EOFError:
            return
        try:
            reply = (True, function(*args, **kwargs))
        except Exception as exc:  # noqa: BLE001 - the job's error is the caller's answer
            reply = (False, exc)
        try:
            _send(fd_out, reply)
        except (pickle.PicklingError, TypeError, AttributeError) as exc:
            what = "result" if reply[0] else f"error ({type(reply[1]).__name__}: {reply[1]})"
            _send(fd_out, (False, RigError(f"the build worker cannot send its {what} back: "
                                           f"{exc}")))


if __name__ == "__main__":
    _serve(sys.argv[1:])
