"""Draws what the shipped Foxglove layout (config/monitoring/foxglove-layout.json) shows of a run,
from the run's own run.mcap: the arm and its ghost from /joint_states and /joint_states/desired
(posed by the URDF of /robot_description), e and phi_hat with the ESO's thresholds from /signals,
tau commanded beside tau applied (/signals, /applied) and the /log events. The messages are
decoded as Foxglove decodes them: MCAP's reader, and protobuf from each channel's
FileDescriptorSet. It is not a Foxglove screenshot (no Foxglove application runs where ftc is
built); it is the same topics, drawn.

    python docs/tools/foxglove_picture.py RUN_DIR OUT.png [--at SECONDS ...]

Needs docs/tools/requirements.txt (mcap, protobuf, numpy, matplotlib).
"""
import argparse
import json
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from mcap.reader import make_reader  # noqa: E402

# The tests' reader of the same topics: one way to build a channel's protobuf class.
sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests" / "python"))
from foxglove_mcap import message_class  # noqa: E402


def read(run):
    """The layout's topics: time (s from the first message) and values, per topic."""
    topics = {"/joint_states": [], "/joint_states/desired": [], "/signals": [], "/applied": [], "/log": []}
    urdf, classes, t0 = None, {}, None
    with open(run / "run.mcap", "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            t0 = message.log_time if t0 is None else t0
            t = (message.log_time - t0) / 1e9
            if channel.topic == "/robot_description":
                urdf = json.loads(message.data)["data"]
            elif channel.topic not in topics:
                continue
            elif channel.message_encoding == "protobuf":
                cls = classes.get(schema.id) or classes.setdefault(schema.id, message_class(schema))
                m = cls.FromString(message.data)
                if channel.topic == "/log":
                    topics["/log"].append((t, m.level, m.message))
                else:
                    topics[channel.topic].append((t, [j.position for j in m.joints]))
            else:
                topics[channel.topic].append((t, json.loads(message.data)))
    return urdf, topics


def rot(axis, angle):
    """Rodrigues: rotation by `angle` about unit `axis`."""
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def chain(urdf):
    """The URDF's joints in order: (origin xyz, origin rpy, axis or None for a fixed joint)."""
    out = []
    for j in ET.fromstring(urdf).iter("joint"):
        o = j.find("origin")
        xyz = [float(v) for v in (o.get("xyz", "0 0 0") if o is not None else "0 0 0").split()]
        rpy = [float(v) for v in (o.get("rpy", "0 0 0") if o is not None else "0 0 0").split()]
        ax = j.find("axis")
        axis = [float(v) for v in ax.get("xyz").split()] if j.get("type") != "fixed" and ax is not None else None
        out.append((xyz, rpy, axis))
    return out


def pose(joints, q):
    """Each joint frame's origin (and the tool's) for joint positions q."""
    r, p, points, i = np.eye(3), np.zeros(3), [np.zeros(3)], 0
    for xyz, rpy, axis in joints:
        p = p + r @ np.asarray(xyz)
        r = r @ rot([0, 0, 1], rpy[2]) @ rot([0, 1, 0], rpy[1]) @ rot([1, 0, 0], rpy[0])
        if axis is not None:
            r = r @ rot(axis, q[i])
            i += 1
        points.append(p)
    return np.array(points)


def at(series, t):
    """The message of `series` nearest time t."""
    return min(series, key=lambda m: abs(m[0] - t))[1]


def draw_arm(ax, joints, topics, t):
    q, qd = at(topics["/joint_states"], t), at(topics["/joint_states/desired"], t)
    for values, style in ((qd, dict(color="tab:green", alpha=0.35, lw=9)), (q, dict(color="tab:blue", lw=5))):
        pts = pose(joints, values)
        ax.plot(pts[:, 0], pts[:, 1], pts[:, 2], marker="o", **style)
    ax.set_title(f"3D: the arm (blue) and its ghost q_d (green), t = {t:.1f} s", fontsize=9)
    ax.set_xlim(-0.4, 0.4), ax.set_ylim(-0.4, 0.4), ax.set_zlim(0, 0.8)
    ax.set_box_aspect((1, 1, 1))
    ax.tick_params(labelsize=6)
    ax.view_init(elev=15, azim=-75)


def plot(ax, topics, lines, title, window=None):
    """`lines`: (topic, field, joint, label, style); a line with no number (NaN, null) is left out."""
    for topic, field, i, label, style in lines:
        shown = [m for m in topics[topic] if window is None or window[0] <= m[0] <= window[1]]
        ys = [m[1][field][i] for m in shown]
        if any(y is not None for y in ys):
            ax.plot([m[0] for m in shown], [np.nan if y is None else y for y in ys], label=label, **style)
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=6, ncol=3, loc="upper right")
    ax.tick_params(labelsize=7)


