"""ASTREA's four iceoryx2 messages for Python, written from ipc-types/README.md.

Every payload is a fixed-size `#[repr(C)]` struct without padding in native byte order, so a
`ctypes.Structure` with the same fields in the same order has the same layout; `type_name()`
returns the name the Rust side registers (`astrea.<Type>`), and `open_service` opens a service
with the same settings as the Rust binaries (iceoryx2 refuses to open a service whose payload
type name, size or alignment, or whose settings, differ). `layouts.py` prints these layouts,
and a test compares them with the Rust ones, field by field.

Requires the iceoryx2 Python package of the version the Rust crates use (requirements.txt).
"""

import ctypes

SCHEMA_VERSION = 4
MAX_SENSORS = 16
MAX_CORES = 16
JUSTIFICATION_BYTES = 192

# Tool codes and the ranges of the values they send (None: the value is not read; α's reset
# is exactly 0.2). The code names the lever: α 1-5, the target cost rate 11-15, the
# utilisation weight 21-25, the safety weight 31-35.
TOOLS = {
    "increase_exploration": (1, (0.4, 0.8)),
    "moderate_exploration": (2, (0.2, 0.4)),
    "decrease_exploration": (3, (0.05, 0.2)),
    "keep_alpha": (4, None),
    "reset_alpha": (5, (0.2, 0.2)),
    "raise_cost_target": (11, (0.01, 0.1)),
    "lower_cost_target": (13, (0.0, 0.01)),
    "keep_cost_target": (14, None),
    "reset_cost_target": (15, None),
    "raise_utilisation_weight": (21, (1.0, 3.0)),
    "lower_utilisation_weight": (23, (0.25, 1.0)),
    "keep_utilisation_weight": (24, None),
    "reset_utilisation_weight": (25, None),
    "raise_safety_weight": (31, (0.2, 1.0)),
    "lower_safety_weight": (33, (0.0, 0.2)),
    "keep_safety_weight": (34, None),
    "reset_safety_weight": (35, None),
}
TOOL_NAMES = {code: name for name, (code, _) in TOOLS.items()}
ROLES = {1: "controller", 2: "supervisor"}
STATES = {1: "starting", 2: "running", 3: "busy", 4: "stopping"}


class Counters(ctypes.Structure):
    """The controller's counters inside Telemetry."""

    _fields_ = [
        ("deadline_overruns", ctypes.c_uint64),
        ("alpha_accepted", ctypes.c_uint64),
        ("alpha_rejected", ctypes.c_uint64),
        ("violations", ctypes.c_uint64),
        ("guard_trips", ctypes.c_uint64),
        ("summaries_published", ctypes.c_uint64),
    ]


class Telemetry(ctypes.Structure):
    """One control step, controller -> anyone (`<prefix>/telemetry`)."""

    _fields_ = [
        ("schema_version", ctypes.c_uint32),
        ("n_sensors", ctypes.c_uint32),
        ("n_cores", ctypes.c_uint32),
        ("flags", ctypes.c_uint32),
        ("step", ctypes.c_uint64),
        ("episode", ctypes.c_uint64),
        ("episode_step", ctypes.c_uint32),
        ("reserved0", ctypes.c_uint32),
        ("mission_time_s", ctypes.c_double),
        ("alpha", ctypes.c_double),
        ("reward", ctypes.c_double),
        ("sensor_temp_c", ctypes.c_float * MAX_SENSORS),
        ("core_freq_khz", ctypes.c_uint32 * MAX_CORES),
        ("core_online", ctypes.c_uint8 * MAX_CORES),
        ("counters", Counters),
        ("period_ms", ctypes.c_float),
        ("worst_period_ms", ctypes.c_float),
        ("cpu_util_pct", ctypes.c_double),
    ]
    FLAG_GUARD = 1
    FLAG_COOLDOWN = 2
    FLAG_SUPERVISED = 4

    @staticmethod
    def type_name() -> str:
        return "astrea.Telemetry"


class EpisodeSummary(ctypes.Structure):
    """One finished episode, controller -> supervisor (`<prefix>/episode-summary`)."""

    _fields_ = [
        ("schema_version", ctypes.c_uint32),
        ("flags", ctypes.c_uint32),
        ("seq", ctypes.c_uint64),
        ("mission_time_start_s", ctypes.c_double),
        ("mission_time_end_s", ctypes.c_double),
        ("iterations", ctypes.c_uint32),
        ("near_limit_iterations", ctypes.c_uint32),
        ("danger_zone_pct", ctypes.c_double),
        ("avg_gradient_c_per_step", ctypes.c_double),
        ("peak_temp_c", ctypes.c_double),
        ("cpu_util_pct", ctypes.c_double),
        ("limit_c", ctypes.c_double),
        ("alpha", ctypes.c_double),
        ("reward_sum", ctypes.c_double),
        ("cost_target", ctypes.c_double),
        ("utilisation_weight", ctypes.c_double),
        ("safety_weight", ctypes.c_double),
    ]
    FLAG_TERMINATED = 1
    FLAG_TRUNCATED = 2
    FLAG_COST_TARGET = 4  # the learner has a target cost rate: cost_target is its value

    @staticmethod
    def type_name() -> str:
        return "astrea.EpisodeSummary"


