"""One get-or-create cache for everything a long-lived Renderer keeps: bounded, least recently used first.

Bounded by a count, by a cost budget (bytes), or both. Entries used in the current frame are never evicted
(the frame's command buffer refers to them), so one frame may exceed the budget; the next frame trims.
Evicted values are closed; `on_evict` lets dependants go too (a descriptor set that names an image).
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable, Hashable
from typing import Generic, TypeVar

V = TypeVar("V")


class Cache(Generic[V]):
    def __init__(self, name: str, *, max_items: int | None = None, max_cost: int | None = None,
                 cost: Callable[[V], int] = lambda v: 0, close: Callable[[V], None] = lambda v: v.close(),
                 on_evict: Callable[[Hashable], None] | None = None):
        self.name, self.max_items, self.max_cost = name, max_items, max_cost
        self._cost, self._close, self._on_evict = cost, close, on_evict
        self._items: OrderedDict[Hashable, tuple[V, int]] = OrderedDict()
        self._used: set[Hashable] = set()         # keys used since begin_frame()
        self.total_cost = 0
        self.created = 0
        self.evicted = 0

    def begin_frame(self) -> None:
        self._used.clear()

    def get(self, key: Hashable, create: Callable[[], V]) -> V:
        if key in self._items:
            self._items.move_to_end(key)
            self._used.add(key)
            return self._items[key][0]
        value = create()
        c = int(self._cost(value))
        self._items[key] = (value, c)
        self._used.add(key)
        self.total_cost += c
        self.created += 1
        self._trim()
        return value

    def discard(self, predicate: Callable[[Hashable], bool]) -> None:
        """Drop (and close) every entry whose key matches, e.g. a texture whose file changed."""
        for key in [k for k in self._items if predicate(k)]:
            self._evict(key)

    def _trim(self) -> None:
        for key in list(self._items):
            over_count = self.max_items is not None and len(self._items) > self.max_items
            over_cost = self.max_cost is not None and self.total_cost > self.max_cost
            if not (over_count or over_cost):
                return
            if key not in self._used:
                self._evict(key)

    def _evict(self, key: Hashable) -> None:
        value, c = self._items.pop(key)
        self._used.discard(key)
        self.total_cost -= c
        self.evicted += 1
        if self._on_evict is not None:
            self._on_evict(key)
        self._close(value)

    def keys(self) -> list[Hashable]:
        """Least recently used first."""
        return list(self._items)

    def values(self) -> list[V]:
        return [v for v, _ in self._items.values()]

    def __len__(self) -> int:
        return len(self._items)

    def __contains__(self, key: Hashable) -> bool:
        return key in self._items

    def close(self) -> None:
        """Close everything, newest first."""
        for key in reversed(list(self._items)):
            value, _ = self._items.pop(key)
            self._close(value)
        self.total_cost = 0
        self._used.clear()