def log_lines(events, n):
    """The first n /log lines, a run of events that differ only in their numbers said once."""
    out, last = [], None
    for t, level, text in events:
        shape = "".join("#" if c.isdigit() else c for c in text)
        if out and shape == last:
            out[-1][3] += 1
        else:
            out.append([t, level, text, 1])
            last = shape
    names = {2: "INFO", 3: "WARN", 4: "ERROR"}
    return [f"{t:7.3f} {names.get(lv, lv):5} {x}" + (f"  (and {k - 1} more like it)" if k > 1 else "")
            for t, lv, x, k in out[:n]]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path)
    ap.add_argument("out", type=Path)
    ap.add_argument("--at", type=float, default=8.0, help="the moment the 3D panel shows (s)")
    a = ap.parse_args()
    urdf, topics = read(a.run)
    if urdf is None or not topics["/joint_states"]:
        raise SystemExit(f"{a.run / 'run.mcap'}: no /robot_description or /joint_states (a run.mcap from before issue 28?)")
    fig = plt.figure(figsize=(13, 7.5))
    draw_arm(fig.add_subplot(2, 3, 1, projection="3d"), chain(urdf), topics, a.at)
    c = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    joints = range(3)
    plot(fig.add_subplot(2, 3, 2), topics, [("/signals", "e", i, f"e{i + 1}", dict(lw=0.8, color=c[i])) for i in joints],
         "/signals.e (rad)")
    dashed = dict(ls="--", lw=0.7, color="grey")
    plot(fig.add_subplot(2, 3, 3), topics,
         [("/signals", "phi_hat", i, f"φ̂{i + 1}", dict(lw=0.8, color=c[i])) for i in joints]
         + [("/signals", b, i, f"{b[4:]}{i + 1}", dashed) for b in ("phi_upper", "phi_lower") for i in joints],
         "/signals.phi_hat, the ESO's thresholds dashed")
    w = (a.at, a.at + 0.06)
    plot(fig.add_subplot(2, 3, 4), topics,
         [("/signals", "tau", i, f"τ{i + 1}", dict(lw=1.2, color=c[i], drawstyle="steps-post")) for i in joints]
         + [("/applied", "tau", i, f"τa{i + 1}", dict(lw=0.8, ls=":", color="k", drawstyle="steps-post")) for i in joints],
         f"τ: /signals (commanded), /applied (dotted), N·m\n{w[0]:.2f}–{w[1]:.2f} s", window=w)
    ax = fig.add_subplot(2, 3, 5)
    ax.plot([m[0] for m in topics["/signals"]], [m[1]["blend"] for m in topics["/signals"]], lw=0.8)
    ax.set_title("/signals.blend (1 outside a switch)", fontsize=9)
    ax.tick_params(labelsize=7)
    log = fig.add_subplot(2, 3, 6)
    log.axis("off")
    log.text(0, 1, "/log\n" + "\n".join(log_lines(topics["/log"], 16)), va="top", family="monospace", fontsize=6.2)
    fig.suptitle(f"{a.run.name}: the layout's topics from run.mcap (drawn by docs/tools/foxglove_picture.py, not Foxglove)", fontsize=10)
    fig.tight_layout()
    fig.savefig(a.out, dpi=110)


if __name__ == "__main__":
    main()
