"""The one-family numba kernel against the kernel it replaced: speed (interleaved) and bit identity.

The old kernel (two families: structure-of-arrays kernels for the ``euler`` / ``implicit``
schemes, array-of-structures kernels for ``substep``) is taken from git at bench time,
``git show <rev>:src/ehafdd/filters/_fast.py`` with its one relative import made absolute,
and imported from a cache folder outside the repository (``~/.cache/ehafdd-bench/``); it
never ships in the package and is not a second copy in the tree.

For every strategy (nine modes, the default implicit scheme, and the sub-stepped scheme
as extra rows) the same :class:`ehafdd.imm.IMMRunner` pipeline is timed with the kernel
functions of :mod:`ehafdd.filters._fast` swapped between old and new, old and new
alternating within each repeat (AB, BA, AB, ... ) so that a load change on a shared
machine hits both; times are CPU times of this process (:func:`time.process_time`; the
kernels are serial), less sensitive than wall time to other processes on a shared machine.  Reported: median and spread (min, max) of the
per-sample time of each, the ratio new/old of the medians (> 1 = the new one is faster:
``speed_new / speed_old``) and the per-repeat ratios' median; the maximum absolute
differences of the mode probabilities and states between old and new (0.0 = bit-identical).

``--identity DIR``: the fastmath question instead of the timing.  Both kernels are compiled
with ``fastmath=False`` and ``reproduce --quick`` (all tests, the thesis strategies) runs once
with each, in this process; both ``summary.json`` go to DIR and their numbers are compared
(exactly; timings and meta excepted).  The kernel outputs on the bench data are compared
bit for bit too.  With fastmath on, contraction and reciprocal choices of LLVM depend on
the surrounding code, so the refactor changes last bits, which the IMM's sensitivity then
grows; with it off, equal means the algebra is the same operation for operation.

Usage::

    python benchmarks/bench_kernel_refactor.py --seconds 3 --repeats 9
    python benchmarks/bench_kernel_refactor.py --rev a83933b --json benchmarks/results/kernel_refactor.json
    python benchmarks/bench_kernel_refactor.py --identity /tmp/kernel-identity
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("NUMBA_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
KERNEL_NAMES = ("run_imm_ekf", "run_imm_svsf", "run_imm_ukf", "run_imm_sif")


def _import_source(src: str, name: str, fastmath: bool):  # noqa: ANN201
    """Import kernel source text as module ``name`` from the cache folder (relative imports made absolute)."""
    src = src.replace("from ..model import", "from ehafdd.model import")
    if not fastmath:
        marker = 'FASTMATH = {"contract", "arcp", "nsz"}'
        assert marker in src, "FASTMATH definition not found"
        src = src.replace(marker, "FASTMATH = False")
        name += "_nofastmath"
    folder = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "ehafdd-bench" / name
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.py"
    if not path.exists() or path.read_text() != src:
        path.write_text(src)
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


def load_old_kernel(rev: str, fastmath: bool = True):  # noqa: ANN201
    """Import ``src/ehafdd/filters/_fast.py`` at git revision ``rev`` as a stand-alone module."""
    sha = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", rev], capture_output=True, text=True,
                         check=True).stdout.strip()  # fmt: skip
    src = subprocess.run(["git", "-C", str(ROOT), "show", f"{sha}:src/ehafdd/filters/_fast.py"],
                         capture_output=True, text=True, check=True).stdout  # fmt: skip
    return _import_source(src, f"_old_fast_{sha}", fastmath), sha


def load_new_kernel_without_fastmath():  # noqa: ANN201
    """The working tree's kernel compiled with fastmath off, as a stand-alone module."""
    src = (ROOT / "src" / "ehafdd" / "filters" / "_fast.py").read_text()
    return _import_source(src, "_new_fast", False)


class Swap:
    """Context manager: the kernels of :mod:`ehafdd.filters._fast` replaced by those of ``module``."""

    def __init__(self, module) -> None:  # noqa: ANN001
        from ehafdd.filters import _fast

        self.fast = _fast
        self.module = module
        # the kernels that both have (the first release had no UKF / SIF kernels)
        self.saved = {k: getattr(_fast, k) for k in KERNEL_NAMES if hasattr(module, k)}

    def __enter__(self) -> Swap:
        for k in self.saved:
            setattr(self.fast, k, getattr(self.module, k))
        return self

    def __exit__(self, *exc: object) -> None:
        for k, v in self.saved.items():
            setattr(self.fast, k, v)


