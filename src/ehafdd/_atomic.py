"""Atomic output files: write to a temporary file beside the target, then rename.

A reader of ``path`` sees either the previous complete file or the new complete
file, never a partial one (``os.replace`` is atomic on POSIX and on Windows when
both paths are on the same volume, which they are: the temporary file lives in the
target's directory).  If the writing process is killed (SIGKILL, power loss) the
target is untouched and only a hidden temporary ``.<name>.<pid>.tmp`` remains;
the next atomic write to the same target removes such leftovers of dead
processes.

Examples
--------
>>> import tempfile, os
>>> d = tempfile.mkdtemp()
>>> with atomic_path(os.path.join(d, "out.txt")) as tmp:
...     _ = open(tmp, "w").write("complete")
>>> open(os.path.join(d, "out.txt")).read()
'complete'
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path

__all__ = ["atomic_path", "atomic_write_text", "atomic_write_bytes", "temp_path_for", "remove_stale_temps"]


def temp_path_for(path: str | os.PathLike[str], pid: int | None = None) -> Path:
    """The temporary file used while ``path`` is being written by process ``pid``."""
    p = Path(path)
    return p.with_name(f".{p.name}.{os.getpid() if pid is None else pid}.tmp")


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
    """Remove temporaries of ``path`` left by processes that no longer run; return them."""
    p = Path(path)
    removed: list[Path] = []
    parent = p.parent if str(p.parent) else Path(".")
    prefix = f".{p.name}."
    try:
        entries = list(parent.iterdir())
    except OSError:
        return removed
    for q in entries:
        name = q.name
        if not (name.startswith(prefix) and name.endswith(".tmp")):
            continue
        pid_txt = name[len(prefix) : -len(".tmp")]
        if not pid_txt.isdigit() or int(pid_txt) == os.getpid() or _pid_alive(int(pid_txt)):
            continue
        with contextlib.suppress(OSError):
            q.unlink()
            removed.append(q)
    return removed


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Context manager yielding a temporary path that replaces ``path`` on success.

    On an exception inside the block the temporary file is removed and ``path`` is
    left as it was.  The directory of ``path`` must exist.

    Parameters
    ----------
    path : path-like
        Final output file.

    Yields
    ------
    pathlib.Path
        Where to write; it does not exist yet.
    """
    target = Path(path)
    remove_stale_temps(target)
    tmp = temp_path_for(target)
    with contextlib.suppress(FileNotFoundError):
        tmp.unlink()
    try:
        yield tmp
        if not tmp.exists():
            raise FileNotFoundError(f"atomic write of {target}: nothing was written to {tmp}")
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        fh.write(data)


def atomic_write_text(path: str | os.PathLike[str], text: str, encoding: str = "utf-8") -> None:
    """Write ``text`` to ``path`` atomically."""
    atomic_write_bytes(path, text.encode(encoding))
