#!/usr/bin/env python3
"""scripts/lib/budget_table.py: the payload's budget table from the measurements of
scripts/budget (docs/flight.md, "The payload's budget").

    budget_table.py DIR     (DIR: target/budget)

Prints the table as markdown and writes DIR/budget.json. Every figure names the runs it is
computed from (their commands are in DIR/NAME.cmd) and the load average when they started.
The per-period and per-update figures are differences of two runs, so what every run costs
once (loading libtorch, the process's start and stop) cancels:

  per control period = (run of 2N periods - run of N periods) / N, both deciding with the
                       policy and not learning ([sac] gradient_steps = 0);
  per SAC update     = (run of N periods learning - the same run not learning) / updates,
                       updates = N - learning_starts (one per period once the ring holds
                       learning_starts transitions);
  per LLM decision   = (eval of 2 windows - eval of 1 window) on aarch64, (4 - 2) / 2 on x86-64.
"""

import json
import os
import re
import sys

D = sys.argv[1] if len(sys.argv) > 1 else "target/budget"

# The board (docs/flight.md) and the A72's limit: it decodes and dispatches at most 3
# instructions per cycle (Arm, Cortex-A72 Software Optimization Guide).
BOARD_RAM_B = 16 * 2**30
CLOCKS_HZ = (1.0e9, 2.0e9)
A72_IPC_MAX = 3.0
# The estimate's IPC: an assumption, not a measurement (no A72 here): one instruction per
# cycle, a third of the decode width.
A72_IPC_EST = 1.0
PERIOD_S = 1.0
LEARNING_STARTS = 140
N_X86 = 3600
N_A72 = 180
DECISIONS_PER_DAY = 24 * 60 / 90  # the payload's window: one 90-min orbit (payload.toml)


def load(name, ext="measure.json"):
    path = os.path.join(D, f"{name}.{ext}")
    if not os.path.exists(path):
        return None
    with open(path) as f:
        return json.load(f)


def insn(name):
    path = os.path.join(D, f"{name}.insn")
    if not os.path.exists(path):
        return None
    with open(path) as f:
        for line in f:
            k, v = line.split()
            if k == "insns":
                return int(v)
    return None


def load1(*names):
    """The 1-minute load averages at the start of these runs."""
    out = []
    for n in names:
        m = load(n)
        if m is not None:
            out.append(m["loadavg_start"][0])
    return "/".join(f"{x:.1f}" for x in out) if out else "-"


rows = []
fig = {}


def row(key, what, value, unit, runs, how, load=None):
    fig[key] = {"value": value, "unit": unit, "runs": runs, "how": how}
    rows.append((what, value, unit, runs, how, load if load is not None else load1(*runs)))


def fmt(v, unit):
    if v is None:
        return "not measured"
    if unit == "B":
        if v >= 1e9:
            return f"{v / 1e9:.2f} GB"
        if v >= 1e6:
            return f"{v / 1e6:.1f} MB"
        if v >= 1e3:
            return f"{v / 1e3:.1f} kB"
        return f"{v:.0f} B"
    if unit == "insn":
        return f"{v / 1e6:,.1f} M instr."
    if unit == "s":
        if v < 1e-3:
            return f"{v * 1e6:.0f} µs"
        if v < 1:
            return f"{v * 1e3:.1f} ms"
        return f"{v:.2f} s"
    return f"{v} {unit}"


def cpu(name):
    m = load(name)
    return None if m is None else m["cpu_s"]


def diff(a, b, n):
    return None if a is None or b is None else (a - b) / n


# --- resident memory ---------------------------------------------------------------------------
steady = load("x86-steady")
dims = None
err = os.path.join(D, "x86-steady.err")
if os.path.exists(err):
    with open(err) as f:
        m = re.search(r'"obs_dim":(\d+),"act_dim":(\d+)', f.read())
        if m:
            dims = (int(m.group(1)), int(m.group(2)))
learn_n = load("x86-learn-N")
dn = load("x86-decide-N")
# Transitions pushed in the steady run: the steps of its ended episodes (the open one at the
# end adds a few more), to check that the ring (10^6) was full.
pushed = None
if os.path.exists(err):
    pushed = 0
    with open(err) as f:
        for line in f:
            if '"episode ended"' in line:
                pushed += json.loads(line).get("steps", 0)
