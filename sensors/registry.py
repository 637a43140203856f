"""Name -> object registries, so configs select implementations by name instead of if-chains.

The pluggable pieces of the sensor layer that configs pick by name (V2V delivery curves, V2V
extrapolation, render output formats) each live in one :class:`Registry`; an unknown name raises
:class:`~sensors.errors.UnknownNameError` listing the valid ones. The config fields that name them are
``Literal`` types (so :mod:`sensors.config` validates without importing the implementations); a test
checks that each lists exactly its registry's names.
"""

from __future__ import annotations

from typing import Generic, TypeVar

from sightline.sensors.errors import UnknownNameError

T = TypeVar("T")


class Registry(Generic[T]):
    """A named collection of implementations of one kind (``kind`` names it in error messages)."""

    def __init__(self, kind: str) -> None:
        self.kind = kind
        self._items: dict[str, T] = {}

    def register(self, name: str, item: T) -> T:
        """Add ``item`` under ``name`` (re-registering a name replaces it) and return it."""
        self._items[name] = item
        return item

    def names(self) -> tuple[str, ...]:
        """Registered names, sorted."""
        return tuple(sorted(self._items))

    def get(self, name: str) -> T:
        """The item registered as ``name``; :class:`UnknownNameError` (listing valid names) otherwise."""
        try:
            return self._items[name]
        except KeyError:
            raise UnknownNameError(
                f"unknown {self.kind} {name!r}; valid: {', '.join(self.names())}"
            ) from None

    def __contains__(self, name: object) -> bool:
        return name in self._items
