"""Many frames with one in flight: frame i+1 is prepared on the CPU while the GPU draws frame i.

Both back ends' render_many (vkd20/renderer/, vkd20/gl/renderer.py) are this loop over their own three
steps: prepare (the API-independent frame description, vkd20/frame/description.py: levels, draw lists, CPU meshes),
start (upload what the frame needs, record and submit it without waiting) and finish (wait for it and read it
back). Frame i is finished only after frame i+1 is prepared, and frame i+1 is started before frame i is
handed out, so the caller's work on a result (encoding, writing) overlaps the GPU too. One frame in flight
is what a renderer that rewrites its per-frame buffers (uniforms, indices, readback) can have without a
second set of them: start waits for the frame before it.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from typing import TypeVar

P = TypeVar("P")          # a prepared frame
F = TypeVar("F")          # a frame in flight
R = TypeVar("R")          # a result


def one_in_flight(scenes: Iterable, prepare: Callable[[object], P], start: Callable[[P], F],
                  finish: Callable[[F], R], abandon: Callable[[F], None]) -> Iterator[R]:
    """The results of finish(start(prepare(scene))) in order, with prepare(next) run while a frame is in
    flight. abandon(frame) runs for a frame still in flight when the loop stops early (the caller stopped
    asking, or a step raised): the GPU must be done with it before anything it uses is freed."""
    pending = None
    try:
        for scene in scenes:
            ready = prepare(scene)
            done = finish(pending) if pending is not None else None
            pending = None
            pending = start(ready)
            if done is not None:
                yield done
        if pending is not None:
            done, pending = finish(pending), None
            yield done
    finally:
        if pending is not None:
            abandon(pending)
