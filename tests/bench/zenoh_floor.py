"""zenoh's own floor between the two hosts of tests/bench/two_hosts.sh: a ping-pong of one frame's
size at the rig's rate over zenoh (Python's eclipse-zenoh, the gateway's zenoh version), with the
gateway's settings: peer mode, no scouting, the low-latency transport without QoS (its default;
`batched` for the batched transport with QoS), express puts at the real-time priority. The pong and
the ping each take the sample blocking in the subscriber's channel, or spin on it (polling).
Prints one JSON line of round-trip percentiles in µs, like udp_floor.py.

  pong:   zenoh_floor.py pong LISTEN_ENDPOINT MODE TRANSPORT          (on host B)
  ping:   zenoh_floor.py ping CONNECT_ENDPOINT MODE TRANSPORT RATE_HZ COUNT BYTES   (on host A)
  MODE: blocking | polling;  TRANSPORT: lowlatency | batched
"""
import json
import sys
import time

import zenoh

from udp_floor import round_trips


def session(endpoint, listen, transport):
    c = zenoh.Config()
    c.insert_json5("mode", '"peer"')
    c.insert_json5("scouting/multicast/enabled", "false")
    c.insert_json5("scouting/gossip/enabled", "false")
    if transport == "lowlatency":
        c.insert_json5("transport/unicast/lowlatency", "true")
        c.insert_json5("transport/unicast/qos/enabled", "false")
    c.insert_json5("listen/endpoints" if listen else "connect/endpoints", json.dumps([endpoint]))
    if not listen:
        c.insert_json5("listen/endpoints", "[]")
    return zenoh.open(c)


def take(sub, mode):
    """A sample: blocking waits in the channel, polling spins on it."""
    if mode == "blocking":
        return sub.recv()
    while (s := sub.try_recv()) is None:
        pass
    return s


def publisher(s, key):
    return s.declare_publisher(key, express=True, priority=zenoh.Priority.REAL_TIME)


def pong(endpoint, mode, transport):
    s = session(endpoint, True, transport)
    pub, sub = publisher(s, "floor/pong"), s.declare_subscriber("floor/ping")
    while True:
        data = take(sub, mode).payload.to_bytes()
        if data == b"end":
            break
        pub.put(data)
    s.close()


def ping(endpoint, mode, transport, rate, count, size):
    s = session(endpoint, False, transport)
    pub, sub = publisher(s, "floor/ping"), s.declare_subscriber("floor/pong")
    payload = b"\0" * size
    # Until the pong answers (the session's routes take a moment after opening).
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        pub.put(payload)
        time.sleep(0.05)
        if sub.try_recv() is not None:
            break
    else:
        sys.exit("zenoh_floor.py: no pong within 10 s")
    while sub.try_recv() is not None:
        pass
    figures = round_trips(lambda: (pub.put(payload), take(sub, mode)), mode, rate, count)
    pub.put(b"end")
    time.sleep(0.1)
    s.close()
    print(json.dumps({"mode": mode, "transport": transport, **figures}))


if __name__ == "__main__":
    a = sys.argv[1:]
    if len(a) == 4 and a[0] == "pong":
        pong(a[1], a[2], a[3])
    elif len(a) == 7 and a[0] == "ping":
        ping(a[1], a[2], a[3], float(a[4]), int(a[5]), int(a[6]))
    else:
        sys.exit(__doc__)
