"""A non-Rust zenoh client of an ftc gateway (tests/tests/network.rs; docs/two-hosts.md).

Usage: zenoh_reader.py ENDPOINT RIG SECONDS

Connects to the gateway at ENDPOINT, reads ftc/<rig>/json/telemetry for SECONDS, then sends a
malformed request (3 bytes) to ftc/<rig>/channel/control and asks the rig side's gateway status
(ftc/<rig>/gateway/rig). Prints one JSON object: the telemetry frames' cycles and flags, the
error reply to the malformed request, and the status.
"""

import json
import sys
import threading
import time

import zenoh


def main():
    endpoint, rig, seconds = sys.argv[1], sys.argv[2], float(sys.argv[3])
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("listen/endpoints", "[]")
    conf.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(conf)

    frames = []
    lock = threading.Lock()

    def on_telemetry(sample):
        frame = json.loads(sample.payload.to_bytes())
        with lock:
            frames.append((frame["k"], frame["flags"]))

    sub = session.declare_subscriber(f"ftc/{rig}/json/telemetry", on_telemetry)
    time.sleep(seconds)
    sub.undeclare()

    malformed = None
    for reply in session.get(f"ftc/{rig}/channel/control", payload=b"\x01\x02\x03", timeout=3.0):
        if reply.err is not None:
            malformed = reply.err.payload.to_string()
        else:
            malformed = "answered: " + reply.ok.payload.to_bytes().hex()

    status = None
    for reply in session.get(f"ftc/{rig}/gateway/rig", timeout=3.0):
        if reply.ok is not None:
            status = json.loads(reply.ok.payload.to_bytes())

    session.close()
    with lock:
        ks = [k for k, _ in frames]
        flags = [f for _, f in frames]
    print(json.dumps({"k": ks, "flags": flags, "malformed_reply": malformed, "status": status}))


if __name__ == "__main__":
    main()
