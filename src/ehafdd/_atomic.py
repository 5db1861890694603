"""The one atomic writer of ehafdd: a temporary file beside the target, then a rename.

A reader of ``path`` sees either the previous complete file or the new complete file,
never a partial one (``os.replace`` is atomic on POSIX, and on Windows when both paths
are on one volume, which they are: the temporary file lives in the target's folder).

Safety rules, the same for every output of every command:

* the temporary file ``.<name>.<pid>.<random>.tmp`` is created exclusively
  (``O_CREAT | O_EXCL | O_NOFOLLOW``) with an unpredictable name, so nothing planted in
  advance (a file, a symbolic link) is ever opened or followed;
* the target is never opened: the complete temporary file is flushed, ``fsync``-ed and
  renamed over it.  A rename replaces a directory entry; if the target is a symbolic
  link, the link itself would be replaced, never the file it points to.  The commands
  go further and refuse a symbolic link as an output path before any work starts
  (:func:`check_output_path`), because silently replacing a link a user made on
  purpose is a surprise too;
* a process killed mid-write (SIGKILL, power loss) leaves the target untouched and at
  most its temporary file; the next write to the same target removes the temporaries
  of processes that no longer run (:func:`remove_stale_temps`).

Examples
--------
>>> import tempfile, os
>>> d = tempfile.mkdtemp()
>>> with atomic_open(os.path.join(d, "out.txt")) as fh:
...     _ = fh.write(b"complete")
>>> open(os.path.join(d, "out.txt")).read()
'complete'
"""

from __future__ import annotations

import contextlib
import os
import re
import secrets
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

from .errors import OutputError

__all__ = [
    "AtomicWriter",
    "atomic_open",
    "atomic_path",
    "atomic_write_text",
    "atomic_write_bytes",
    "save_figure",
    "write_csv",
    "temp_path_for",
    "remove_stale_temps",
    "check_output_path",
]

_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)
_CLOEXEC = getattr(os, "O_CLOEXEC", 0)
_BINARY = getattr(os, "O_BINARY", 0)


def temp_path_for(path: str | os.PathLike[str], pid: int | None = None) -> Path:
    """A fresh, unpredictable temporary path beside ``path`` for process ``pid`` (not created).

    Parameters
    ----------
    path : path-like
        The final output file.
    pid : int, optional
        Process id written into the name (default: this process), used to tell stale
        temporaries from live ones.
    """
    p = Path(path)
    return p.with_name(f".{p.name}.{os.getpid() if pid is None else pid}.{secrets.token_hex(8)}.tmp")


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    except OSError:
        return False
    return True


def remove_stale_temps(path: str | os.PathLike[str]) -> list[Path]:
    """Remove temporaries of ``path`` left by processes that no longer run; return them.

    Both the names of this writer (``.<name>.<pid>.<hex>.tmp``) and of earlier releases
    (``.<name>.<pid>.tmp``) are recognised; a symbolic link with such a name is removed
    as a link (never followed).

    Parameters
    ----------
    path : path-like
        The output file whose temporaries are looked for.
    """
    p = Path(path)
    removed: list[Path] = []
    parent = p.parent if str(p.parent) else Path(".")
    pattern = re.compile(re.escape(f".{p.name}.") + r"(\d+)(?:\.[0-9a-f]{16})?\.tmp")
    try:
        entries = list(os.scandir(parent))
    except OSError:
        return removed
    for entry in entries:
        m = pattern.fullmatch(entry.name)
        if not m:
            continue
        pid = int(m.group(1))
        if pid == os.getpid() or _pid_alive(pid):
            continue
        with contextlib.suppress(OSError):
            if entry.is_dir(follow_symlinks=False):
                continue
            os.unlink(entry.path)
            removed.append(Path(entry.path))
    return removed


def _create_exclusive(tmp: Path) -> int:
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | _NOFOLLOW | _CLOEXEC | _BINARY
    return os.open(tmp, flags, 0o666)


