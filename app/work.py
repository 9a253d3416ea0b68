"""Slow work in killable child processes: latest input wins, budgets, cancel.

A Python thread cannot be stopped, so every slow solve of the explorer (a
numerical slab or phase solve, a response near ``p = 1``, later the
nonlinear and 3D solves) runs in a child process of its own, forked from a
``forkserver`` that has dfcn and the app's compute module preloaded (a fork
costs milliseconds, not an import).  One daemon thread in the server watches
all children.

* :class:`Jobs` belongs to one session.  ``jobs.submit(lane, fn, *args)``
  starts ``fn(*args, progress=...)`` in a child; a new job in the same
  *lane* (one per part of the page) kills the one it supersedes, so the
  latest input wins and nothing queues behind it.  Work that is instant is
  never submitted: it runs in line and never waits for a lane.
* Every job has a time budget (``budget_s``) and a memory budget
  (``memory_bytes``, the child's ``RLIMIT_AS`` above what it has mapped at
  start); past either the child is killed or fails and ``on_done`` gets a
  :class:`Outcome` saying what happened.
* ``progress(fraction, message)`` in the child reaches ``on_progress`` in
  the server (the nonlinear solver reports through it).
* ``jobs.close()`` (on ``pn.state.on_session_destroyed``) kills the
  session's jobs; after it no callback of the session ever runs.
  :func:`shutdown` kills every outstanding job of the process (the server
  calls it on SIGTERM; it also runs at interpreter exit).

The callbacks run in the watcher thread: the app hands them to its
document with ``add_next_tick_callback`` (see ``app.views``).
"""

from __future__ import annotations

import atexit
import itertools
import math
import multiprocessing as mp
import os
import resource
import threading
import time
import traceback
from dataclasses import dataclass
from multiprocessing.connection import wait as _wait_conns
from typing import Any

__all__ = ["Outcome", "Jobs", "shutdown", "active_pids", "DEFAULT_BUDGET_S",
           "DEFAULT_MEMORY_BYTES"]

#: Seconds a job may run before it is stopped.
DEFAULT_BUDGET_S = 60.0
#: Bytes of address space a job may map beyond what it has at start.
DEFAULT_MEMORY_BYTES = 2 * 1024 ** 3

_PRELOAD = ["numpy", "scipy.integrate", "dfcn", "app.scene"]


@dataclass(frozen=True)
class Outcome:
    """How a job ended.

    Attributes
    ----------
    status : {"done", "failed", "timeout", "memory", "cancelled"}
    value : object
        ``fn``'s return value (``status == "done"``), else None.
    message : str
        For the page: what happened, in words (empty when done).
    seconds : float
        Wall time from submission to the end.
    """

    status: str
    value: Any = None
    message: str = ""
    seconds: float = 0.0


# -- the child ----------------------------------------------------------------

def _vm_size():
    for line in open("/proc/self/status"):
        if line.startswith("VmSize:"):
            return int(line.split()[1]) * 1024
    return 0  # pragma: no cover


def _child(conn, fn, args, memory_bytes):
    """Run in the child process: set the memory budget, run, send back."""
    try:
        if memory_bytes is not None:
            limit = _vm_size() + int(memory_bytes)
            resource.setrlimit(resource.RLIMIT_AS, (limit, limit))

        def progress(fraction, message=""):
            conn.send(("progress", float(fraction), str(message)))

        value = fn(*args, progress=progress)
        conn.send(("done", value))
    except MemoryError:
        conn.send(("memory", None))
    except BaseException as exc:  # noqa: BLE001 - reported to the parent
        conn.send(("failed", f"{type(exc).__name__}: {exc}",
                   traceback.format_exc(limit=3)))
    finally:
        conn.close()


# -- the process-wide watcher ---------------------------------------------------

_ctx = None
_lock = threading.Lock()
_running: dict[int, "_Job"] = {}        # job id -> job (all sessions)
_ids = itertools.count(1)
_watcher = None
_wake_r, _wake_w = None, None


def _context():
    global _ctx
    if _ctx is None:
        ctx = mp.get_context("forkserver")
        ctx.set_forkserver_preload(_PRELOAD)
        _ctx = ctx
    return _ctx


class _Job:
    __slots__ = ("id", "lane", "jobs", "proc", "conn", "started", "deadline",
                 "on_done", "on_progress", "budget_s", "ended")

    def finish(self, outcome):
        """Stop the child (if alive) and deliver ``outcome`` once."""
        with _lock:
            if self.ended:
                return
            self.ended = True
            _running.pop(self.id, None)
        _stop(self.proc)
        try:
            self.conn.close()
        except OSError:  # pragma: no cover
            pass
        self.jobs._ended(self, outcome)


def _stop(proc):
    if proc.is_alive():
        proc.kill()
    proc.join(1.0)