if steady:
    # The ring only grows, so the run's peak is its steady state; the last sample may fall in
    # the teardown, after the ring is freed.
    row("x86_controller_rss_full_ring_b", "rl-controller resident set, ring full (10⁶ transitions) (x86-64)",
        steady["maxrss_kb"] * 1024, "B", ["x86-steady"],
        f"peak resident set (ru_maxrss) of a run of {json.load(open(os.path.join(D, 'x86-steady.json')))['steps']:,} "
        f"periods that pushed at least {pushed:,} transitions "
        f"({'the ring full' if pushed and pushed >= 10**6 else 'THE RING NOT FULL'}); in teardown "
        f"{steady['rss_last']['VmRSS'] * 1024 / 1e6:.0f} MB")
if learn_n and dn:
    work = (learn_n["rss_last"]["RssAnon"] - dn["rss_last"]["RssAnon"]) * 1024
    row("x86_learner_working_b", "the learner's working memory while updating (x86-64)", work, "B",
        ["x86-learn-N", "x86-decide-N"], "RssAnon learning − RssAnon not learning, 3600 periods each")
    if steady:
        row("x86_controller_rss_steady_b", "rl-controller at steady state: ring full and learning (x86-64)",
            steady["maxrss_kb"] * 1024 + work, "B", ["x86-steady", "x86-learn-N", "x86-decide-N"],
            "the two rows above added")
if dims:
    o, a = dims
    # obs, next_obs, act and reward as f32, terminated and truncated as bool (sac/replay.rs)
    per = 4 * (2 * o + a + 1) + 2
    row("replay_buffer_b", "replay buffer, 10⁶ transitions (computed from its layout)", per * 10**6, "B",
        ["x86-steady"], f"10⁶ × (4 B × (2·{o} obs + {a} act + 1 reward) + 2 flags) = 10⁶ × {per} B")
ck = load("flash-checkpoint", "json")
if ck:
    whole = ck["sizes"][0]["whole"]["bytes"]
    row("checkpoint_whole_b", "whole-ring checkpoint (cross-check of the ring's size)", whole, "B",
        ["flash-checkpoint"], "`bench checkpoint`: the first write, the whole 10⁶ ring in one segment")
llm2 = load("x86-llm-cases2")
if llm2:
    row("x86_supervisor_rss_b", "llm-supervisor resident set, SmolLM2-135M Q4_1 loaded (x86-64)",
        llm2["rss_last"]["VmRSS"] * 1024, "B", ["x86-llm-cases2"],
        f"VmRSS at the last sample of `eval`; peak {llm2['maxrss_kb'] * 1024 / 1e6:.0f} MB")
# Qwen2.5-1.5B-Instruct Q4_K_M (payload.toml), not on this machine: an estimate. Weights:
# 1.54e9 parameters at about 4.8 bits each (Q4_K_M mixes Q4_K, 4.5 bits, and Q6_K, 6.56 bits).
# KV cache (f16, n_ctx 1024 as llm-supervisor/src/backend/llama.rs sets): layers × 2 × KV heads
# × head dim × 2 B × 1024. Everything else as measured for SmolLM2 (its resident set less its
# GGUF file and its KV cache: 30 layers, 3 KV heads of 64).
QWEN_WEIGHTS_B = 1.54e9 * 4.8 / 8
QWEN_KV_B = 28 * 2 * 2 * 128 * 2 * 1024
SMOL_KV_B = 30 * 2 * 3 * 64 * 2 * 1024
SMOL_GGUF_B = 98362432
if llm2:
    other = llm2["rss_last"]["VmRSS"] * 1024 - SMOL_GGUF_B - SMOL_KV_B
    row("qwen_supervisor_rss_estimate_b", "llm-supervisor with Qwen2.5-1.5B Q4_K_M: **estimate**",
        QWEN_WEIGHTS_B + QWEN_KV_B + other, "B", ["x86-llm-cases2"],
        f"weights 1.54e9 × 4.8 bit = {QWEN_WEIGHTS_B / 1e6:.0f} MB + KV cache {QWEN_KV_B / 1e6:.1f} MB + "
        f"the rest as with SmolLM2 ({other / 1e6:.0f} MB = its resident set − 98.4 MB file − {SMOL_KV_B / 1e6:.1f} MB KV)")
launcher = load("x86-launcher")
if launcher and "tree_rss_last" in launcher:
    t = launcher["tree_rss_last"]
    for name in ("astrea", "rl-controller", "llm-supervisor"):
        if name in t:
            row(f"x86_launcher_tree_{name}_rss_b", f"{name} resident set in `astrea run` (jitter config)",
                t[name]["VmRSS"] * 1024, "B", ["x86-launcher"],
                "VmRSS, last sample before SIGTERM" + (" (ring nearly empty)" if name == "rl-controller" else ""))

