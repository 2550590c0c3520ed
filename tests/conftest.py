"""Session set-up shared by every test."""

from __future__ import annotations

import os
import shutil
import tempfile

import pytest

from searchtrack.world import cache

_SAVED = "_searchtrack_saved_cache_dir"


def pytest_configure(config: pytest.Config) -> None:
    """Point the map-data disk cache at a fresh folder for this session (worker processes
    inherit it), so tests never read or write the user's cache."""
    setattr(config, _SAVED, os.environ.get(cache.ENV_VAR))
    os.environ[cache.ENV_VAR] = tempfile.mkdtemp(prefix="searchtrack-test-cache-")


def pytest_unconfigure(config: pytest.Config) -> None:
    folder = os.environ.pop(cache.ENV_VAR, None)
    if folder:
        shutil.rmtree(folder, ignore_errors=True)
    saved = getattr(config, _SAVED, None)
    if saved is not None:
        os.environ[cache.ENV_VAR] = saved
