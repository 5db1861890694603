"""Phase lines and the compile notice of the commands (``ehafdd._progress``).

The notice listens to numba's own ``numba:compile`` event, which numba triggers only on a real
compilation (a cache miss): it must appear once on a cold cache and never on a warm one.
"""

from __future__ import annotations

import io
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numba
import pytest

from ehafdd._progress import CompileNotice, Stages


def _fresh_kernel():  # a new dispatcher every call: never compiled, never cached
    @numba.njit(cache=False)
    def k(x):
        return 2.0 * x + 1.0

    return k


def test_notice_once_when_numba_compiles_and_never_without():
    buf = io.StringIO()
    with Stages("x", stream=buf, tty=False) as st:
        st.start("working")
        k1, k2 = _fresh_kernel(), _fresh_kernel()
        assert k1(1.0) == 3.0 and k2(2.0) == 5.0  # two compilations, one notice
        assert k1(3.0) == 7.0  # compiled already: nothing
    lines = buf.getvalue().splitlines()
    assert lines[0] == f"ehafdd x: {CompileNotice.MESSAGE}" and st.compiled
    assert sum(CompileNotice.MESSAGE in ln for ln in lines) == 1
    assert lines[1].startswith("ehafdd x: working: done in")
    buf = io.StringIO()
    with Stages("x", stream=buf, tty=False) as st:
        assert k1(4.0) == 9.0
    assert buf.getvalue() == "" and not st.compiled
    # quiet, or the notice off: nothing, and the listener is gone after the block
    for kw in ({"quiet": True}, {"compile_notice": False}):
        buf = io.StringIO()
        with Stages("x", stream=buf, tty=False, **kw):
            _fresh_kernel()(1.0)
        assert buf.getvalue() == ""
    buf = io.StringIO()
    _fresh_kernel()(1.0)
    assert buf.getvalue() == ""


def test_notice_on_a_cold_disk_cache_only(tmp_path: Path):
    """A ``cache=True`` kernel: the first process compiles (notice), the second loads (none)."""
    mod = tmp_path / "coldmod.py"
    mod.write_text("import numba\n\n@numba.njit(cache=True)\ndef k(x):\n    return x * x + 1.0\n")
    script = textwrap.dedent(
        """
        import sys
        from ehafdd._progress import Stages
        sys.path.insert(0, sys.argv[1])
        with Stages("t", tty=False):
            import coldmod
            assert coldmod.k(3.0) == 10.0
        """
    )
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    runs = [
        subprocess.run(
            [sys.executable, "-c", script, str(tmp_path)], capture_output=True, text=True, env=env, timeout=300
        )  # fmt: skip
        for _ in range(2)
    ]
    assert [r.returncode for r in runs] == [0, 0], [r.stderr for r in runs]
    assert CompileNotice.MESSAGE in runs[0].stderr
    assert CompileNotice.MESSAGE not in runs[1].stderr


def test_bench_prints_one_line_per_phase_when_not_a_terminal(capsys: pytest.CaptureFixture[str]):
    from ehafdd.cli import main

    rc = main(["bench", "--json", "--seconds", "0.03", "--repeats", "2", "--reference-steps", "5",
               "--strategies", "imm-ekf", "--no-filterpy"])  # fmt: skip
    assert rc == 0
    err = [ln for ln in capsys.readouterr().err.splitlines() if CompileNotice.MESSAGE not in ln]
    phases = [ln.split(": done in ")[0] for ln in err]
    assert phases == [
        "ehafdd bench: simulating 0.03 s of test1 on the rig",
        "ehafdd bench: setting up the product banks and their measurements",
        "ehafdd bench: first calls of 1 fast paths (numba compiles or loads its cache)",
        "ehafdd bench: round 1/2: fast path and pipeline 300 steps x 1, reference 5 steps",
        "ehafdd bench: round 2/2: fast path and pipeline 300 steps x 1",
    ]
    assert all(ln.endswith(" s") for ln in err)