# --- CPU time per period, update, decision (x86-64) ---------------------------------------------


def period_and_update(arch, value, n, unit, what, counted=""):
    """The per-period and per-update rows of one architecture: `value(run)` is a run's CPU
    time or instruction count, n its shorter run's periods."""
    updates = n - LEARNING_STARTS
    runs_p, runs_u = [f"{arch}-decide-2N", f"{arch}-decide-N"], [f"{arch}-learn-N", f"{arch}-decide-N"]
    per_p = diff(value(runs_p[0]), value(runs_p[1]), n)
    per_u = diff(value(runs_u[0]), value(runs_u[1]), updates)
    row(f"{arch}_{unit}_per_period", f"{what} per control period, deciding, no update", per_p,
        "s" if unit == "cpu" else "insn", runs_p, f"({2 * n} periods − {n} periods) / {n}{counted}")
    row(f"{arch}_{unit}_per_update", f"{what} per SAC update", per_u, "s" if unit == "cpu" else "insn",
        runs_u, f"({n} periods learning − not learning) / {updates} updates{counted}")
    return per_p, per_u


period_and_update("x86", cpu, N_X86, "cpu", "CPU time (x86-64)")
c2, c4 = cpu("x86-llm-cases2"), cpu("x86-llm-cases4")
row("x86_cpu_per_decision_s", "CPU time per SmolLM2 decision, prefix cached, 1 thread (x86-64)",
    diff(c4, c2, 2), "s", ["x86-llm-cases4", "x86-llm-cases2"], "(CPU of 4 windows − CPU of 2) / 2")
ev = load("x86-llm-cases4", "json")
if ev:
    row("x86_latency_per_decision_s", "wall time per SmolLM2 decision, p50 of 4 (x86-64, under load)",
        ev["latency_s"]["p50"], "s", ["x86-llm-cases4"], "`eval`'s latency_s.p50 (wall clock: load-dependent)")

# --- flash per day ----------------------------------------------------------------------------
if ck:
    hourly = [w["bytes"] for w in ck["sizes"][0]["hourly"]]
    mean = sum(hourly) / len(hourly)
    row("flash_checkpoints_per_day_b", "flash per day: 24 hourly checkpoints, ring full", 24 * mean, "B",
        ["flash-checkpoint"], f"24 × {mean:,.0f} B (mean of {len(hourly)} hourly writes: head + 3600-transition segment)")
e1, e2 = os.path.join(D, "x86-decide-N.err"), os.path.join(D, "x86-decide-2N.err")
if os.path.exists(e1) and os.path.exists(e2):
    per_h = os.path.getsize(e2) - os.path.getsize(e1)
    row("flash_controller_log_per_day_b", "flash per day: the controller's log (JSON lines, simulated ISS)",
        24 * per_h, "B", ["x86-decide-2N", "x86-decide-N"], f"24 × ({per_h:,} B per simulated hour: stderr of 2 h − 1 h)")
logs = os.path.join(D, "x86-launcher.logs")
if os.path.exists(logs) and launcher:
    sizes = dict(line.split() for line in open(logs) if line.strip())
    sup = int(sizes.get("llm-supervisor.log", 0))
    decisions = None
    p = os.path.join(D, "x86-launcher.decisions")
    if os.path.exists(p):
        decisions = int(open(p).read().strip() or 0)
    if decisions:
        row("flash_supervisor_log_per_day_b", "flash per day: the supervisor's log (16 decisions, 90-min window)",
            DECISIONS_PER_DAY * sup / decisions, "B", ["x86-launcher"],
            f"{DECISIONS_PER_DAY:.0f} × {sup:,} B / {decisions} decisions (start-up lines included: an upper bound)")
if launcher:
    e = os.path.join(D, "x86-launcher.err")
    row("flash_launcher_log_run_b", f"the launcher's own log (stderr) over its {launcher['wall_s']:.0f} s run",
        os.path.getsize(e) if os.path.exists(e) else None, "B", ["x86-launcher"],
        "bytes; mostly start-up and stop lines")
