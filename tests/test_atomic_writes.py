"""Every file the library writes goes through the one atomic writer (:mod:`ehafdd._atomic`).

An AST walk over ``src/ehafdd`` finds every call that writes a file (``savefig``, the pandas
``to_*`` writers, ``np.save*``, Parquet writers, ``Path.write_text``, ``json.dump``,
``open(..., "w")``) and accepts it only when its destination is provably an atomic
writer's temporary (a name bound by ``with atomic_open(...)``/``atomic_path(...)``, the
``.file`` of an ``AtomicWriter``) or an in-memory buffer.  A new direct write to a user path
fails this test, so the symlink/partial-file safety of every output cannot regress.

The behavioural half: a ``plot(path=...)`` aimed at a symbolic link never writes through
the link, and a failing save leaves neither a partial file nor a temporary.
"""

from __future__ import annotations

import ast
import os
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "ehafdd"

# method name -> index of the destination among the positional arguments, keyword names
WRITERS: dict[str, tuple[int, tuple[str, ...]]] = {
    "savefig": (0, ("fname",)),
    "to_csv": (0, ("path_or_buf",)),
    "to_parquet": (0, ("path",)),
    "to_feather": (0, ("path",)),
    "to_excel": (0, ("excel_writer",)),
    "to_hdf": (0, ("path_or_buf",)),
    "to_pickle": (0, ("path",)),
    "to_html": (0, ("buf",)),
    "to_json": (0, ("path_or_buf",)),
    "save": (0, ("file",)),
    "savez": (0, ("file",)),
    "savez_compressed": (0, ("file",)),
    "savetxt": (0, ("fname",)),
    "ParquetWriter": (0, ("where",)),
    "write_table": (1, ("where",)),
    "dump": (1, ("fp",)),
}
RECEIVER_WRITERS = {"write_text", "write_bytes"}  # Path(dest).write_text(...)
ATOMIC_CONTEXTS = {"atomic_open", "atomic_path"}
BUFFERS = {"BytesIO", "StringIO"}

# Deliberate exceptions, each with its reason.  (module, enclosing function, call)
ALLOWED = {
    # an append-only JSON-lines event log that a follower reads while it grows: append, not replace
    ("cli/cmd_monitor.py", "run", "open"),
}


def _name(node: ast.AST) -> str | None:
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        return node.attr
    return None


def _unwrap(node: ast.AST) -> ast.AST:
    """``Path(x)``, ``str(x)``, ``os.fspath(x)`` -> ``x``."""
    while isinstance(node, ast.Call) and _name(node.func) in {"Path", "str", "fspath"} and len(node.args) == 1:
        node = node.args[0]
    return node