def _watch():
    """The watcher thread: results, progress and deadlines of all jobs."""
    while True:
        with _lock:
            jobs = list(_running.values())
        conns = {j.conn: j for j in jobs if not j.ended}
        now = time.monotonic()
        timeout = min([j.deadline - now for j in jobs] + [1.0])
        try:
            ready = _wait_conns([*conns, _wake_r], max(timeout, 0.0))
        except OSError:                 # a connection closed meanwhile
            ready = []
        for c in ready:
            if c is _wake_r:
                try:
                    while _wake_r.poll():
                        _wake_r.recv_bytes()
                except (EOFError, OSError):
                    pass
                continue
            job = conns[c]
            try:
                msg = c.recv()
            except (EOFError, OSError):
                code = job.proc.exitcode
                job.finish(_outcome(job, "failed", message="the solver's "
                                    f"process ended (exit code {code})"))
                continue
            if msg[0] == "progress":
                job.jobs._progress(job, msg[1], msg[2])
            elif msg[0] == "done":
                job.finish(_outcome(job, "done", value=msg[1]))
            elif msg[0] == "memory":
                job.finish(_outcome(job, "memory", message=(
                    "stopped: the solve needed more than its memory budget")))
            else:
                job.finish(_outcome(job, "failed", message=msg[1]))
        now = time.monotonic()
        for job in jobs:
            if not job.ended and now >= job.deadline:
                job.finish(_outcome(job, "timeout", message=(
                    f"stopped after its time budget of {job.budget_s:g} s "
                    "without an answer")))


def _outcome(job, status, value=None, message=""):
    return Outcome(status, value, message, time.monotonic() - job.started)


def _ensure_watcher():
    global _watcher, _wake_r, _wake_w
    with _lock:
        if _watcher is None or not _watcher.is_alive():
            _wake_r, _wake_w = mp.Pipe(duplex=False)
            _watcher = threading.Thread(target=_watch, name="dfcn-jobs",
                                        daemon=True)
            _watcher.start()


def _wake():
    try:
        _wake_w.send_bytes(b"")
    except (OSError, AttributeError):  # pragma: no cover
        pass


class Jobs:
    """The slow work of one session (see the module docstring).

    Parameters
    ----------
    budget_s : float
        Default time budget of a job (seconds).
    memory_bytes : int or None
        Default memory budget of a job (None: unlimited).
    """

    def __init__(self, *, budget_s=DEFAULT_BUDGET_S,
                 memory_bytes=DEFAULT_MEMORY_BYTES):
        self.budget_s = budget_s
        self.memory_bytes = memory_bytes
        self._lanes: dict[str, _Job] = {}
        self._lock = threading.RLock()
        self.closed = False

    def submit(self, lane, fn, *args, on_done, on_progress=None,
               budget_s=None, memory_bytes=None):
        """Run ``fn(*args, progress=...)`` in a child process.

        ``fn`` and ``args`` must pickle (``fn`` a module-level function).
        A running job in ``lane`` is killed first (``on_done`` is not
        called for it).  ``on_done(Outcome)`` and ``on_progress(fraction,
        message)`` are called from the watcher thread, never after
        :meth:`cancel` or :meth:`close`.  Returns the job id.
        """
        budget_s = self.budget_s if budget_s is None else float(budget_s)
        if not (budget_s > 0 and math.isfinite(budget_s)):
            raise ValueError(f"budget_s must be finite and > 0; got "
                             f"{budget_s!r}")
        memory = self.memory_bytes if memory_bytes is None else memory_bytes
        ctx = _context()
        _ensure_watcher()
        with self._lock:
            if self.closed:
                raise RuntimeError("this session's jobs are closed")
            self._cancel_lane(lane)
            r, w = ctx.Pipe(duplex=False)
            proc = ctx.Process(target=_child, args=(w, fn, args, memory),
                               daemon=True, name=f"dfcn-job-{lane}")
            proc.start()
            w.close()
            job = _Job()
            job.id, job.lane, job.jobs = next(_ids), lane, self
            job.proc, job.conn = proc, r
            job.started = time.monotonic()
            job.deadline = job.started + budget_s
            job.budget_s = budget_s
            job.on_done, job.on_progress = on_done, on_progress
            job.ended = False
            self._lanes[lane] = job
            with _lock:
                _running[job.id] = job
        _wake()
        return job.id

    def running(self, lane=None):
        """Lanes with a running job (or whether ``lane`` has one)."""
        with self._lock:
            if lane is None:
                return sorted(self._lanes)
            return lane in self._lanes

    def cancel(self, lane):
        """Kill the job of ``lane``; its ``on_done`` is not called."""
        with self._lock:
            self._cancel_lane(lane)

    def close(self):
        """Kill every job of the session; no callback runs afterwards."""
        with self._lock:
            self.closed = True
            for lane in list(self._lanes):
                self._cancel_lane(lane)

    # -- internals ---------------------------------------------------------
    def _cancel_lane(self, lane):
        job = self._lanes.pop(lane, None)
        if job is not None:
            job.on_done = job.on_progress = None
            job.finish(Outcome("cancelled", message="cancelled"))

    def _ended(self, job, outcome):
        # Under the lock: once close() has returned, no callback runs.
        with self._lock:
            if self._lanes.get(job.lane) is job:
                del self._lanes[job.lane]
            cb = None if self.closed else job.on_done
            if cb is not None:
                cb(outcome)

    def _progress(self, job, fraction, message):
        with self._lock:
            cb = None if (self.closed or job.ended) else job.on_progress
            if cb is not None:
                cb(fraction, message)


def active_pids():
    """Process ids of the running jobs of every session."""
    with _lock:
        return sorted(j.proc.pid for j in _running.values())


def shutdown():
    """Kill every outstanding job of this process (SIGTERM, exit)."""
    with _lock:
        jobs = list(_running.values())
    for job in jobs:
        job.on_done = job.on_progress = None
        job.finish(Outcome("cancelled", message="server shutting down"))


atexit.register(shutdown)

# The children run one solve each on a shared machine: one BLAS thread.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
