"""Publishes one α decision to a running controller, as a supervisor would (a ground-test
harness, or a person at the console).

    python3 publish_decision.py --prefix P --tool moderate_exploration --value 0.3 \
        [--window W] [--asked-at-s T] [--why TEXT]

Without --window / --asked-at-s it reads the controller's telemetry and answers the last
closed window of --window-min minutes, asked now. The controller checks every decision on its
own (ipc-types/README.md, "Validation"): a malformed one is refused with its cause in the
controller's log and record, and changes nothing.
"""

import argparse
import math
import sys
import time

import iceoryx2 as iox2

import astrea_ipc as a


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--prefix", default="astrea")
    p.add_argument("--tool", required=True, help="a tool name (increase_exploration, ...) or a raw code")
    p.add_argument("--value", "--alpha", dest="value", type=float, required=True,
                   help="the lever's new value (α for the α tools)")
    p.add_argument("--window", type=int, help="the window answered (default: the last closed one)")
    p.add_argument("--window-min", type=float, default=15.0, help="the window length, minutes")
    p.add_argument("--asked-at-s", type=float, help="mission time asked (default: now, from telemetry)")
    p.add_argument("--why", default="published by publish_decision.py")
    p.add_argument("--timeout-s", type=float, default=30.0)
    args = p.parse_args()

    iox2.set_log_level_from_env_or(iox2.LogLevel.Error)
    node = iox2.NodeBuilder.new().create(iox2.ServiceType.Ipc)
    now = args.asked_at_s
    if now is None or args.window is None:
        telemetry, _ = a.open_service(node, args.prefix, "telemetry")
        sub = telemetry.subscriber_builder().create()
        deadline = time.monotonic() + args.timeout_s
        while now is None or args.asked_at_s is None:
            s = sub.receive()
            if s is not None:
                now = s.payload().contents.mission_time_s
                break
            if time.monotonic() > deadline:
                print(f"no telemetry on prefix {args.prefix!r} within {args.timeout_s} s", file=sys.stderr)
                return 3
            time.sleep(0.01)
    window = args.window
    if window is None:
        window = max(0, math.floor(now / (args.window_min * 60.0)) - 1)
    alpha_service, _ = a.open_service(node, args.prefix, "alpha")
    publisher = alpha_service.publisher_builder().create()
    d = a.decision(args.tool, args.value, window, now, args.why)
    sample = publisher.loan_uninit()
    sample = sample.write_payload(d)
    sample.send()
    print(f"published window {window} tool {args.tool} value {args.value} asked at {now:.1f} s", flush=True)
    # Stay a moment so the controller's subscriber can connect to this publisher's data.
    time.sleep(1.0)
    return 0


if __name__ == "__main__":
    sys.exit(main())
