"""The far end of the chaos campaign's link: a zenoh reader of the rig's telemetry through its
gateway, in a network namespace. Appends one JSON line a second to OUT: the time, the frames got
that second, the newest cycle. Reopens its session after 3 s without a frame (a cut, a dead
gateway), so it reads again once the link is back.

    listener.py ENDPOINT RIG OUT
"""

import json
import sys
import threading
import time

import zenoh


def session(endpoint):
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("listen/endpoints", "[]")
    conf.insert_json5("scouting/multicast/enabled", "false")
    # No shared-memory segments: this reader is killed at the campaign's end and would leave them.
    conf.insert_json5("transport/shared_memory/enabled", "false")
    return zenoh.open(conf)


def main():
    endpoint, rig, out = sys.argv[1], sys.argv[2], sys.argv[3]
    lock, got, newest, quiet_since = threading.Lock(), [0], [None], [time.time()]

    def on_telemetry(sample):
        k = json.loads(sample.payload.to_bytes())["k"]
        with lock:
            got[0] += 1
            newest[0] = k
            quiet_since[0] = time.time()

    t0 = time.time()
    while True:
        try:
            s = session(endpoint)
            sub = s.declare_subscriber(f"ftc/{rig}/json/telemetry", on_telemetry)
        except Exception:  # the gateway is down: try again
            time.sleep(1)
            continue
        while time.time() - quiet_since[0] < 3:
            time.sleep(1)
            with lock:
                line = {"t": round(time.time() - t0, 1), "count": got[0], "newest": newest[0]}
                got[0] = 0
            with open(out, "a") as f:
                f.write(json.dumps(line) + "\n")
        sub.undeclare()
        s.close()
        quiet_since[0] = time.time()


if __name__ == "__main__":
    main()