def _fsync_dir(folder: Path) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


class AtomicWriter:
    """An output file written through an exclusive temporary file and renamed on :meth:`commit`.

    For writers that stream (row groups appended over a long run); :func:`atomic_open`
    wraps it for the common case.

    Parameters
    ----------
    path : path-like
        Final output file; its folder must exist.

    Attributes
    ----------
    path : pathlib.Path
        Final output file.
    tmp : pathlib.Path
        The temporary file (exists from construction until commit or abort).
    file : binary file object
        Open for writing at the start of ``tmp``.
    """

    def __init__(self, path: str | os.PathLike[str]):
        self.path = Path(path)
        remove_stale_temps(self.path)
        for _ in range(16):
            self.tmp = temp_path_for(self.path)
            try:
                fd = _create_exclusive(self.tmp)
                break
            except FileExistsError:
                continue
            except FileNotFoundError:
                raise OutputError(f"{self.path}: folder {self.path.parent} does not exist") from None
            except OSError as exc:
                raise OutputError(f"{self.path}: cannot write in {self.path.parent}: {exc.strerror}") from None
        else:  # pragma: no cover - 16 collisions of 64 random bits
            raise OutputError(f"{self.path}: cannot create a temporary file")
        self.file: IO[bytes] = os.fdopen(fd, "wb")
        self.done = False

    def commit(self) -> Path:
        """Flush, fsync, close and rename the temporary file onto :attr:`path`; return it."""
        if self.done:
            raise OutputError(f"{self.path}: already committed or aborted")
        try:
            if not self.file.closed:
                self.file.flush()
                os.fsync(self.file.fileno())
                self.file.close()
            os.replace(self.tmp, self.path)
        except BaseException:
            self.abort()
            raise
        self.done = True
        _fsync_dir(self.path.parent)
        return self.path

    def abort(self) -> None:
        """Close and delete the temporary file (idempotent)."""
        with contextlib.suppress(Exception):
            self.file.close()
        with contextlib.suppress(OSError):
            os.unlink(self.tmp)
        self.done = True

    def __enter__(self) -> AtomicWriter:
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        if exc_type is not None:
            self.abort()
        elif not self.done:
            self.commit()


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike[str]) -> Iterator[IO[bytes]]:
    """Context manager yielding a binary file whose content replaces ``path`` on success.

    On an exception inside the block the temporary file is removed and ``path`` is left
    as it was.

    Parameters
    ----------
    path : path-like
        Final output file; its folder must exist.

    Yields
    ------
    binary file object
    """
    w = AtomicWriter(path)
    try:
        yield w.file
    except BaseException:
        w.abort()
        raise
    w.commit()


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Context manager yielding the (exclusively created, empty) temporary path for writers
    that need a file name; the file replaces ``path`` on success.

    Prefer :func:`atomic_open` where the writer takes a file object.

    Parameters
    ----------
    path : path-like
        Final output file; its folder must exist.

    Yields
    ------
    pathlib.Path
    """
    w = AtomicWriter(path)
    w.file.close()
    try:
        yield w.tmp
        if os.path.islink(w.tmp) or not os.path.isfile(w.tmp):
            raise OutputError(f"{w.path}: the temporary file {w.tmp} was replaced while writing")
        with open(w.tmp, "rb+") as fh:
            os.fsync(fh.fileno())
    except BaseException:
        w.abort()
        raise
    w.commit()


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` atomically.

    Parameters
    ----------
    path : path-like
    data : bytes
    """
    with atomic_open(path) as fh:
        fh.write(data)


def atomic_write_text(path: str | os.PathLike[str], text: str, encoding: str = "utf-8") -> None:
    """Write ``text`` to ``path`` atomically.

    Parameters
    ----------
    path : path-like
    text : str
    encoding : str
    """
    atomic_write_bytes(path, text.encode(encoding))


