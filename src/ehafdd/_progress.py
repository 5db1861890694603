"""Phase reporting of the commands on stderr, and the numba cold-cache notice.

:class:`Stages` names every phase of a command.  On a terminal each phase is printed as it
starts (progress bars of long phases appear below it); when stderr is not a terminal (a
log file, CI) progress bars are off and one line is printed per finished phase with its
duration, so a redirected run is never silent for a whole phase without saying why.

The numba kernels are compiled on first use and cached next to their modules (every
kernel is ``cache=True``), so compiling happens once per install or update.
:class:`CompileNotice` (on by default in :class:`Stages`) says so when it happens, so that a
command never pauses without a word.
"""

from __future__ import annotations

import sys
import time
from typing import IO, Any

__all__ = ["Stages", "CompileNotice"]


class Stages:
    """Announce the phases of a command on stderr.

    Parameters
    ----------
    command : str
        Command name, the prefix of every line (``ehafdd <command>: ...``).
    quiet : bool
        Print nothing.
    stream : text stream, optional
        Default ``sys.stderr``.
    tty : bool, optional
        Force terminal / non-terminal behaviour (default: ``stream.isatty()``).
    compile_notice : bool
        While the reporter is entered, say when numba starts compiling (:class:`CompileNotice`).

    Examples
    --------
    >>> import io
    >>> buf = io.StringIO()
    >>> with Stages("demo", stream=buf, tty=False) as st:
    ...     st.start("reading")
    ...     st.start("writing")
    >>> [line.split(" in ")[0] for line in buf.getvalue().splitlines()]
    ['ehafdd demo: reading: done', 'ehafdd demo: writing: done']
    """

    def __init__(
        self,
        command: str,
        quiet: bool = False,
        stream: IO[str] | None = None,
        tty: bool | None = None,
        compile_notice: bool = True,
    ):
        self.command = command
        self.quiet = quiet
        self.stream = stream if stream is not None else sys.stderr
        if tty is None:
            try:
                tty = bool(self.stream.isatty())
            except (AttributeError, ValueError):
                tty = False
        self.tty = tty
        self.current: str | None = None
        self.t0 = 0.0
        self.started = time.perf_counter()
        self._notice = CompileNotice(self) if compile_notice and not quiet else None

    def _write(self, text: str) -> None:
        if self.quiet:
            return
        try:
            self.stream.write(text)
            self.stream.flush()
        except (OSError, ValueError):  # closed or broken stderr: reporting must never fail a run
            pass

    def note(self, text: str) -> None:
        """Print one line now (a notice such as the kernel compilation).

        Parameters
        ----------
        text : str
        """
        self._write(f"ehafdd {self.command}: {text}\n")

    def start(self, what: str) -> None:
        """Finish the current phase (if any) and begin ``what``.

        Parameters
        ----------
        what : str
            The phase, e.g. ``'reading run.csv'``.
        """
        self.done()
        self.current = what
        self.t0 = time.perf_counter()
        if self.tty:
            self._write(f"ehafdd {self.command}: {what} ...\n")

    def done(self) -> None:
        """Finish the current phase: one line with its duration when stderr is not a terminal."""
        if self.current is None:
            return
        dt = time.perf_counter() - self.t0
        if not self.tty:
            self._write(f"ehafdd {self.command}: {self.current}: done in {dt:.1f} s\n")
        self.current = None

    @property
    def elapsed_s(self) -> float:
        """Seconds since the reporter was made."""
        return time.perf_counter() - self.started

    @property
    def compiled(self) -> bool:
        """Whether numba compiled anything while the reporter was entered."""
        return self._notice is not None and self._notice.count > 0

    def __enter__(self) -> Stages:
        if self._notice is not None:
            self._notice.__enter__()
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        if self._notice is not None:
            self._notice.__exit__(exc_type, exc, tb)
        if exc_type is None:
            self.done()
        else:
            self.current = None


class CompileNotice:
    """Say once, when it starts, that numba compiles (a cache miss), through ``stages``.

    A listener on numba's ``numba:compile`` event, which numba triggers only when it really
    compiles: a kernel loaded from its on-disk cache (every ehafdd kernel is
    ``cache=True``) triggers nothing.  So the notice appears exactly on a cold cache (the
    first run after installing or updating, or after the source of a kernel changed) and
    never on a warm one, without guessing from cache files.

    Parameters
    ----------
    stages : Stages
        Where the notice is printed (:meth:`Stages.note`).
    """

    MESSAGE = (
        "compiling the numba kernels (first run after installing or updating ehafdd; "
        "cached for later runs, this takes up to a minute)"
    )

    def __init__(self, stages: Stages):
        self.stages = stages
        self.count = 0
        self._listener: Any = None

    def __enter__(self) -> CompileNotice:
        from numba.core import event  # numba only when a command runs (``ehafdd --help`` stays fast)

        notice = self

        class _Listener(event.Listener):  # type: ignore[misc]
            def on_start(self, ev: Any) -> None:
                notice.count += 1
                if notice.count == 1:
                    notice.stages.note(CompileNotice.MESSAGE)

            def on_end(self, ev: Any) -> None:
                pass

        self._listener = _Listener()
        event.register("numba:compile", self._listener)
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        if self._listener is not None:
            from numba.core import event

            event.unregister("numba:compile", self._listener)
            self._listener = None
