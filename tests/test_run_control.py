"""``RunControl``: a request put at any moment is taken exactly once, in order.

A Ctrl-C reaches the runner through a Python signal handler, which runs in the main thread
between any two bytecodes — also those of ``RunControl.take`` itself. The test puts an
``interrupt`` at each bytecode of a ``take`` in turn (``sys.settrace`` opcode events, as the
interpreter would run a handler there) and checks, for every such moment, that the
requests come out of ``take`` calls exactly once and in the order they were put.
"""

from __future__ import annotations

import sys
import threading
from types import FrameType
from typing import Any

from hoseprint.runner import RunControl


def _take_with_interrupt_at(control: RunControl, at: int) -> tuple[list[str], int]:
    """``control.take()`` with ``control.interrupt()`` run at its ``at``-th opcode; returns
    what it took and how many opcodes it ran."""
    code = RunControl.take.__code__
    seen = [0]

    def local(frame: FrameType, event: str, arg: Any) -> Any:
        if event == "opcode":
            if seen[0] == at:
                sys.settrace(None)
                frame.f_trace = None
                control.interrupt()
            seen[0] += 1
        return local

    def tracer(frame: FrameType, event: str, arg: Any) -> Any:
        if frame.f_code is code:
            frame.f_trace_opcodes = True
            return local
        return None

    sys.settrace(tracer)
    try:
        out = control.take()
    finally:
        sys.settrace(None)
    return out, seen[0]


def test_an_interrupt_at_any_bytecode_of_take_is_taken_once() -> None:
    at, moments = 0, 0
    while True:
        control = RunControl()
        control.pause()
        control.resume()
        first, ran = _take_with_interrupt_at(control, at)
        rest = control.take()
        assert first + rest == ["pause", "resume", "interrupt"][: len(first + rest)]
        if ran <= at:  # take ended before the moment: nothing was put
            assert first + rest == ["pause", "resume"]
            break
        assert first + rest == ["pause", "resume", "interrupt"], (at, first, rest)
        at += 1
        moments += 1
    assert moments >= 10  # every moment of a take over two requests was tried


def test_requests_from_three_threads_are_each_taken_once() -> None:
    control = RunControl()
    n = 20_000

    def put(kind: str) -> None:
        for _ in range(n):
            getattr(control, kind)()

    threads = [threading.Thread(target=put, args=(k,)) for k in ("pause", "resume", "abort")]
    for t in threads:
        t.start()
    taken: list[str] = []
    while any(t.is_alive() for t in threads):
        taken += control.take()
    for t in threads:
        t.join()
    taken += control.take()
    assert sorted(taken) == sorted(["pause", "resume", "abort"] * n)