def save_figure(fig: Any, path: str | os.PathLike[str], **kw: Any) -> None:
    """Save a matplotlib figure atomically (format from the extension, default PNG).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    path : path-like
    **kw
        Passed to ``fig.savefig`` (``dpi=``...); ``format=`` overrides the extension.

    Examples
    --------
    >>> import tempfile, os, matplotlib
    >>> matplotlib.use("Agg")
    >>> import matplotlib.pyplot as plt
    >>> fig = plt.figure(figsize=(1, 1))
    >>> p = os.path.join(tempfile.mkdtemp(), "f.png")
    >>> save_figure(fig, p)
    >>> open(p, "rb").read(4)
    b'\\x89PNG'
    >>> plt.close(fig)
    """
    fmt = kw.pop("format", None) or Path(path).suffix.lstrip(".").lower() or "png"
    with atomic_open(path) as fh:
        fig.savefig(fh, format=fmt, **kw)


def write_csv(frame: Any, path: str | os.PathLike[str], **kw: Any) -> Path:
    """Write a pandas DataFrame as CSV to ``path`` atomically; return the path.

    Parameters
    ----------
    frame : pandas.DataFrame
    path : path-like
        Final output file; its folder must exist.
    **kw
        Passed to ``frame.to_csv`` (``index=False`` unless given).

    Examples
    --------
    >>> import tempfile, os, pandas as pd
    >>> p = os.path.join(tempfile.mkdtemp(), "t.csv")
    >>> _ = write_csv(pd.DataFrame({"a": [1, 2]}), p)
    >>> open(p).read().split()
    ['a', '1', '2']
    """
    kw.setdefault("index", False)
    atomic_write_text(path, frame.to_csv(**kw))
    return Path(path)


def check_output_path(
    path: str | os.PathLike[str],
    option: str = "--out",
    suffixes: tuple[str, ...] | None = None,
    inputs: tuple[str | os.PathLike[str], ...] = (),
) -> Path:
    """Check before any work that ``path`` can be written; return it as a Path.

    Refused, each with one line naming the option: an unsupported extension, a folder
    that does not exist or is a file, a folder without write permission, a target that
    is a folder or a symbolic link, and a target that is one of ``inputs``.

    Parameters
    ----------
    path : path-like
        The output file.
    option : str
        The option that named it (for the message).
    suffixes : tuple of str, optional
        Accepted extensions (lower case, with the dot).
    inputs : tuple of path-like
        Input files the output must not replace.

    Raises
    ------
    OutputError
    """
    s = os.fspath(path)
    if not s:
        raise OutputError(f"{option}: empty path")
    p = Path(s)
    if suffixes is not None and p.suffix.lower() not in suffixes:
        raise OutputError(f"{option} {s}: unsupported extension {p.suffix!r} (use {' or '.join(suffixes)})")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.exists():
        # a file somewhere up the path, or simply a missing folder
        q = parent
        while not q.exists() and q != q.parent:
            q = q.parent
        if q.exists() and not q.is_dir():
            raise OutputError(f"{option} {s}: {q} is a file, not a folder")
        raise OutputError(f"{option} {s}: folder {parent} does not exist")
    if not parent.is_dir():
        raise OutputError(f"{option} {s}: {parent} is a file, not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"{option} {s}: folder {parent} is not writable")
    if p.is_symlink():
        raise OutputError(f"{option} {s}: is a symbolic link; give the real path (outputs never follow links)")
    if p.is_dir():
        raise OutputError(f"{option} {s}: is a folder, not a file")
    for inp in inputs:
        if inp is None or os.fspath(inp) in ("", "-"):
            continue
        same = os.path.abspath(inp) == os.path.abspath(s)
        with contextlib.suppress(OSError):
            same = same or (p.exists() and os.path.samefile(inp, s))
        if same:
            raise OutputError(f"{option} {s} is the input log; choose another file")
    return p
