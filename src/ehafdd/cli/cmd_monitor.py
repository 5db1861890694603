"""``ehafdd monitor``: streaming condition monitoring of a log, stdin or a growing CSV."""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import time
from typing import Any

from ..errors import EhafddError
from ..schema import DECISION_UNDETERMINED, DECISION_UNKNOWN, EXIT_UNTRUSTWORTHY, MONITOR_SCHEMA
from ._common import (
    BANK_PARAMS_HELP,
    add_command,
    add_config_options,
    add_params_option,
    add_severity_options,
    announce_config,
    check_output,
    config_from_args,
    config_params,
    config_record,
    read_calibration_log,
    severity_thresholds,
    to_json,
    units_option,
)

_units = units_option

EXAMPLES = """\
  ehafdd monitor rig.parquet --out probs.parquet                      # the product configuration
  ehafdd monitor rig.parquet --thesis --out probs.parquet             # reproduce's settings, causal
  ehafdd monitor rig.csv --strategy imm-ekf --columns t=time,position_m=x_enc[mm] --units delta_p_pa=psi
  some_daq_tool | ehafdd monitor - --r-source calibration.csv --chunk 2000 --json
  ehafdd monitor rig.mat --check --json
  ehafdd monitor growing.csv --follow --idle-timeout 30 --out live.parquet
  ehafdd monitor growing.csv --follow --serve            # live page on http://127.0.0.1:8765/
  ehafdd monitor --scenario test1 --realtime --serve     # watch a simulated run
  ehafdd monitor rig.parquet --realtime --speed 2 --serve --bind 0.0.0.0:9000
"""