def run_once(spec, om, z, module):  # noqa: ANN001, ANN201
    """One fresh-bank run through IMMRunner with the kernels of ``module`` (None = the new ones)."""
    from ehafdd.imm import IMMRunner

    r = IMMRunner(spec, fast=True)
    if module is None:
        t0 = time.process_time()
        mu, x = r.process_measurements(om, z)
        return time.process_time() - t0, mu, x
    with Swap(module):
        t0 = time.process_time()
        mu, x = r.process_measurements(om, z)
        return time.process_time() - t0, mu, x


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rev", default="a83933b", help="git revision of the old kernel (default a83933b)")
    ap.add_argument("--seconds", type=float, default=3.0, help="simulated seconds of test1 data (default 3)")
    ap.add_argument("--repeats", type=int, default=9, help="interleaved repeats (default 9)")
    ap.add_argument("--no-substep", action="store_true", help="skip the sub-stepped scheme rows")
    ap.add_argument("--json", type=Path, default=None, help="write the results here")
    ap.add_argument(
        "--identity",
        type=Path,
        default=None,
        metavar="DIR",
        help="fastmath off: bit identity of the kernels and of reproduce --quick (no timing)",
    )
    a = ap.parse_args(argv)
    if a.identity is not None:
        return identity(a.rev, a.identity, a.seconds)

    from ehafdd.bench import bench_measurements, machine_info
    from ehafdd.imm import BankSpec
    from ehafdd.model import ModelConfig
    from ehafdd.params import default_params

    old, sha = load_old_kernel(a.rev)
    params = default_params()
    meas = bench_measurements(a.seconds, params=params)
    cases = [(s, "implicit", ModelConfig()) for s in ("imm-ekf", "imm-svsf-fbl", "imm-svsf-vbl")]
    if not a.no_substep:
        cases += [(s, "substep-10", ModelConfig("substep", 10)) for s in ("imm-ekf", "imm-svsf-vbl")]
    rows = []
    for strategy, scheme, cfg in cases:
        spec = BankSpec(strategy, params, model_config=cfg)
        z = np.ascontiguousarray(meas.z(spec.kind))
        om = np.ascontiguousarray(meas.omega)
        T = om.shape[0]
        # warm-up (compile or load the cache) and identity check
        _, mu_o, x_o = run_once(spec, om, z, old)
        _, mu_n, x_n = run_once(spec, om, z, None)
        t_old, t_new, ratios = [], [], []
        for rep in range(a.repeats):
            order = (old, None) if rep % 2 == 0 else (None, old)
            got = {}
            for mod in order:
                got[mod is None] = run_once(spec, om, z, mod)[0]
            t_old.append(got[False] / T * 1e6)
            t_new.append(got[True] / T * 1e6)
            ratios.append(got[False] / got[True])
        med_o, med_n = statistics.median(t_old), statistics.median(t_new)
        row = {
            "strategy": strategy,
            "scheme": scheme,
            "samples": T,
            "us_per_sample_old": med_o,
            "us_per_sample_new": med_n,
            "old_min_max": [min(t_old), max(t_old)],
            "new_min_max": [min(t_new), max(t_new)],
            "ratio_new_over_old": med_o / med_n,
            "ratio_per_repeat_median": statistics.median(ratios),
            "ratio_per_repeat_min_max": [min(ratios), max(ratios)],
            "realtime_factor_old": 1e-4 / (med_o * 1e-6),
            "realtime_factor_new": 1e-4 / (med_n * 1e-6),
            "max_abs_diff_mu": float(np.abs(mu_o - mu_n).max()),
            "max_rel_diff_x": float((np.abs(x_o - x_n) / np.abs(x_o).max(axis=0)).max()),
            "bit_identical": bool(np.array_equal(mu_o, mu_n) and np.array_equal(x_o, x_n)),
        }
        rows.append(row)
        print(
            f"{strategy:14s} {scheme:10s} old {med_o:7.3f} us [{min(t_old):.3f}, {max(t_old):.3f}]  "
            f"new {med_n:7.3f} us [{min(t_new):.3f}, {max(t_new):.3f}]  new/old speed {med_o / med_n:.3f} "
            f"(per-repeat median {statistics.median(ratios):.3f}, [{min(ratios):.3f}, {max(ratios):.3f}])  "
            f"identical={row['bit_identical']} dmu={row['max_abs_diff_mu']:.1e}",
            flush=True,
        )
    out = {"old_rev": sha, "seconds": a.seconds, "repeats": a.repeats, "rows": rows, "machine": machine_info()}
    if a.json is not None:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps(out, indent=2) + "\n")
        print(f"wrote {a.json}")
    return 0


