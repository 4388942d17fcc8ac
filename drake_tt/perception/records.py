"""An append-only record kept in a Drake system's abstract state at constant cost.

Drake copies a system's abstract state (through ``copy.deepcopy`` for Python values) on
every update event. A plain list that grows with the run is copied whole every frame, so
a run's cost grows with the square of its length. :class:`Record` shares its items
between copies and holds only its own length: appending is O(1); a copy whose owner goes
its own way (a cloned context advanced separately) forks the items on its first append,
so no copy ever sees another's entries.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field


class _SharedItems:
    """The items' list, the same object in every copy of the state that holds it."""

    __slots__ = ("items",)

    def __init__(self, items: list | None = None):
        self.items = [] if items is None else items

    def __copy__(self) -> _SharedItems:
        return self

    def __deepcopy__(self, memo) -> _SharedItems:
        return self


@dataclass(frozen=True)
class Record:
    """An immutable view of the first ``length`` entries of shared items. Entries must
    not be changed after they are appended."""

    _shared: _SharedItems = field(default_factory=_SharedItems)
    length: int = 0

    def append(self, item) -> Record:
        """A record with ``item`` after this one's entries (this one is unchanged)."""
        shared = self._shared
        if len(shared.items) != self.length:  # another copy appended first: fork
            shared = _SharedItems(shared.items[: self.length])
        shared.items.append(item)
        return Record(shared, self.length + 1)

    def __len__(self) -> int:
        return self.length

    def __iter__(self) -> Iterator:
        return iter(self._shared.items[: self.length])

    def to_list(self) -> list:
        return self._shared.items[: self.length]