def register(sub: Any) -> None:
    """Add the sub-command to ``sub``."""
    p = add_command(
        sub,
        "monitor",
        "diagnose a log or a live stream chunk by chunk, printing condition changes",
        EXAMPLES,
        description="Diagnose a log (CSV, Parquet, MAT), stdin ('-', CSV) or a growing CSV (--follow) chunk by chunk "
        "in bounded memory. Every state is carried across chunks, so the result equals 'ehafdd diagnose' with "
        "the same options (its rows at every --decimate-th sample). By default it runs the product "
        "configuration (printed on stderr); with R from the data the first --r-window seconds are read before "
        "the first output, R is estimated on them once, and the stream is diagnosed from its start. "
        "Each change of the decided condition is printed as soon as it is detected (time, from, to, probability; "
        "-1 = unknown, e.g. no usable likelihood); the diagnosis table at every --decimate-th sample goes to --out "
        "(Parquet, renamed into place only when the run completes). Bad input: one line on stderr, exit 2, no "
        "output file. More than 1 % of the samples without a usable likelihood: output written, one line on "
        "stderr, exit 3.",
    )
    p.add_argument("source", metavar="SOURCE", nargs="?", default=None,
                   help="log file, or '-' for CSV on stdin (or --scenario)")  # fmt: skip
    p.add_argument("--check", action="store_true",
                   help="only validate the log as a batch diagnosis would (including the minimum length for the "
                   "zero-phase Butterworth) and print what was read; no diagnosis")  # fmt: skip
    p.add_argument("--chunk", type=int, default=None, metavar="N",
                   help="samples per chunk (default 10000 = 1 s; 1000 with --serve or --realtime)")  # fmt: skip
    p.add_argument("--decimate", type=int, default=100, metavar="N",
                   help="keep every N-th sample in --out (default 100)")  # fmt: skip
    p.add_argument("--out", metavar="FILE", default=None, help="Parquet file of decimated mode probabilities")
    p.add_argument("--row-group", type=int, default=65_536, metavar="ROWS",
                   help="rows per Parquet row group of --out (default 65536)")  # fmt: skip
    p.add_argument("--events", metavar="FILE", default=None,
                   help="also append each change as a CSV line (t,sample,from,to,probability) to FILE, flushed "
                   "at once (a live log, not an atomic output)")  # fmt: skip
    p.add_argument("--follow", action="store_true", help="tail a growing CSV file (stop with Ctrl-C)")
    p.add_argument("--idle-timeout", type=float, default=None, metavar="S",
                   help="with --follow: stop after S seconds without new lines")  # fmt: skip
    p.add_argument("--columns", default=None, metavar="SPEC",
                   help="column mapping 'canonical=source,...' (units as source[mm]) or a TOML schema file")  # fmt: skip
    p.add_argument("--units", default=None, metavar="SPEC", help="units 'position_m=mm,delta_p_pa=psi,...'")
    p.add_argument("--resample", default=None, metavar="RATE", help="resample irregular logs, e.g. 10khz")
    p.add_argument("--missing", choices=["error", "predict"], default="error",
                   help="NaN position / pressure samples: reject (default) or mask them per channel (all channels "
                   "missing = prediction-only step); the counts are in the summary")  # fmt: skip
    p.add_argument("--saturation", choices=["element", "all"], default=None,
                   help="VBL boundary-layer saturation rule (default element)")  # fmt: skip
    p.add_argument("--psi-shape", choices=["matrix", "gain"], default=None,
                   help="VBL width: diagonal of the psi matrix (default) or from diag(P S^-1)")  # fmt: skip
    live = p.add_argument_group("live page and replay")
    live.add_argument("--serve", action="store_true",
                      help="serve a live page of the run (mode probabilities, decision, states, alarms, health); "
                      "needs the 'live' extra (pip install 'ehafdd[live]')")  # fmt: skip
    live.add_argument("--bind", default=None, metavar="HOST:PORT",
                      help="address of the live page (default 127.0.0.1:8765; port 0 picks a free one)")  # fmt: skip
    live.add_argument("--window", type=float, default=30.0, metavar="S",
                      help="seconds of data in the page's scrolling window (default 30)")  # fmt: skip
    live.add_argument("--linger", type=float, default=None, metavar="S",
                      help="with --serve: keep the page up S seconds after the run ends (default: until Ctrl-C)")  # fmt: skip
    live.add_argument("--realtime", action="store_true",
                      help="replay a finished log or a scenario at the pace of its time stamps")  # fmt: skip
    live.add_argument("--speed", type=float, default=1.0, metavar="F",
                      help="with --realtime: data seconds per wall-clock second (default 1)")  # fmt: skip
    live.add_argument("--scenario", default=None, metavar="NAME|FILE",
                      help="simulate a scenario on the rig simulator and monitor it (instead of SOURCE)")  # fmt: skip
    live.add_argument("--seed", type=int, default=0, metavar="N", help="with --scenario: sensor-noise seed (default 0)")
    add_config_options(p, zero_phase=False)
    add_severity_options(p)
    p.add_argument("--novelty", action=argparse.BooleanOptionalAction, default=False,
                   help="the windowed-NIS novelty test, as diagnose --novelty: decision -1 and levels -1 where no "
                   "condition of the bank fits; 'unknown condition from t=...' and its end are printed, counts in the "
                   "summary (default off: with its product calibration it rarely fires where the sensor checks do "
                   "not, see docs/sensor-faults.md; it costs about 10 %% more time)")  # fmt: skip
    p.add_argument("--sensor-check", action=argparse.BooleanOptionalAction, default=False,
                   help="the sensor-fault tests, as diagnose --sensor-check: a sensor_fault column, decision -1 where "
                   "a sensor is named (with --missing predict its samples are dropped instead); 'sensor delta_p: ... "
                   "from t=...' and its end are printed, counts in the summary (default off: about 35 %% more time)")  # fmt: skip
    p.add_argument("--json", action="store_true", help="events as JSON lines, then a JSON summary line")
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary on stderr")
    add_params_option(p, BANK_PARAMS_HELP)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Execute the command."""
    from ..io import iter_csv_follow, iter_log_chunks
    from ..monitor import ChangeEvent, prepare_monitor, run_monitor

    if args.chunk is None:
        args.chunk = 1_000 if (args.serve or args.realtime) else 10_000
    if args.chunk < 1:
        raise EhafddError(f"--chunk must be >= 1, got {args.chunk}")
    _check_live_args(args)
    if args.row_group < 1:
        raise EhafddError(f"--row-group must be >= 1, got {args.row_group}")
    if args.follow and args.source == "-":
        raise EhafddError("--follow needs a file, not stdin (stdin is already followed)")
    if args.out and args.source not in (None, "-") and os.path.abspath(args.out) == os.path.abspath(args.source):
        raise EhafddError(f"--out {args.out} is the input log; choose another file")
    check_output(args.out, "--out", inputs=(args.source,))
    check_output(args.events, "--events", inputs=(args.source, args.out))
    if args.idle_timeout is not None and not 0 <= args.idle_timeout < float("inf"):
        raise EhafddError(f"--idle-timeout must be a finite number of seconds >= 0, got {args.idle_timeout}")
    config, given = config_from_args(args, stream=True)
    params = config_params(args, config)
    if args.check:
        return _check(args, params)
    common = dict(columns=args.columns, units=_units(args.units), resample=args.resample, missing=args.missing,
                  params=params)  # fmt: skip
    if args.scenario is not None:
        from ..live import scenario_chunks

        chunks: Any = scenario_chunks(args.scenario, args.chunk, seed=args.seed, params=params,
                                      progress=not args.quiet and sys.stderr.isatty())  # fmt: skip
    elif args.follow:
        chunks = iter_csv_follow(args.source, args.chunk, idle_timeout_s=args.idle_timeout, **common)
    else:
        src = sys.stdin if args.source == "-" else args.source
        chunks = iter_log_chunks(src, args.chunk, min_samples=0, **common)
    if args.realtime:
        from ..live import paced

        chunks = paced(chunks, speed=args.speed)
    # the live page is up before the R window is read (it shows the wait)
    publisher, server = _start_live(args, params, config.strategy) if args.serve else (None, None)
    t0 = time.perf_counter()  # the run's wall time includes reading the R window
    try:
        r_log = read_calibration_log(args, config, params)
        checks = _check_options(args, config)
        monitor, chunks, warnings = prepare_monitor(
            config,
            chunks,
            params=params,
            r_log=r_log,
            decimate=args.decimate,
            missing=args.missing,
            saturation=args.saturation,
            psi_shape=args.psi_shape,
            severity=args.severity,
            thresholds=severity_thresholds(args) if args.severity else None,
            **checks,
        )
    except BaseException:
        if server is not None:
            server.stop()
        raise
    announce_config("monitor", config, given, warnings, quiet=args.quiet)
    record = config_record(config, monitor.spec.params, given, warnings)
    names = {c.number: c.short for c in params.conditions}
    names[DECISION_UNKNOWN] = "unknown"
    names[DECISION_UNDETERMINED] = "undetermined"

    events_fh = None
    if args.events:
        try:
            new = not os.path.exists(args.events) or os.path.getsize(args.events) == 0
            events_fh = open(args.events, "a", encoding="utf-8")
        except OSError as exc:
            if server is not None:
                server.stop()
            raise EhafddError(f"--events {args.events}: cannot open: {exc.strerror}") from None
        if new:
            events_fh.write("t,sample,from_condition,to_condition,probability\n")
            events_fh.flush()

    def on_event(ev: ChangeEvent) -> None:
        if events_fh is not None:
            frm = "" if ev.from_condition is None else str(ev.from_condition)
            events_fh.write(f"{ev.t!r},{ev.sample},{frm},{ev.to_condition},{ev.probability!r}\n")
            events_fh.flush()
        if args.json:
            sys.stdout.write(json.dumps(ev.to_dict()) + "\n")
        else:
            frm = "-" if ev.from_condition is None else f"{ev.from_condition} ({names[ev.from_condition]})"
            sys.stdout.write(
                f"t={ev.t:.4f} s  {frm} -> {ev.to_condition} ({names[ev.to_condition]})  p={ev.probability:.3f}\n"
            )
        sys.stdout.flush()

    def on_prognosis(ev: Any) -> None:
        if args.json:  # non-finite remaining times become null
            sys.stdout.write(to_json(ev.to_dict(), indent=None) + "\n")
        else:
            sys.stdout.write(f"t={ev.time_s:.4f} s  prognosis: {ev.message}\n")
        sys.stdout.flush()

    def on_check(ev: Any) -> None:
        if args.json:
            sys.stdout.write(to_json(ev.to_dict(), indent=None) + "\n")
        else:
            sys.stdout.write(f"t={ev.t:.4f} s  {ev.message()}\n")
        sys.stdout.flush()

    from tqdm import tqdm

    bar = tqdm(unit="sample", unit_scale=True, desc=config.strategy, file=sys.stderr, leave=False,
               disable=args.quiet or not sys.stderr.isatty())  # fmt: skip
    old = None
    if args.follow or server is not None:  # SIGTERM ends a follow run like Ctrl-C: the output is finalised
        old = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        try:
            summary = run_monitor(chunks, monitor, out=args.out, on_event=on_event, on_chunk=bar.update,
                                  finalize_on_interrupt=args.follow, row_group_rows=args.row_group,
                                  on_result=None if publisher is None else publisher.publish,
                                  on_prognosis=on_prognosis, on_check=on_check)  # fmt: skip
        finally:
            bar.close()
            if events_fh is not None:
                events_fh.close()
        wall = time.perf_counter() - t0
        _report(args, summary, wall, record)
        if publisher is not None and server is not None:
            publisher.finish({**summary.to_dict(), "wall_s": wall})
            _linger(args, server)
    finally:
        if server is not None:
            server.stop()
        if old is not None:
            signal.signal(signal.SIGTERM, old)
    if summary.status != "ok":
        sys.stderr.write(f"ehafdd monitor: {summary.reason}\n")
        return EXIT_UNTRUSTWORTHY
    return 0


def _report(args: argparse.Namespace, summary: Any, wall: float, config: dict[str, Any]) -> None:
    """Print the run's summary (JSON line on stdout, or one line on stderr)."""
    if args.json:
        sys.stdout.write(
            to_json(
                {"summary": {**summary.to_dict(), "wall_s": wall, "config": config}, "schema": MONITOR_SCHEMA},
                indent=None,
            )  # fmt: skip
            + "\n"
        )
    elif not args.quiet:
        rt = summary.duration_s / wall if wall > 0 else float("inf")
        sys.stderr.write(
            f"{summary.samples} samples ({summary.duration_s:.3f} s of data) in {wall:.2f} s ({rt:.1f}x real time); "
            f"{summary.events} change(s); final condition {summary.final_condition}"
            + (f"; wrote {args.out} ({summary.output_rows} rows)" if args.out else "")
            + (
                "; masked samples: "
                + ", ".join(f"{k} {v}" for k, v in summary.missing.items() if k != "predict_only")
                + f", prediction-only steps {summary.missing.get('predict_only', 0)}"
                if summary.missing
                else ""
            )
            + "\n"
        )