def _plain(obj):  # noqa: ANN001, ANN202
    """numpy scalars and arrays as JSON numbers and lists (for json.dumps)."""
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if hasattr(obj, "to_dict"):
        return obj.to_dict()
    return str(obj)


def _numbers_equal(x, y, path: str, out: list[str]) -> None:  # noqa: ANN001
    """Exact comparison of two JSON trees, timings and meta left out."""
    if any(k in path.lower() for k in ("timing", "wall_time", "meta", "runtime", "elapsed")):
        return
    if isinstance(x, dict) and isinstance(y, dict):
        for k in sorted(set(x) | set(y)):
            if k not in x or k not in y:
                out.append(f"{path}/{k}: missing on one side")
            else:
                _numbers_equal(x[k], y[k], f"{path}/{k}", out)
    elif isinstance(x, list) and isinstance(y, list) and len(x) == len(y):
        for i, (u, v) in enumerate(zip(x, y, strict=True)):
            _numbers_equal(u, v, f"{path}[{i}]", out)
    elif isinstance(x, float) and isinstance(y, float) and x != x and y != y:
        return
    elif x != y:
        out.append(f"{path}: {x!r} vs {y!r}")


def identity(rev: str, folder: Path, seconds: float) -> int:
    """Old and new kernels with fastmath off: outputs on the bench data and reproduce --quick, compared exactly."""
    from ehafdd.bench import bench_measurements
    from ehafdd.experiments import ReproduceConfig, reproduce
    from ehafdd.imm import BankSpec
    from ehafdd.model import ModelConfig
    from ehafdd.params import default_params

    old, sha = load_old_kernel(rev, fastmath=False)
    new = load_new_kernel_without_fastmath()
    folder.mkdir(parents=True, exist_ok=True)
    params = default_params()
    meas = bench_measurements(seconds, params=params)
    rows = []
    for strategy in ("imm-ekf", "imm-svsf-fbl", "imm-svsf-vbl"):
        for cfg in (ModelConfig(), ModelConfig("euler")):
            spec = BankSpec(strategy, params, model_config=cfg)
            z, om = np.ascontiguousarray(meas.z(spec.kind)), np.ascontiguousarray(meas.omega)
            _, mu_o, x_o = run_once(spec, om, z, old)
            _, mu_n, x_n = run_once(spec, om, z, new)
            same = bool(np.array_equal(mu_o, mu_n) and np.array_equal(x_o, x_n))
            rows.append(
                {"strategy": strategy, "scheme": cfg.scheme, "samples": int(om.shape[0]), "bit_identical": same}
            )
            print(f"{strategy:14s} {cfg.scheme:9s} bit-identical (fastmath off): {same}", flush=True)
    summaries = {}
    for tag, mod in (("old", old), ("new", new)):
        with Swap(mod):
            res = reproduce(ReproduceConfig(quick=True))
        summaries[tag] = json.loads(json.dumps(res.summary, default=_plain))
        (folder / f"summary_{tag}_nofastmath.json").write_text(json.dumps(summaries[tag], indent=1) + "\n")
    diffs: list[str] = []
    _numbers_equal(summaries["old"], summaries["new"], "", diffs)
    print(f"reproduce --quick, fastmath off, old {sha} vs new: {len(diffs)} differences (exact)")
    for d in diffs[:20]:
        print("  ", d)
    out = {"old_rev": sha, "kernel_outputs": rows, "reproduce_quick_differences": len(diffs), "first": diffs[:20]}
    (folder / "identity.json").write_text(json.dumps(out, indent=2) + "\n")
    return 0 if not diffs and all(r["bit_identical"] for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
