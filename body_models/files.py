"""Output files: every write atomic and checked.

A result is written to a temporary file in the destination's own folder
(``.NAME.PID.tmpSUFFIX``, the suffix kept so that writers which choose a
format by extension still do), flushed to disk, checked (it exists and holds
what was written), then renamed over the destination. An interrupted write
leaves the destination as it was; the next write to the same destination
removes temporary files that a killed process left behind. A write that
cannot be made raises :class:`FileWriteError` (an ``OSError``), naming the
file and the reason, before any work is lost silently.

All three packages write through this module (``body_models`` is the lowest
layer, so ``labeler`` and ``layoutopt`` can import it).
"""
from __future__ import annotations

import contextlib
import os
from pathlib import Path

__all__ = ["FileWriteError", "check_output_path", "atomic_output", "write_text_atomic", "write_bytes_atomic"]


class FileWriteError(OSError):
    """An output file cannot be written (names the file and why)."""


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _remove_stale_temporaries(path: Path) -> None:
    """Remove ``.NAME.PID.tmp*`` files beside ``path`` whose process is gone."""
    try:
        siblings = list(path.parent.glob(f".{path.name}.*.tmp*"))
    except OSError:
        return
    for tmp in siblings:
        parts = tmp.name[len(path.name) + 2:].split(".", 1)
        if len(parts) != 2 or not parts[0].isdigit() or not parts[1].startswith("tmp"):
            continue
        if not _pid_alive(int(parts[0])):
            with contextlib.suppress(OSError):
                tmp.unlink()


def check_output_path(path, *, option: str = "--out", inputs=()) -> Path:
    """Check that ``path`` can be written as an output, before any work is done.

    Parameters
    ----------
    path : str or Path
        The output file.
    option : str
        Name of the option or parameter, for the message.
    inputs : sequence of str or Path
        Files the command reads: the output must not be one of them.

    Returns
    -------
    Path

    Raises
    ------
    FileWriteError
        ``path`` is a directory, its folder is missing or not writable, or it
        is one of ``inputs``.

    Examples
    --------
    >>> import tempfile
    >>> check_output_path(tempfile.mkdtemp())
    Traceback (most recent call last):
    ...
    body_models.files.FileWriteError: --out ...: expected a file name, got a directory
    """
    path = Path(path)
    if str(path) == "" or path.name == "":
        raise FileWriteError(f"{option}: expected a file name, got {str(path)!r}")
    if path.is_dir():
        raise FileWriteError(f"{option} {path}: expected a file name, got a directory")
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise FileWriteError(f"{option} {path}: expected a file in an existing folder, got no folder {folder}")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise FileWriteError(f"{option} {path}: expected a writable folder, got read-only {folder}")
    for other in inputs:
        if other is None:
            continue
        other = Path(other)
        same = False
        with contextlib.suppress(OSError):
            same = path.exists() and other.exists() and os.path.samefile(path, other)
        if same or path.resolve() == other.resolve():
            raise FileWriteError(f"{option} {path}: expected a new file, got the input {other} (it would be overwritten)")
    return path


@contextlib.contextmanager
def atomic_output(path, *, option: str = "output"):
    """Context manager giving a temporary path to write; renamed to ``path`` on success.

    Write the whole result to the yielded path inside the ``with`` block. On
    leaving it without an error the file is flushed to disk, checked to be
    non-empty, and renamed over ``path``; on an error it is removed and
    ``path`` is untouched.

    Parameters
    ----------
    path : str or Path
        Destination.
    option : str
        Name of the output, for messages.

    Yields
    ------
    Path
        Temporary file in the destination's folder, with its suffix.

    Raises
    ------
    FileWriteError
        The folder is missing or not writable, the writer produced nothing,
        or the rename failed.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> dest = pathlib.Path(tempfile.mkdtemp()) / "a.txt"
    >>> with atomic_output(dest) as tmp:
    ...     _ = tmp.write_text("hello")
    >>> dest.read_text()
    'hello'
    """
    path = check_output_path(path, option=option)
    _remove_stale_temporaries(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp{path.suffix}")
    try:
        yield tmp
        if not tmp.is_file():
            raise FileWriteError(f"{option} {path}: the writer produced no file")
        size = tmp.stat().st_size
        if size == 0:
            raise FileWriteError(f"{option} {path}: the writer produced an empty file")
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except FileWriteError:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    except OSError as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise FileWriteError(f"{option} {path}: cannot write ({exc.strerror or exc})") from exc
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    if not path.is_file() or path.stat().st_size != size:
        raise FileWriteError(f"{option} {path}: expected {size} bytes after the write, got "
                             f"{path.stat().st_size if path.exists() else 'no file'}")


def write_bytes_atomic(path, data: bytes, *, option: str = "output") -> Path:
    """Write ``data`` to ``path`` atomically and check it (see :func:`atomic_output`).

    Returns
    -------
    Path
    """
    with atomic_output(path, option=option) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(data)
    return Path(path)


def write_text_atomic(path, text: str, *, option: str = "output", encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically and check it (see :func:`atomic_output`).

    Returns
    -------
    Path

    Examples
    --------
    >>> import tempfile, pathlib
    >>> p = write_text_atomic(pathlib.Path(tempfile.mkdtemp()) / "r.json", "{}\\n")
    >>> p.read_text()
    '{}\\n'
    """
    return write_bytes_atomic(path, text.encode(encoding), option=option)