r1 = os.path.join(D, "flash-record-1h.bytes")
r2 = os.path.join(D, "flash-record-2h.bytes")
if os.path.exists(r1) and os.path.exists(r2):
    per_h = int(open(r2).read()) - int(open(r1).read())
    row("flash_record_per_day_b", "flash per day if `--record` is on (experiments only; 60 s telemetry)",
        24 * per_h, "B", ["flash-record-2h", "flash-record-1h"], f"24 × ({per_h:,} B: recording of 2 h − 1 h)")

# --- aarch64: instructions under qemu, and the A72 estimate ------------------------------------
ip, iu = period_and_update("a72", insn, N_A72, "insn", "aarch64 instructions", ", counted by the qemu plugin")
idc = diff(insn("a72-llm-cases2"), insn("a72-llm-cases1"), 1)
row("a72_insn_per_decision", "aarch64 instructions per SmolLM2 decision", idc, "insn",
    ["a72-llm-cases2", "a72-llm-cases1"], "eval of 2 windows − eval of 1 window")
i1 = insn("a72-llm-cases1")
istart = diff(i1, idc, 1)
row("a72_insn_supervisor_start", "aarch64 instructions, supervisor start-up decoding the system prompt",
    istart, "insn", ["a72-llm-cases1", "a72-llm-cases2"], "eval of 1 window − one decision")
icached = insn("a72-llm-start-cached")
row("a72_insn_supervisor_start_cached", "aarch64 instructions, supervisor start-up from the prompt cache",
    icached, "insn", ["a72-llm-start-cached"],
    "`prompt-cache` loading the model and an entry prepared on x86-64, then exiting")
for key, what, n, runs in (("period", "control period", ip, ["a72-decide-2N", "a72-decide-N"]),
                           ("update", "SAC update", iu, ["a72-learn-N", "a72-decide-N"]),
                           ("decision", "SmolLM2 decision", idc, ["a72-llm-cases2", "a72-llm-cases1"]),
                           ("start", "supervisor start-up", istart, ["a72-llm-cases1", "a72-llm-cases2"]),
                           ("start_cached", "supervisor start-up from the prompt cache", icached,
                            ["a72-llm-start-cached"])):
    for hz in CLOCKS_HZ:
        ghz = hz / 1e9
        est = None if n is None else n / (A72_IPC_EST * hz)
        best = None if n is None else n / (A72_IPC_MAX * hz)
        row(f"a72_est_{key}_{ghz:.0f}ghz_s", f"A72 **estimate**, {what}, {ghz:.1f} GHz", est, "s", runs,
            f"instructions / (IPC {A72_IPC_EST:g} × {ghz:.1f} GHz); at the decode limit IPC 3: {fmt(best, 's')}")

# --- against the board --------------------------------------------------------------------------
total_rss = 0
for k in ("x86_controller_rss_steady_b", "x86_supervisor_rss_b", "x86_launcher_tree_astrea_rss_b"):
    if k in fig and fig[k]["value"] is not None:
        total_rss += fig[k]["value"]
fig["board"] = {"ram_b": BOARD_RAM_B, "clocks_hz": CLOCKS_HZ, "period_s": PERIOD_S,
                "a72_ipc_est": A72_IPC_EST, "a72_ipc_max": A72_IPC_MAX,
                "rss_three_processes_b": total_rss, "rss_share_of_board": total_rss / BOARD_RAM_B}
if ip is not None and iu is not None:
    for hz in CLOCKS_HZ:
        fig["board"][f"core0_share_{hz / 1e9:.0f}ghz"] = (ip + iu) / (A72_IPC_EST * hz) / PERIOD_S

with open(os.path.join(D, "budget.json"), "w") as f:
    json.dump(fig, f, indent=1)

print("| figure | value | load (1-min) | runs (target/budget/NAME.cmd) | how |")
print("|---|---|---|---|---|")
for what, v, unit, runs, how, ld in rows:
    print(f"| {what} | {fmt(v, unit)} | {ld} | {', '.join(runs)} | {how} |")
b = fig["board"]
print()
print(f"Three processes' resident sets (controller at steady state, supervisor with SmolLM2, "
      f"launcher): {fmt(total_rss, 'B')}, {100 * b['rss_share_of_board']:.1f} % of the board's 16 GB (16 GiB).")
for hz in CLOCKS_HZ:
    k = f"core0_share_{hz / 1e9:.0f}ghz"
    if k in b:
        print(f"A72 **estimate** at {hz / 1e9:.1f} GHz, one period with its update: "
              f"{100 * b[k]:.1f} % of core 0's 1 s period (IPC {A72_IPC_EST:g}).")
