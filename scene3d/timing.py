"""Wall-clock time per pipeline stage, for benchmarks; free when nobody is recording.

The pipeline marks its stages with ``with stage("render"): ...``. Inside
``with recording() as times:`` each stage's seconds and calls add up in ``times``;
otherwise ``stage`` does nothing. Stages: planes (scene analysis, and its preparation for the 3D
compositor at the scene's first image: once each per scene),
placement, render, compose (z-test, appearance, blending, annotation), encode, write.
"""

from __future__ import annotations

import contextlib
import time
from collections import Counter, defaultdict
from collections.abc import Iterator
from contextvars import ContextVar
from dataclasses import dataclass, field

STAGES = ("planes", "placement", "render", "compose", "encode", "write")


@dataclass
class StageTimes:
    """Seconds and calls per stage name, and when each call ended: ``ends`` in wall-clock time
    (``time.perf_counter``), ``cpu_ends`` in this process's CPU time (``time.process_time``, all
    its threads: the software renderer's too)."""

    seconds: Counter[str] = field(default_factory=Counter)
    calls: Counter[str] = field(default_factory=Counter)
    ends: defaultdict[str, list[float]] = field(default_factory=lambda: defaultdict(list))
    cpu_ends: defaultdict[str, list[float]] = field(default_factory=lambda: defaultdict(list))


_ACTIVE: ContextVar[StageTimes | None] = ContextVar("scene3d_stage_times", default=None)


@contextlib.contextmanager
def stage(name: str) -> Iterator[None]:
    """Count the block's wall-clock time towards stage ``name`` if a recording is active."""
    times = _ACTIVE.get()
    if times is None:
        yield
        return
    start = time.perf_counter()
    try:
        yield
    finally:
        end = time.perf_counter()
        times.seconds[name] += end - start
        times.calls[name] += 1
        times.ends[name].append(end)
        times.cpu_ends[name].append(time.process_time())


@contextlib.contextmanager
def recording() -> Iterator[StageTimes]:
    """Record the stages run inside the block (in this thread of this process)."""
    times = StageTimes()
    token = _ACTIVE.set(times)
    try:
        yield times
    finally:
        _ACTIVE.reset(token)
