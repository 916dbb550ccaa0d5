"""Reads a run folder's run.mcap with MCAP's own Python library and decodes its Foxglove topics
with Google's protobuf runtime, by the FileDescriptorSet each channel's schema carries (as
Foxglove does). Prints one JSON object: the channels (topic -> schema name, encodings), the
/joint_states messages, whether their positions equal trace.csv's q_1..q_N bit for bit, cycle by
cycle in order, whether /applied's τ equals trace.csv's tau_applied_1..N likewise, and the /log
messages.

    python foxglove_mcap.py RUN_DIR
"""
import csv
import json
import struct
import sys
from pathlib import Path

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from mcap.reader import make_reader


def message_class(schema):
    fds = descriptor_pb2.FileDescriptorSet.FromString(schema.data)
    pool = descriptor_pool.DescriptorPool()
    for f in fds.file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))


def bits(x):
    return struct.pack("<d", x)


def main(run):
    channels, classes, states, logs, applied = {}, {}, [], [], []
    with open(run / "run.mcap", "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages():
            channels[channel.topic] = {
                "schema": schema.name if schema else None,
                "schema_encoding": schema.encoding if schema else None,
                "message_encoding": channel.message_encoding,
            }
            if channel.topic == "/applied":
                applied.append(json.loads(message.data)["tau"])
            if channel.message_encoding != "protobuf":
                continue
            cls = classes.get(schema.id) or classes.setdefault(schema.id, message_class(schema))
            m = cls.FromString(message.data)
            if channel.topic == "/joint_states":
                states.append((message.log_time, [j.name for j in m.joints], [j.position for j in m.joints]))
            elif channel.topic == "/log":
                logs.append({"level": m.level, "message": m.message})
    with open(run / "trace.csv") as f:
        rows = list(csv.DictReader(f))
    joints = sorted(k for k in rows[0] if k.startswith("q_") and k[2:].isdigit()) if rows else []
    trace_q = [[float(r[k]) for k in joints] for r in rows]
    mismatch = None
    for k, ((_, _, q), t) in enumerate(zip(states, trace_q)):
        if [bits(x) for x in q] != [bits(x) for x in t]:
            mismatch = {"cycle": k, "mcap": q, "trace": t}
            break
    taus = sorted(k for k in rows[0] if k.startswith("tau_applied_")) if rows else []
    trace_tau = [[float(r[k]) for k in taus] for r in rows]
    applied_mismatch = next(
        ({"cycle": k, "mcap": a, "trace": t}
         for k, (a, t) in enumerate(zip(applied, trace_tau))
         if [bits(x) for x in a] != [bits(x) for x in t]),
        None,
    )
    print(json.dumps({
        "channels": channels,
        "joint_states": len(states),
        "trace_rows": len(trace_q),
        "names": states[0][1] if states else [],
        "in_order": all(a[0] <= b[0] for a, b in zip(states, states[1:])),
        "equal": mismatch is None and len(states) == len(trace_q),
        "first_mismatch": mismatch,
        "applied_equal": applied_mismatch is None and len(applied) == len(trace_tau) > 0,
        "applied_mismatch": applied_mismatch,
        "log": logs,
    }))


if __name__ == "__main__":
    main(Path(sys.argv[1]))
