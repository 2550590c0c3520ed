"""Files people name on the command line: text read with one-line errors, and output places
checked before the work that fills them starts.

A finished mission, a sweep or a trained model must never be lost to a typo in an output path,
so every output (a picture, a report folder, a sweep folder, trained weights) is checked first:
the place must be one this process can write in, a file's format must be known from its
extension, and a folder given where a file is expected either gets a documented default name
or is refused. The functions return the path that will really be written, which is the one to
print. Nothing is created by a check.
"""

from __future__ import annotations

import errno
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path

from searchtrack.errors import ConfigError


def read_text(path: str | Path, what: str) -> str:
    """The UTF-8 text of ``path``; a missing, unreadable or non-text file is a
    :class:`ConfigError` naming the file and ``what`` it should have been."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such {what}") from None
    except IsADirectoryError:
        raise ConfigError(f"{path}: is a folder, not a {what}") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read {what} ({exc.strerror or exc})") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(
            f"{path}: not a UTF-8 text file, so not a {what} "
            f"(byte 0x{data[exc.start]:02x} at offset {exc.start})"
        ) from None


def _existing_ancestor(path: Path) -> Path:
    """The nearest folder above ``path`` (or ``path`` itself) that exists."""
    probe = path
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    return probe


def _check_writable_folder(folder: Path, flag: str, target: Path) -> None:
    """``target`` can be made inside ``folder``: ``folder``'s nearest existing ancestor is a
    folder we can create files in (probed with a temporary file, removed at once)."""
    base = _existing_ancestor(folder)
    if not base.is_dir():
        raise ConfigError(f"{flag} {target}: {base} is a file, not a folder")
    try:
        with tempfile.TemporaryFile(dir=base):
            pass
    except OSError as exc:
        # ENOENT here means a folder that holds no files (such as /proc).
        why = "it holds no files" if exc.errno == errno.ENOENT else exc.strerror or str(exc)
        raise ConfigError(f"{flag} {target}: cannot write in {base} ({why})") from None


def check_output_file(
    path: str | Path,
    flag: str,
    suffixes: Sequence[str],
    default_name: str | None = None,
) -> Path:
    """The file that writing to ``path`` will really create, checked before any work.

    Args:
        path: the path given (``flag`` names the option in messages).
        suffixes: the known formats, as lower-case extensions with the dot (``.png``).
        default_name: file name used when ``path`` is an existing folder (or ends with a
            slash); None refuses a folder.

    Raises:
        ConfigError: an unknown or missing extension, a folder where a file is expected, an
            existing file that cannot be replaced, or a place that cannot be written.
    """
    text = str(path)
    path = Path(path).expanduser()
    if path.is_dir() or text.endswith(("/", os.sep)):
        if default_name is None:
            raise ConfigError(f"{flag} {text}: is a folder; give a file name")
        path = path / default_name
    if path.suffix.lower() not in suffixes:
        known = ", ".join(suffixes)
        got = f"unknown extension {path.suffix!r}" if path.suffix else "no extension"
        raise ConfigError(f"{flag} {text}: {got}; the known formats are {known}")
    if path.is_dir():
        raise ConfigError(f"{flag} {path}: is a folder; give a file name")
    if path.exists() and not os.access(path, os.W_OK):
        raise ConfigError(f"{flag} {path}: exists and cannot be replaced (no write permission)")
    _check_writable_folder(path.parent, flag, path)
    return path


def check_output_dir(path: str | Path, flag: str) -> Path:
    """The folder ``path``, checked before any work: it is a folder or can be made one, and
    files can be written in it.

    Raises:
        ConfigError: ``path`` is a file, or it (or the folder it would be made in) is not
            writable.
    """
    path = Path(path).expanduser()
    if path.exists() and not path.is_dir():
        raise ConfigError(f"{flag} {path}: is a file, not a folder")
    _check_writable_folder(path, flag, path)
    return path