class _Scan(ast.NodeVisitor):
    def __init__(self, module: str, tree: ast.Module):
        self.module = module
        self.bad: list[str] = []
        self.func: list[str] = ["<module>"]
        self.safe: list[set[str]] = [set()]
        self.writers: list[set[str]] = [set()]
        # self.<attr> = AtomicWriter(...) anywhere in the module
        self.self_writers = {
            t.attr
            for n in ast.walk(tree)
            if isinstance(n, ast.Assign) and isinstance(n.value, ast.Call) and _name(n.value.func) == "AtomicWriter"
            for t in n.targets
            if isinstance(t, ast.Attribute)
        }

    def visit_FunctionDef(self, node: ast.FunctionDef | ast.AsyncFunctionDef) -> None:
        safe: set[str] = set()
        writers: set[str] = set()
        for n in ast.walk(node):
            if isinstance(n, ast.With | ast.AsyncWith):
                for item in n.items:
                    call = item.context_expr
                    if isinstance(call, ast.Call) and isinstance(item.optional_vars, ast.Name):
                        if _name(call.func) in ATOMIC_CONTEXTS:
                            safe.add(item.optional_vars.id)
                        elif _name(call.func) == "AtomicWriter":
                            writers.add(item.optional_vars.id)
            if isinstance(n, ast.Assign) and isinstance(n.value, ast.Call):
                fn = _name(n.value.func)
                for t in n.targets:
                    if isinstance(t, ast.Name) and fn in BUFFERS:
                        safe.add(t.id)
                    if isinstance(t, ast.Name) and fn == "AtomicWriter":
                        writers.add(t.id)
        # names visible from the enclosing function too (closures)
        self.func.append(node.name)
        self.safe.append(safe | self.safe[-1])
        self.writers.append(writers | self.writers[-1])
        self.generic_visit(node)
        self.func.pop()
        self.safe.pop()
        self.writers.pop()

    visit_AsyncFunctionDef = visit_FunctionDef  # type: ignore[assignment]

    def _ok(self, dest: ast.AST) -> bool:
        dest = _unwrap(dest)
        if isinstance(dest, ast.Name):
            return dest.id in self.safe[-1]
        if isinstance(dest, ast.Attribute) and dest.attr == "file":
            base = dest.value
            if isinstance(base, ast.Name):
                return base.id in self.writers[-1]
            if isinstance(base, ast.Attribute) and isinstance(base.value, ast.Name) and base.value.id == "self":
                return base.attr in self.self_writers
        return False

    @staticmethod
    def _is_writer(fn: str, base: ast.AST) -> bool:
        """Module functions count only on their module (``np.save``, ``json.dump``, ``pq.write_table``)."""
        if fn in {"save", "savez", "savez_compressed", "savetxt"}:
            return _name(base) in {"np", "numpy"}
        if fn == "dump":
            return _name(base) == "json"
        if fn in {"write_table", "ParquetWriter"}:
            return _name(base) in {"pq", "parquet"}
        return True

    def visit_Call(self, node: ast.Call) -> None:
        fn = _name(node.func)
        dest: ast.AST | None = None
        where = f"{self.module}:{node.lineno} in {self.func[-1]}()"
        if fn == "open" and isinstance(node.func, ast.Name):
            mode = (
                node.args[1] if len(node.args) > 1 else next((k.value for k in node.keywords if k.arg == "mode"), None)
            )
            writes = mode is not None and not (
                isinstance(mode, ast.Constant) and isinstance(mode.value, str) and not set(mode.value) & set("wax+")
            )
            if writes and node.args:
                dest = node.args[0]
        elif fn in RECEIVER_WRITERS and isinstance(node.func, ast.Attribute):
            dest = node.func.value
        elif fn in WRITERS and isinstance(node.func, ast.Attribute) and self._is_writer(fn, node.func.value):
            i, kws = WRITERS[fn]
            dest = node.args[i] if len(node.args) > i else next((k.value for k in node.keywords if k.arg in kws), None)
        if dest is not None and not self._ok(dest) and (self.module, self.func[-1], fn) not in ALLOWED:
            self.bad.append(f"{where}: {fn}({ast.unparse(dest)}) writes a file outside ehafdd._atomic")
        self.generic_visit(node)


def _scan_source(module: str, text: str) -> list[str]:
    tree = ast.parse(text)
    s = _Scan(module, tree)
    s.visit(tree)
    return s.bad


def test_every_file_write_goes_through_the_atomic_writer() -> None:
    bad: list[str] = []
    for path in sorted(SRC.rglob("*.py")):
        rel = path.relative_to(SRC).as_posix()
        if rel == "_atomic.py":
            continue
        bad += _scan_source(rel, path.read_text(encoding="utf-8"))
    assert not bad, "direct file writes (use ehafdd._atomic.save_figure / write_csv / atomic_open):\n" + "\n".join(bad)


@pytest.mark.parametrize(
    "code",
    [
        "def f(fig, path):\n    fig.savefig(path, dpi=100)\n",
        "def f(df, p):\n    df.to_csv(p, index=False)\n",
        "def f(df, p):\n    df.to_parquet(path=p)\n",
        "def f(a, p):\n    np.savez_compressed(p, a=a)\n",
        "def f(t, p):\n    pq.write_table(t, p)\n",
        "def f(p):\n    Path(p).write_text('x')\n",
        "def f(p, obj):\n    with open(p, 'w') as fh:\n        json.dump(obj, fh)\n",
        "def f(p, mode):\n    open(p, mode)\n",
        "def f(s, p):\n    pq.ParquetWriter(str(p), s)\n",
    ],
)
def test_the_scan_catches_direct_writes(code: str) -> None:
    """The detector is not vacuous: each classic direct write is reported."""
    assert _scan_source("x.py", code)


