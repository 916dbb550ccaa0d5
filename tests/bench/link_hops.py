"""Where a remote cycle's time goes: the per-hop table of a run with its controller on the other
host (`ftcctl up --remote-controller`), from both gateways' `--stamps DIR` files and the run's
recording (the bridge's latch time, the controller's send time and compute time per cycle).

  usage: link_hops.py STAMPS_DIR RUN_DIR   (prints a Markdown table)

Each hop within a host is on that host's clock. Across the link only the round trip means
something between two machines: (torque arrived on A − encoder put on A) − (torque put on B −
encoder arrived on B). The two one-way rows are shown too: on this machine both network
namespaces read one kernel clock. The last hand-over, gateway A's publish → the bridge's read,
is not stamped per cycle (the bridge keeps percentiles only); the table's total ends at gateway
A's publish and is printed beside the bridge's own encoder → torque latency.
"""
import glob, json, struct, sys
from mcap.reader import make_reader


def load(d, what):
    files = glob.glob(f"{d}/{what}-*.csv")
    if not files:
        sys.exit(f"link_hops.py: no {what}-*.csv in {d} (were the gateways started with --stamps?)")
    rows = {}
    for line in open(files[0]):
        k, a, b = map(int, line.split(","))
        rows[k] = (a, b)
    return rows


def main(stamps, run):
    eo, ei, to, ti = (load(stamps, w) for w in ("out-encoder", "in-encoder", "out-torque", "in-torque"))
    torque = {}
    with open(f"{run}/run.mcap", "rb") as f:
        for _, _, msg in make_reader(f).iter_messages(topics=["/torque/raw"]):
            k, t_latch, t_sent, compute = struct.unpack_from("<QQQQ", msg.data)
            torque[k] = (t_latch, t_sent, compute)
    names = [
        ("A", "bridge latched → gateway A read the encoder frame"),
        ("A", "gateway A read → zenoh put returned"),
        ("A→B", "on the link, one way (one clock)"),
        ("B", "gateway B's callback → encoder published on B"),
        ("B", "published → the controller took it"),
        ("B", "the controller's compute"),
        ("B", "torque sent → gateway B read it"),
        ("B", "gateway B read → zenoh put returned"),
        ("B→A", "on the link, one way (one clock)"),
        ("A", "gateway A's callback → torque published on A"),
        ("A↔B", "the link's round trip (A's time out minus B's residence)"),
        ("A", "total: bridge latched → torque published on A"),
    ]
    hops = [[] for _ in names]
    for k, (t_latch, t_sent, compute) in torque.items():
        if k < 100 or any(k not in m for m in (eo, ei, to, ti)):
            continue
        (a_read, a_put), (b_in, b_pub), (b_read, b_put), (a_in, a_pub) = eo[k], ei[k], to[k], ti[k]
        start = t_sent - compute
        v = [a_read - t_latch, a_put - a_read, b_in - a_put, b_pub - b_in, start - b_pub, compute,
             b_read - t_sent, b_put - b_read, a_in - b_put, a_pub - a_in,
             (a_in - a_put) - (b_put - b_in), a_pub - t_latch]
        for h, x in zip(hops, v):
            h.append(x / 1e3)
    if not hops[0]:
        sys.exit("link_hops.py: no cycle is in both gateways' stamps and the recording")
    pct = lambda v, p: sorted(v)[min(len(v) - 1, int(len(v) * p))]
    print(f"| hop ({len(hops[0])} cycles) | host | p50 µs | p90 µs | p99 µs |")
    print("|---|---|---|---|---|")
    for (host, name), v in zip(names, hops):
        print(f"| {name} | {host} | {pct(v, .5):.0f} | {pct(v, .9):.0f} | {pct(v, .99):.0f} |")
    d = json.load(open(f"{run}/deadline.json"))
    lat = d["latency_us"]
    print(f"| the bridge's encoder → torque latency (answers on time) | A | {lat['p50']:.0f} | {lat['p90']:.0f} | {lat['p99']:.0f} |")


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2])
