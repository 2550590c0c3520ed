"""A registry of named factories (channel, sensor and target-motion models plug in this way)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Generic, TypeVar

from searchtrack.errors import ConfigError

F = TypeVar("F", bound=Callable[..., object])


class Registry(Generic[F]):
    """Factories by name; ``what`` names the kind in error messages ("channel model")."""

    def __init__(self, what: str, items: dict[str, F] | None = None) -> None:
        self.what = what
        self._items: dict[str, F] = dict(items or {})

    def register(self, name: str) -> Callable[[F], F]:
        """Decorator adding a factory under ``name``."""

        def add(factory: F) -> F:
            self._items[name] = factory
            return factory

        return add

    def names(self) -> list[str]:
        """Registered names, sorted."""
        return sorted(self._items)

    def get(self, name: str) -> F:
        """The factory of ``name``; an unknown name is a :class:`ConfigError` listing the
        known ones."""
        if name not in self._items:
            raise ConfigError(f"unknown {self.what} '{name}' (known: {', '.join(self.names())})")
        return self._items[name]
