"""The bare network's floor between the two hosts of tests/bench/two_hosts.sh: a UDP ping-pong of
one frame's size at the rig's rate, the echo and the client each blocking in recv, or polling it
(non-blocking, spinning). Prints one JSON line of round-trip percentiles in µs.

  echo:   udp_floor.py echo PORT MODE            (on host B; MODE: blocking | polling)
  client: udp_floor.py ping ADDR PORT MODE RATE_HZ COUNT BYTES   (on host A)
"""
import json, socket, sys, time


def recv(s):
    """A datagram: a blocking socket waits in the kernel, a non-blocking one is spun on."""
    while True:
        try:
            return s.recvfrom(2048)
        except BlockingIOError:
            pass


def echo(port, mode):
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("0.0.0.0", port))
    s.setblocking(mode == "blocking")
    while True:
        data, peer = recv(s)
        if data == b"end":
            return
        s.sendto(data, peer)


def round_trips(exchange, mode, rate, count):
    """`count` timed calls of `exchange()` (one send and its answer) paced at `rate`, after 50
    untimed ones: blocking sleeps to 200 µs before each send, polling spins. The round trips'
    percentiles in µs."""
    period, rtt = 1.0 / rate, []
    t_next = time.monotonic() + 0.2
    for i in range(count + 50):
        while (now := time.monotonic()) < t_next:
            if mode == "blocking":
                time.sleep(max(0.0, t_next - now - 0.0002))
        t = time.perf_counter()
        exchange()
        if i >= 50:
            rtt.append((time.perf_counter() - t) * 1e6)
        t_next += period
    rtt.sort()
    p = lambda q: rtt[min(len(rtt) - 1, int(len(rtt) * q))]
    return {"p50_us": p(0.5), "p90_us": p(0.9), "p99_us": p(0.99), "n": len(rtt)}


def ping(addr, port, mode, rate, count, size):
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.setblocking(mode == "blocking")
    payload = b"\0" * size

    def exchange():
        s.sendto(payload, (addr, port))
        recv(s)

    figures = round_trips(exchange, mode, rate, count)
    s.sendto(b"end", (addr, port))
    print(json.dumps({"mode": mode, **figures}))


if __name__ == "__main__":
    if len(sys.argv) == 4 and sys.argv[1] == "echo":
        echo(int(sys.argv[2]), sys.argv[3])
    elif len(sys.argv) == 8 and sys.argv[1] == "ping":
        ping(sys.argv[2], int(sys.argv[3]), sys.argv[4], float(sys.argv[5]), int(sys.argv[6]), int(sys.argv[7]))
    else:
        sys.exit(__doc__)
