"""Prints the layouts of astrea_ipc's structures as JSON: size, alignment, field offsets; and
the schema version and the tool table (codes and value ranges).

A test compares this with the Rust structs of ipc-types, field by field, so the two can
never drift apart unnoticed. Needs no iceoryx2.
"""

import ctypes
import json

import astrea_ipc as a

out = {}
for cls in [a.Telemetry, a.EpisodeSummary, a.LeverDecision, a.Heartbeat, a.Counters, a.Justification]:
    out[cls.__name__] = {
        "size": ctypes.sizeof(cls),
        "align": ctypes.alignment(cls),
        "fields": {name: getattr(cls, name).offset for name, _ in cls._fields_},
    }
out["schema_version"] = a.SCHEMA_VERSION
out["tools"] = {name: {"code": code, "range": rng} for name, (code, rng) in a.TOOLS.items()}
print(json.dumps(out, indent=1, sort_keys=True))
