"""A stop's asynchronous abort never lands in a thread that a chunk is starting.

In CPython 3.11 a new thread's state carries the ident of the thread that starts it until
the new thread runs; an asynchronous exception aimed at the starting thread in that window
lands in the new one, which dies before it says it has started, and the starter then waits
in ``Thread.start`` for ever.  A chunk of the benchmark starts the threads of its
``simulate_batch``, and a stop aborts the chunk's thread: without the guard of
``_store._raise_in`` the spawner below hangs in its first trial (measured: at once, on
3.11.7).  Daemon threads and bounded joins keep a failure from hanging the suite.
"""

from __future__ import annotations

import threading
import time

from flexarm.sweep import _store


class Abort(Exception):
    pass


def _spawner(stop: threading.Event, caught: list[int], registered: threading.Event):
    """Start and join trivial threads until ``stop``, counting the aborts that land."""
    registered.set()
    while not stop.is_set():
        try:
            t = threading.Thread(target=lambda: None, daemon=True)
            t.start()
            t.join()
        except Abort:
            caught[0] += 1


def test_aborts_never_land_in_a_thread_being_started():
    caught_total = 0
    for _trial in range(10):
        stop = threading.Event()
        registered = threading.Event()
        caught = [0]
        s = threading.Thread(target=_spawner, args=(stop, caught, registered), daemon=True)
        s.start()
        registered.wait(5.0)
        for _ in range(100):
            _store._raise_in([s.ident], Abort)
            time.sleep(0.0002)
        stop.set()
        time.sleep(0.01)
        _store._async_raise(s.ident, None)  # drop one still pending
        s.join(5.0)
        assert not s.is_alive(), "a thread start was cut short by an abort: its starter hangs"
        caught_total += caught[0]
    assert caught_total > 0  # the aborts did land, in the thread they were aimed at


def test_raise_in_waits_while_a_thread_is_being_started(monkeypatch):
    """With a thread in ``threading._limbo`` (being started) nothing is raised; once it has
    started, the exception is raised."""
    monkeypatch.setattr(_store, "RAISE_PATIENCE", 0.05)
    got = []
    ready = threading.Event()
    go = threading.Event()

    def target():
        ready.set()
        try:
            while not go.is_set():
                time.sleep(0.001)
            for _ in range(200):  # give a pending exception bytecodes to land on
                time.sleep(0.001)
        except Abort:
            got.append("abort")

    t = threading.Thread(target=target, daemon=True)
    t.start()
    ready.wait(5.0)
    dummy = object()
    with threading._active_limbo_lock:
        threading._limbo[dummy] = dummy
    try:
        t0 = time.monotonic()
        assert _store._raise_in([t.ident], Abort) is False
        assert time.monotonic() - t0 >= 0.05
    finally:
        with threading._active_limbo_lock:
            del threading._limbo[dummy]
    assert _store._raise_in([t.ident], Abort) is True
    go.set()
    t.join(5.0)
    assert got == ["abort"]
