"""Where the time of the fast path goes: a cost model fitted from API-level ablations.

Usage::

    python benchmarks/profile_kernel.py [--seconds 1] [--repeats 5] [--json out.json]

For each strategy the numba kernel is timed (CPU time of this process, best of
``--repeats``; on a shared machine wall time includes other processes) on the same
10 kHz data with

* ``n = 1, 3, 5, 7, 9`` modes, IMM (interacting) and the non-interacting bank: the
  non-interacting time is ``a + b n`` (``b`` = one mode filter: prediction, update,
  likelihood), the interacting minus the non-interacting time is the mixing of
  eq. (2-48), ``~ c n^2``;
* the ``substep`` discretisation with 1 and 10 sub-steps (9 modes): the slope is the
  cost of one evaluation of the model step and Jacobian (eq. 6-4) per mode.

No kernel source is modified, so the numbers describe the committed fast path.
"""

from __future__ import annotations

import os

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402


def _cpu(run, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        r = run()
        c0 = time.process_time()
        r()
        best = min(best, time.process_time() - c0)
    return best


def main(argv: list[str] | None = None) -> int:
    from ehafdd.bench import bench_measurements, machine_info
    from ehafdd.imm import BankSpec, IMMRunner
    from ehafdd.model import ModelConfig

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=1.0)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    meas = bench_measurements(args.seconds)
    om = np.ascontiguousarray(meas.omega)
    T = om.shape[0]
    out: dict = {"machine": machine_info(), "seconds": args.seconds, "strategies": {}}
    for st in ("imm-ekf", "imm-svsf-fbl", "imm-svsf-vbl"):
        res: dict = {"modes": {}}
        for n in (1, 3, 5, 7, 9):
            spec = BankSpec(st, modes=tuple(range(1, n + 1)) if n < 9 else None)
            z = np.ascontiguousarray(meas.z(spec.kind))
            row = {}
            for inter in (True, False):

                def mk(spec=spec, z=z, inter=inter):
                    r = IMMRunner(spec, interacting=inter)
                    return lambda: r.process_measurements(om, z)

                mk()()  # compile / load the cache
                row["imm" if inter else "bank"] = _cpu(mk, args.repeats) / T * 1e6
            res["modes"][n] = row
        ns = np.array(sorted(res["modes"]))
        bank = np.array([res["modes"][n]["bank"] for n in ns])
        mix = np.array([res["modes"][n]["imm"] - res["modes"][n]["bank"] for n in ns])
        b, a = np.polyfit(ns, bank, 1)
        c = float(np.sum(mix * ns**2) / np.sum(ns**4))
        sub = {}
        for k in (1, 10):
            spec = BankSpec(st, model_config=ModelConfig("substep", k))
            z = np.ascontiguousarray(meas.z(spec.kind))

            def mk2(spec=spec, z=z):
                r = IMMRunner(spec)
                return lambda: r.process_measurements(om, z)

            mk2()()
            sub[k] = _cpu(mk2, args.repeats) / T * 1e6
        model_us = (sub[10] - sub[1]) / 9.0 / 9.0  # per sub-step and mode
        full = res["modes"][9]["imm"]
        res.update(
            per_mode_filter_us=b, fixed_us=a, mixing_coeff_us=c, mixing_9_us=c * 81,
            model_eval_per_mode_us=model_us, model_9_us=model_us * 9, substep_us=sub, total_9_us=full,
        )  # fmt: skip
        out["strategies"][st] = res
        print(
            f"{st:<13} total {full:6.2f} us/step (CPU) = mode filters 9 x {b:5.3f} "
            f"(of which model step+Jacobian {model_us:5.3f}) + mixing {c * 81:5.2f} (~{c:.4f} n^2) + fixed {a:5.2f}"
            f"   [substep 1: {sub[1]:.2f}, 10: {sub[10]:.2f}]"
        )
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(out, fh, indent=2, default=float)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