def _check_options(args: argparse.Namespace, config: Any) -> dict[str, Any]:
    """The :class:`ehafdd.monitor.ConditionMonitor` options of ``--novelty`` and ``--sensor-check``."""
    out: dict[str, Any] = {}
    if args.novelty:
        from .cmd_diagnose import _novelty_settings

        out["novelty"] = _novelty_settings(config)
    if args.sensor_check:
        from .cmd_diagnose import _sensor_settings

        out["isolation"] = _sensor_settings()
        out["drop_flagged"] = args.missing == "predict"
    return out


def _check(args: argparse.Namespace, params: Any) -> int:
    """Validate the whole log (batch rules) and print a summary."""
    import numpy as np

    from ..io import read_log
    from ._common import print_json

    src = sys.stdin if args.source == "-" else args.source
    df = read_log(src, columns=args.columns, units=_units(args.units), resample=args.resample,
                  missing=args.missing, params=params)  # fmt: skip
    t = df["t"].to_numpy()
    info = {
        "source": df.attrs.get("source"),
        "format": df.attrs.get("format"),
        "samples": len(df),
        "t_start_s": float(t[0]),
        "t_end_s": float(t[-1]),
        "sample_rate_hz": float(1.0 / np.median(np.diff(t))) if len(t) > 1 else None,
        "columns": df.attrs.get("columns", {}),
        "missing": df.attrs.get("missing", {}),
        "resampled_hz": df.attrs.get("resampled_hz"),
        "conditions": sorted(int(c) for c in np.unique(df["condition"])) if "condition" in df else None,
    }
    if args.json:
        print_json(info)
    else:
        for k, v in info.items():
            print(f"{k:15s} {v}")
    return 0


