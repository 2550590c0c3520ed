"""Errors raised for bad input.

Every error a user can cause (a malformed map, an impossible scenario, an unknown name) is a
:class:`SearchtrackError`. The command line turns it into one line on stderr and exit code 2.
"""

from __future__ import annotations


class SearchtrackError(Exception):
    """Base class for errors caused by bad input; the message is meant for people."""


class MapError(SearchtrackError):
    """A map file that cannot be read or parsed (the message names the file and line)."""


class ConfigError(SearchtrackError):
    """A scenario, method or sweep configuration that is malformed or impossible."""


class FileFormatError(SearchtrackError):
    """A data file that is not what it should be: a results store that is not an SQLite
    database, is damaged or has another schema; replayed trajectories or predictor weights of
    the wrong layout. The message names the file and what is wrong; the file is left as it
    is."""


class UnknownNameError(SearchtrackError):
    """An environment, method, predictor or preset name that is not registered."""

    def __init__(self, kind: str, name: str, known: list[str] | tuple[str, ...]) -> None:
        super().__init__(f"unknown {kind} {name!r}; known: {', '.join(sorted(known))}")
        self.kind = kind
        self.name = name
        self.known = tuple(known)
