"""Prints a running ASTREA system's telemetry and α decisions, live.

    python3 watch.py [--prefix astrea] [--json] [--count N] [--timeout-s S]

One line per telemetry sample and per decision (JSON lines with --json). Read-only: it is one
more subscriber, with the services' safe overflow.
"""

import argparse
import json
import sys
import time

import iceoryx2 as iox2

import astrea_ipc as a


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--prefix", default="astrea", help="the services' prefix (--prefix of the binaries)")
    p.add_argument("--json", action="store_true", help="JSON lines")
    p.add_argument("--count", type=int, default=0, help="stop after this many telemetry samples (0: never)")
    p.add_argument("--timeout-s", type=float, default=0.0, help="give up after this long without telemetry (0: never)")
    args = p.parse_args()

    iox2.set_log_level_from_env_or(iox2.LogLevel.Error)
    node = iox2.NodeBuilder.new().create(iox2.ServiceType.Ipc)
    telemetry, _ = a.open_service(node, args.prefix, "telemetry")
    alpha, _ = a.open_service(node, args.prefix, "alpha")
    t_sub = telemetry.subscriber_builder().buffer_size(256).create()
    a_sub = alpha.subscriber_builder().buffer_size(16).create()
    seen = 0
    last = time.monotonic()
    while args.count == 0 or seen < args.count:
        got = False
        while True:
            s = a_sub.receive()
            if s is None:
                break
            d = s.payload().contents
            if d.schema_version != a.SCHEMA_VERSION:
                continue
            rec = {
                "decision": {
                    "window": d.window_id,
                    "tool": a.TOOL_NAMES.get(d.tool, f"tool {d.tool}"),
                    "value": d.value,
                    "asked_at_s": d.asked_at_s,
                    "justification": d.justification.text(),
                }
            }
            print(json.dumps(rec) if args.json else f"decision {rec['decision']}", flush=True)
        while True:
            s = t_sub.receive()
            if s is None:
                break
            t = s.payload().contents
            if t.schema_version != a.SCHEMA_VERSION:
                continue
            got = True
            seen += 1
            rec = {"telemetry": a.telemetry_dict(t)}
            if args.json:
                print(json.dumps(rec), flush=True)
            else:
                r = rec["telemetry"]
                print(
                    f"t={r['mission_time_s']:.0f} s  peak={max(r['sensors_c'], default=float('nan')):.1f} °C  "
                    f"α={r['alpha']:.4f}  online={sum(r['core_online'])}  violations={r['violations']}",
                    flush=True,
                )
            if args.count and seen >= args.count:
                break
        if got:
            last = time.monotonic()
        elif args.timeout_s and time.monotonic() - last > args.timeout_s:
            print(f"no telemetry on prefix {args.prefix!r} for {args.timeout_s} s", file=sys.stderr)
            return 3
        time.sleep(0.01)
    return 0


if __name__ == "__main__":
    sys.exit(main())