@pytest.mark.parametrize(
    "code",
    [
        "def f(fig, path):\n    with atomic_open(path) as fh:\n        fig.savefig(fh, format='png')\n",
        "def f(df, p):\n    with atomic_path(p) as tmp:\n        df.to_csv(tmp, index=False)\n",
        "def f(fig):\n    buf = io.BytesIO()\n    fig.savefig(buf, format='png')\n",
        "def f(t, p):\n    w = AtomicWriter(p)\n    pq.ParquetWriter(w.file, t.schema)\n",
        "def f(df):\n    return df.to_csv(index=False)\n",
        "def f(p):\n    with open(p, 'rb') as fh:\n        return fh.read()\n",
        "class A:\n    def __init__(self, p):\n        self._w = AtomicWriter(p)\n"
        "    def put(self, s):\n        pq.ParquetWriter(self._w.file, s)\n",
    ],
)
def test_the_scan_accepts_atomic_and_in_memory_writes(code: str) -> None:
    assert not _scan_source("x.py", code)


# --------------------------------------------------------------------------- behaviour


def _planted_link(tmp_path: Path, name: str) -> tuple[Path, Path]:
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    link = tmp_path / name
    os.symlink(victim, link)
    return victim, link


def _assert_link_not_followed(victim: Path, link: Path) -> None:
    assert victim.read_text() == "precious"  # the file the link pointed to is untouched
    assert not link.is_symlink() and link.read_bytes()[:4] == b"\x89PNG"  # the link itself was replaced
    assert not [p for p in link.parent.iterdir() if p.name.endswith(".tmp")]


def test_diagnosis_plot_to_a_symlink_replaces_the_link_not_its_target(tmp_path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ehafdd.imm import diagnose
    from ehafdd.model import simulate_lumped
    from ehafdd.params import default_params

    p = default_params()
    n = 3000
    t = np.arange(n) * p.actuator.sample_time
    omega = np.where(t < 0.15, 106.81, -106.81)
    x = simulate_lumped(omega, p.mode_array()[np.zeros(n, dtype=int)], p.actuator)
    rng = np.random.default_rng(0)
    run = pd.DataFrame({"t": t, "omega_cmd": omega, "position_m": x[:, 0] + rng.normal(0, 1e-6, n),
                        "delta_p_pa": x[:, 3] + rng.normal(0, 1e4, n), "condition": 1})  # fmt: skip
    res = diagnose(run, "imm-ekf", p)
    victim, link = _planted_link(tmp_path, "modes.png")
    axes = res.plot(path=str(link))
    plt.close(np.ravel(axes)[0].figure)
    _assert_link_not_followed(victim, link)


def test_identification_and_oracle_plots_do_not_follow_links(tmp_path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ehafdd.evaluation.oracle import separability_map
    from ehafdd.identify.parametric import IdData, order_test

    rng = np.random.default_rng(0)
    u = rng.standard_normal(400)
    y = np.convolve(u, [0.0, 0.5, 0.25], mode="full")[:400]
    ot = order_test(IdData(u=u, y=y, dt=1e-3, u_mean=0.0, y_mean=0.0), impulse=0.5 ** np.arange(60))
    victim, link = _planted_link(tmp_path, "order.png")
    plt.close(ot.plot(path=str(link)))
    _assert_link_not_followed(victim, link)

    m = separability_map([60.0, 120.0], window_s=0.05)
    victim2, link2 = _planted_link(tmp_path, "sep.png")
    plt.close(m.plot(str(link2)))
    _assert_link_not_followed(victim2, link2)


def test_a_failing_save_leaves_no_partial_file(tmp_path: Path) -> None:
    from ehafdd._atomic import write_csv

    class Boom(pd.DataFrame):
        def to_csv(self, *a, **k):  # type: ignore[no-untyped-def, override]
            raise RuntimeError("disk on fire")

    target = tmp_path / "t.csv"
    target.write_text("old")
    with pytest.raises(RuntimeError):
        write_csv(Boom({"a": [1]}), target)
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.csv"]


def test_tiled_parquet_is_atomic(tmp_path: Path) -> None:
    from ehafdd.bench import write_tiled_parquet

    def chunks():  # type: ignore[no-untyped-def]
        yield pd.DataFrame({"t": np.arange(5.0)})
        raise RuntimeError("generator died")

    target = tmp_path / "x.parquet"
    with pytest.raises(RuntimeError):
        write_tiled_parquet(target, chunks(), row_group_rows=2)
    assert list(tmp_path.iterdir()) == []
    n = write_tiled_parquet(target, iter([pd.DataFrame({"t": np.arange(5.0)})] * 3), row_group_rows=4)
    assert n == 15 and pd.read_parquet(target)["t"].tolist() == list(np.arange(5.0)) * 3
    assert [p.name for p in tmp_path.iterdir()] == ["x.parquet"]
