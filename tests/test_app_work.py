"""The work mechanism (app.work): slow solves in killable child processes.

* the latest input wins: a new job in a lane kills the one it supersedes
  (its process is gone, its callback never runs);
* every job has a time budget and a memory budget, and says which ran out;
* a job reports progress; a failure comes back as a message;
* closing a session's jobs kills them and no callback runs afterwards;
  ``shutdown()`` kills every job of the process;
* the scene: a slow part's job does not hold up an instant part, and an
  instant answer in the same lane supersedes a running slow solve.
"""

import os
import threading
import time

import numpy as np
import pytest

from app import work
from app.scene import PARTS, Scene
from app.state import Explorer


def nap(seconds, *, progress):
    for i in range(10):
        progress(i / 10, f"step {i}")
        time.sleep(seconds / 10)
    return ("slept", seconds, os.getpid())


def hog(nbytes, *, progress):
    return np.ones(int(nbytes) // 8).sum()


def fail(*, progress):
    raise ValueError("p must be > 1; got 0.5")


class Box:
    """Collects callbacks from the watcher thread."""

    def __init__(self):
        self.items = []
        self.event = threading.Event()

    def __call__(self, *args):
        self.items.append(args)
        self.event.set()

    def wait(self, timeout=30):
        assert self.event.wait(timeout), "no callback"
        self.event.clear()
        return self.items[-1]


def _alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    with open(f"/proc/{pid}/status") as f:
        return "zombie" not in f.read()


def _wait_gone(pids, timeout=5):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if not any(_alive(p) for p in pids):
            return True
        time.sleep(0.05)
    return False


def test_a_job_runs_in_a_child_and_reports_progress():
    jobs = work.Jobs()
    done, prog = Box(), Box()
    jobs.submit("a", nap, 0.3, on_done=done, on_progress=prog)
    (out,) = done.wait()
    assert out.status == "done" and out.value[:2] == ("slept", 0.3)
    assert out.value[2] != os.getpid()
    assert [p[1] for p in prog.items[:3]] == ["step 0", "step 1", "step 2"]
    assert 0 <= prog.items[-1][0] < 1
    assert not jobs.running("a")


def test_latest_input_wins_the_superseded_job_is_killed():
    jobs = work.Jobs()
    first, second = Box(), Box()
    jobs.submit("slab", nap, 30.0, on_done=first)
    time.sleep(0.3)
    (pid,) = work.active_pids()
    t0 = time.monotonic()
    jobs.submit("slab", nap, 0.2, on_done=second)
    (out,) = second.wait()
    assert out.status == "done" and time.monotonic() - t0 < 10
    assert first.items == []                      # superseded: never called
    assert _wait_gone([pid])


def test_other_lanes_run_side_by_side():
    jobs = work.Jobs()
    slow, quick = Box(), Box()
    jobs.submit("slab", nap, 30.0, on_done=slow)
    jobs.submit("response", nap, 0.2, on_done=quick)
    (out,) = quick.wait()
    assert out.status == "done" and jobs.running() == ["slab"]
    jobs.cancel("slab")
    assert jobs.running() == [] and slow.items == []


def test_time_budget_stops_the_job_and_says_so():
    jobs = work.Jobs()
    done = Box()
    jobs.submit("slab", nap, 30.0, on_done=done, budget_s=0.5)
    (out,) = done.wait()
    assert out.status == "timeout" and out.seconds < 5
    assert "time budget of 0.5 s" in out.message
    assert work.active_pids() == []


def test_memory_budget_stops_the_job_and_says_so():
    jobs = work.Jobs(memory_bytes=200 * 1024 ** 2)
    done = Box()
    jobs.submit("map", hog, 2 * 1024 ** 3, on_done=done)
    (out,) = done.wait()
    assert out.status == "memory" and "memory budget" in out.message
    jobs.submit("map", hog, 8 * 1024 ** 2, on_done=done)
    (out,) = done.wait()
    assert out.status == "done" and out.value == 1024 ** 2


def test_a_failure_is_a_message():
    jobs = work.Jobs()
    done = Box()
    jobs.submit("x", fail, on_done=done)
    (out,) = done.wait()
    assert out.status == "failed"
    assert out.message == "ValueError: p must be > 1; got 0.5"


def test_close_kills_the_sessions_jobs_and_silences_them():
    jobs = work.Jobs()
    done = Box()
    jobs.submit("a", nap, 30.0, on_done=done, on_progress=done)
    jobs.submit("b", nap, 30.0, on_done=done)
    time.sleep(0.3)
    pids = work.active_pids()
    assert len(pids) == 2
    jobs.close()
    assert _wait_gone(pids)
    n = len(done.items)
    time.sleep(0.3)
    assert len(done.items) == n                   # nothing after close()
    with pytest.raises(RuntimeError, match="closed"):
        jobs.submit("a", nap, 0.1, on_done=done)


def test_shutdown_kills_every_job():
    a, b = work.Jobs(), work.Jobs()
    a.submit("slab", nap, 30.0, on_done=Box())
    b.submit("slab", nap, 30.0, on_done=Box())
    time.sleep(0.3)
    pids = work.active_pids()
    assert len(pids) == 2
    work.shutdown()
    assert work.active_pids() == [] and _wait_gone(pids)


def test_budget_must_be_finite_and_positive():
    with pytest.raises(ValueError, match="budget_s must be finite and > 0"):
        work.Jobs().submit("a", nap, 0.1, on_done=Box(), budget_s=0)


# -- the scene on top of it --------------------------------------------------

class Loop:
    """Stands in for the event loop: deferred calls run on ``pump()``."""

    def __init__(self):
        self.queue = []
        self.lock = threading.Lock()

    def __call__(self, fn):
        with self.lock:
            self.queue.append(fn)

    def pump(self, until, timeout=60):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                todo, self.queue = self.queue, []
            for fn in todo:
                fn()
            if until():
                return True
            time.sleep(0.02)
        return False


def test_instant_slab_supersedes_a_slow_one_and_never_waits():
    """A vertical slab is a numerical solve (a job); the horizontal one is
    closed form: switching to it answers at once, in line, and the slow
    solve is killed (issue 11 item 3: 57 s before)."""
    loop = Loop()
    state = Explorer(view="slab", orientation="vertical", slab_depth=20.0)
    rendered = []
    sc = Scene(state, lambda n, d: rendered.append((n, d)),
               jobs=work.Jobs(), defer=loop)
    sc.refresh()
    assert sc.busy("slab")
    assert "Solving" in [d for n, d in rendered if n == "slab"][-1].message
    t0 = time.monotonic()
    state.orientation = "horizontal"
    assert time.monotonic() - t0 < 2.0
    assert not sc.busy("slab") and work.active_pids() == []
    data = sc.current["slab"]
    assert data.message is None and data.readouts["type"] == "I"
    loop.pump(lambda: False, timeout=0.5)        # nothing late arrives
    assert sc.current["slab"] is data


def test_slow_part_result_arrives_through_the_loop_and_cancel_clears():
    loop = Loop()
    state = Explorer(view="slab", orientation="vertical", slab_depth=1.0)
    sc = Scene(state, jobs=work.Jobs(), defer=loop)
    sc.refresh()
    assert loop.pump(lambda: "slab" in sc.current)
    data = sc.current["slab"]
    assert data.message is None and data.readouts["method"] == "shooting"
    assert np.ptp(data.sources["slab"]["szz"]) < 1e-6   # force balance
    state.slab_depth = 30.0
    assert sc.busy("slab")
    sc.cancel("slab")
    assert not sc.busy("slab")
    assert "Cancelled" in sc.current["slab"].message
    assert sc.current["slab"].sources == {}
    assert set(PARTS["slab"].sources) == {"slab"}


def test_response_near_p_1_is_in_line_and_the_map_comes_back_with_its_solver():
    """Near p = 1 the response is computed in line (the solver's cost hint
    says it is cheap); the map's window (the solver's extent at the
    largest depth, with its far tail probe) runs in a job, a coarse
    preview is drawn at once, and the solver comes back with the extent."""
    loop = Loop()
    state = Explorer(view="response", p=1.05)
    sc = Scene(state, jobs=work.Jobs(), defer=loop)
    sc.refresh()
    assert not sc.busy("response") and sc.calls["response"] == 1
    assert sc.current["response"].message is None
    state.view = "map"
    assert sc.busy("map")
    assert "the full map follows" in sc.current["map"].readouts["preview"]
    assert loop.pump(lambda: "preview" not in sc.current["map"].readouts)
    assert sc.current["map"].message is None and not sc.busy("map")
    assert sc.solver().has_extent(state.map_depth)
    state.z = 2.0                                  # the marker only
    assert not sc.busy("map")