class Justification(ctypes.Structure):
    """`FixedStr<192>`: a length and up to 192 bytes of UTF-8, zero-filled."""

    _fields_ = [("len", ctypes.c_uint32), ("bytes", ctypes.c_uint8 * JUSTIFICATION_BYTES)]

    def text(self) -> str:
        n = min(self.len, JUSTIFICATION_BYTES)
        return bytes(self.bytes[:n]).decode("utf-8", errors="replace")

    @classmethod
    def of(cls, text: str) -> "Justification":
        data = text.encode("utf-8")[:JUSTIFICATION_BYTES]
        # Cut at a character boundary, as the Rust side does.
        while data:
            try:
                data.decode("utf-8")
                break
            except UnicodeDecodeError:
                data = data[:-1]
        j = cls()
        j.len = len(data)
        ctypes.memmove(j.bytes, data, len(data))
        return j


class LeverDecision(ctypes.Structure):
    """One lever's move, supervisor -> controller (`<prefix>/alpha`)."""

    _fields_ = [
        ("schema_version", ctypes.c_uint32),
        ("tool", ctypes.c_uint32),
        ("window_id", ctypes.c_uint64),
        ("value", ctypes.c_double),
        ("asked_at_s", ctypes.c_double),
        ("latency_s", ctypes.c_double),
        ("prompt_tokens", ctypes.c_uint32),
        ("generated_tokens", ctypes.c_uint32),
        ("prompt_tokens_per_s", ctypes.c_float),
        ("gen_tokens_per_s", ctypes.c_float),
        ("flags", ctypes.c_uint32),
        ("justification", Justification),
    ]
    FLAG_LATE = 1

    @staticmethod
    def type_name() -> str:
        return "astrea.LeverDecision"


class Heartbeat(ctypes.Structure):
    """A liveness beat, both processes -> launcher (`<prefix>/heartbeat`)."""

    _fields_ = [
        ("schema_version", ctypes.c_uint32),
        ("role", ctypes.c_uint32),
        ("pid", ctypes.c_uint32),
        ("state", ctypes.c_uint32),
        ("seq", ctypes.c_uint64),
        ("mission_time_s", ctypes.c_double),
        ("uptime_ms", ctypes.c_uint64),
    ]

    @staticmethod
    def type_name() -> str:
        return "astrea.Heartbeat"


# Service suffix, payload type, and the settings of ipc-types/README.md ("Services"):
# history, max subscriber buffer, max publishers, max subscribers.
SERVICES = {
    "episode-summary": (EpisodeSummary, 1024, 1024, 4, 8),
    "alpha": (LeverDecision, 8, 16, 4, 8),
    "telemetry": (Telemetry, 1, 256, 4, 8),
    "heartbeat": (Heartbeat, 1, 16, 8, 8),
}


def open_service(node, prefix: str, suffix: str):
    """Opens (or creates) `<prefix>/<suffix>` with ASTREA's settings; returns (service, type)."""
    import iceoryx2 as iox2

    payload, history, buffer, publishers, subscribers = SERVICES[suffix]
    service = (
        node.service_builder(iox2.ServiceName.new(f"{prefix}/{suffix}"))
        .publish_subscribe(payload)
        .history_size(history)
        .subscriber_max_buffer_size(buffer)
        .max_publishers(publishers)
        .max_subscribers(subscribers)
        .enable_safe_overflow(True)
        .open_or_create()
    )
    return service, payload


def decision(tool: str, value: float, window_id: int, asked_at_s: float, why: str = "") -> LeverDecision:
    """A decision ready to publish (this schema version)."""
    d = LeverDecision()
    d.schema_version = SCHEMA_VERSION
    d.tool = TOOLS[tool][0] if tool in TOOLS else int(tool)
    d.window_id = window_id
    d.value = value
    d.asked_at_s = asked_at_s
    d.justification = Justification.of(why)
    return d


def telemetry_dict(t: Telemetry) -> dict:
    """A telemetry sample as plain Python values."""
    ns = min(t.n_sensors, MAX_SENSORS)
    nc = min(t.n_cores, MAX_CORES)
    return {
        "mission_time_s": t.mission_time_s,
        "step": t.step,
        "episode": t.episode,
        "alpha": t.alpha,
        "sensors_c": [round(float(x), 3) for x in t.sensor_temp_c[:ns]],
        "core_online": [int(x) for x in t.core_online[:nc]],
        "core_freq_khz": [int(x) for x in t.core_freq_khz[:nc]],
        "cpu_util_pct": t.cpu_util_pct,
        "violations": t.counters.violations,
        "alpha_accepted": t.counters.alpha_accepted,
        "alpha_rejected": t.counters.alpha_rejected,
        "cooling_down": bool(t.flags & Telemetry.FLAG_COOLDOWN),
    }