def _check_live_args(args: argparse.Namespace) -> None:
    """Consistency of the source, replay and live-page options."""
    if args.scenario is not None and args.source is not None:
        raise EhafddError("give either SOURCE or --scenario, not both")
    if args.scenario is None and args.source is None:
        raise EhafddError("SOURCE is required (a log file or '-'), or --scenario NAME")
    if args.scenario is not None and (args.follow or args.check):
        raise EhafddError("--scenario cannot be combined with --follow or --check")
    if args.realtime and args.follow:
        raise EhafddError("--realtime replays a finished log; a followed file is already live")
    if args.realtime and args.source == "-":
        raise EhafddError("--realtime needs a file or --scenario, not stdin")
    if not args.speed > 0:
        raise EhafddError(f"--speed must be > 0, got {args.speed}")
    if args.speed != 1.0 and not args.realtime:
        raise EhafddError("--speed needs --realtime")
    if not args.serve and (args.bind is not None or args.linger is not None):
        raise EhafddError("--bind and --linger need --serve")
    if not args.window > 0:
        raise EhafddError(f"--window must be > 0 s, got {args.window}")
    if args.linger is not None and not args.linger >= 0:
        raise EhafddError(f"--linger must be >= 0 s, got {args.linger}")


def _start_live(args: argparse.Namespace, params: Any, strategy: str) -> tuple[Any, Any]:
    """Start the live page; print its address on stderr."""
    try:
        import starlette  # noqa: F401
        import uvicorn  # noqa: F401
    except ImportError:
        raise EhafddError("--serve needs the 'live' extra: pip install 'ehafdd[live]'") from None
    from ..live import DEFAULT_BIND, LivePublisher, LiveServer, condition_table

    if args.scenario is not None:
        source = f"scenario {args.scenario} (seed {args.seed})"
    else:
        source = "stdin" if args.source == "-" else os.path.basename(args.source)
    mode = "follow" if args.follow else (f"replay x{args.speed:g}" if args.realtime else "as fast as possible")
    publisher = LivePublisher(condition_table(params), strategy=strategy, source=source, meta={"mode": mode})
    server = LiveServer(publisher, args.bind or DEFAULT_BIND, window_s=args.window).start()
    sys.stderr.write(f"live page: {server.url}\n")
    sys.stderr.flush()
    return publisher, server


def _linger(args: argparse.Namespace, server: Any) -> None:
    """Keep the page up after the run: ``--linger`` seconds, or until Ctrl-C."""
    if args.linger == 0:
        return
    if args.linger is None and not args.quiet:
        sys.stderr.write(f"run ended; the live page stays at {server.url} (Ctrl-C to stop)\n")
        sys.stderr.flush()
    try:
        time.sleep(args.linger if args.linger is not None else 10**9)
    except KeyboardInterrupt:
        pass


def _raise_interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt
