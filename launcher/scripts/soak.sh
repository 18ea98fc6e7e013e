#!/bin/sh
# Soak of `astrea run` with the real SmolLM2 supervisor (outside CI): the simulated ISS plant at
# SPEED× with 15-minute windows, the supervisor killed with -9 or SIGSTOPped every KILL_EVERY s
# (alternating) for DURATION s. Prints what the issue's closing note needs. From the repository
# root, after `make demo` (or scripts/bootstrap and a release build):
#
#   launcher/scripts/soak.sh                 # DURATION=300 KILL_EVERY=20 SPEED=60
#   DURATION=900 launcher/scripts/soak.sh
#   SPEED=30 WINDOW_MIN=5 SUP_NICE=0 CTL_NICE=0 KILL_EVERY=30 launcher/scripts/soak.sh
#
# A supervisor beats only from its main loop, after the model is loaded and the system prompt
# cached; at nice 10 on a loaded machine that can take longer than KILL_EVERY.
set -eu
DURATION=${DURATION:-300}
KILL_EVERY=${KILL_EVERY:-20}
SPEED=${SPEED:-60}
WINDOW_MIN=${WINDOW_MIN:-15}
STEP_CAP=${STEP_CAP:-600}
CTL_NICE=${CTL_NICE:--10}
SUP_NICE=${SUP_NICE:-10}
ROOT=$(pwd)
BIN=${ASTREA_BIN_DIR:-$ROOT/target/release}
DIR=$(mktemp -d /tmp/astrea-soak.XXXXXX)
PREFIX="soak-$$"
printf '[episode]\nstep_cap = %s\n' "$STEP_CAP" >"$DIR/plant.toml"
printf 'plant_config = "%s/plant.toml"\n' "$DIR" >"$DIR/controller.toml"
cat >"$DIR/astrea.toml" <<TOML
prefix = "$PREFIX"
log_dir = "$DIR/logs"
bin_dir = "$BIN"
[controller]
scenario = "iss"
speed = "$SPEED"
checkpoint_dir = "$DIR/ckpt"
config = "$DIR/controller.toml"
extra_args = ["--json"]
cpus = []
nice = $CTL_NICE
[supervisor]
backend = "llama"
model = "$ROOT/models/SmolLM2-135M-Instruct.Q4_1.gguf"
window_min = $WINDOW_MIN
cpus = []
nice = $SUP_NICE
[restart]
initial_delay_s = 0.5
TOML
"$BIN/astrea" --log-format json run --config "$DIR/astrea.toml" 2>"$DIR/launcher.log" &
LAUNCHER=$!
echo "soak: launcher $LAUNCHER, logs in $DIR, $DURATION s, a fault every $KILL_EVERY s"
sup_pid() {
    grep '"child started"' "$DIR/launcher.log" | grep llm-supervisor | tail -1 |
        sed 's/.*"pid":\([0-9]*\).*/\1/'
}
start=$(date +%s)
n=0
rss_max=0
while [ $(( $(date +%s) - start )) -lt "$DURATION" ]; do
    sleep "$KILL_EVERY"
    pid=$(sup_pid)
    [ -n "$pid" ] || continue
    n=$((n + 1))
    if [ $((n % 2)) -eq 1 ]; then kill -KILL "$pid" 2>/dev/null || true; echo "soak: kill -9 $pid"
    else kill -STOP "$pid" 2>/dev/null || true; echo "soak: SIGSTOP $pid"; fi
    rss=$(ps -o rss= -p "$LAUNCHER" | tr -d ' ')
    [ "${rss:-0}" -gt "$rss_max" ] && rss_max=$rss
done
sleep 20
rss=$(ps -o rss= -p "$LAUNCHER" | tr -d ' ')
[ "${rss:-0}" -gt "$rss_max" ] && rss_max=$rss
kill -TERM "$LAUNCHER"
wait "$LAUNCHER" || true
python3 - "$DIR" "$n" "$rss_max" "$DURATION" "$WINDOW_MIN" <<'PY'
import json, sys
from datetime import datetime
d, faults, rss, duration = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
window_s = float(sys.argv[5]) * 60.0
def recs(p):
    out = []
    for l in open(p, errors="replace"):
        try: out.append(json.loads(l))
        except ValueError: pass
    return out
def ts(r): return datetime.fromisoformat(r["timestamp"].replace("Z", "+00:00")).timestamp()
L = recs(f"{d}/launcher.log"); S = recs(f"{d}/logs/llm-supervisor.log"); C = recs(f"{d}/logs/rl-controller.log")
ev = lambda rs, m, **kw: [r for r in rs if r.get("message") == m and all(r.get(k) == v for k, v in kw.items())]
deaths = ev(L, "child exited", name="llm-supervisor")
decisions = ev(S, "decision published")
gaps = []
for e in deaths:
    later = [ts(x) for x in decisions if ts(x) > ts(e)]
    if later: gaps.append(later[0] - ts(e))
stopped = ev(L, "launcher stopped")[-1]
report = [r for r in C if "deadline_overruns" in r][-1]
closes = ev(S, "window closed, asking the model")
# Summaries lost: for every window the supervisor asked about, the episodes the controller
# ended in it (by end time, as the supervisor assigns them) against the episodes it counted.
ended = [r for r in ev(C, "episode ended")]
lost = extra = 0
for c in closes:
    want = sum(1 for r in ended if int(r["end_time_s"] // window_s) == c["window"])
    lost += max(0, want - c["episodes"]); extra += max(0, c["episodes"] - want)
print(json.dumps({
    "duration_s": int(duration), "faults": faults,
    "kill9": (faults + 1) // 2, "sigstop": faults // 2,
    "heartbeat_lost": len(ev(L, "heartbeat lost", name="llm-supervisor")),
    "supervisor_restarts": len(ev(L, "child started", name="llm-supervisor")) - 1,
    "controller_restarts": len(ev(L, "child started", name="rl-controller")) - 1,
    "controller_steps": report["steps"], "controller_episodes": report["episodes"],
    "controller_deadline_overruns": report["deadline_overruns"],
    "controller_worst_period_ms": stopped.get("controller_worst_period_ms"),
    "decisions": len(decisions), "windows_asked": len(closes),
    "summaries_lost": lost, "summaries_duplicated": extra,
    "death_to_next_decision_s": {"n": len(gaps), "min": min(gaps, default=None),
        "median": sorted(gaps)[len(gaps)//2] if gaps else None, "max": max(gaps, default=None)},
    "launcher_rss_kb_max": rss,
}, indent=1))
PY
