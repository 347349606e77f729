"""Registries of interchangeable stages (planners, backends, contact localizers, predictors),
by name.

Each entry pairs a factory with the frozen dataclass of its settings, so that a runner can
build the settings from a config and the stage from the settings, and an unknown name is an
error that lists what is registered. The built-in stages are registered in one place,
`blindjax.stages`.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable


@dataclasses.dataclass(frozen=True)
class Entry:
    name: str
    factory: Callable[..., Any]
    config: type
    doc: str = ""


class Registry:
    """Named stages of one kind (e.g. "backend"); `register` adds one, `get` looks it up."""

    def __init__(self, kind: str):
        self.kind = kind
        self._entries: dict[str, Entry] = {}

    def register(self, name: str, factory: Callable[..., Any], config: type, doc: str = ""):
        if name in self._entries:
            raise ValueError(f"{self.kind} {name!r} is registered already")
        self._entries[name] = Entry(name, factory, config, doc)

    def names(self) -> tuple[str, ...]:
        return tuple(sorted(self._entries))

    def get(self, name: str) -> Entry:
        if name not in self._entries:
            raise ValueError(f"unknown {self.kind} {name!r}; registered: {', '.join(self.names())}")
        return self._entries[name]

    def config(self, name: str, **settings):
        """The entry's settings dataclass built from `settings` (its defaults elsewhere)."""
        return self.get(name).config(**settings)

    def make(self, name: str, *args, config=None):
        """The stage `name` built by its factory from `args` (e.g. grid, robot) and `config`,
        its settings dataclass (None = the defaults)."""
        entry = self.get(name)
        if config is not None and not isinstance(config, entry.config):
            raise TypeError(f"{self.kind} {name!r} takes a {entry.config.__name__}, "
                            f"got {type(config).__name__}")
        return entry.factory(*args, entry.config() if config is None else config)
