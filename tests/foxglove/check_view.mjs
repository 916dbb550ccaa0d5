// A Foxglove WebSocket client against `ftcctl foxglove`, as the Foxglove app is one: it offers
// only the SDK's subprotocol `foxglove.sdk.v1`, decodes foxglove.JointStates with the schema the
// server advertises (a base64 FileDescriptorSet) and calls the rig's services. It prints one JSON
// object of what it saw; tests/tests/foxglove.rs asserts on it.
//
//   node check_view.mjs URL FTCCTL RIG control|readonly
//
// control: decodes 2 s of /joint_states beside `ftcctl status`, makes a switch with `ftcctl switch`
// and waits for its /log event, calls /ftc/switch, then sends bad input (a malformed message, a
// subscription to an unknown channel, service calls with bad arguments). readonly: checks that no
// service that changes the rig is offered and that a call to one is refused.
import wsProtocol from "@foxglove/ws-protocol";
import protobuf from "protobufjs";
import descriptor from "protobufjs/ext/descriptor/index.js";
import { execFileSync } from "node:child_process";
import WebSocket from "ws";

const { FoxgloveClient } = wsProtocol;

const [url, ftcctl, rig, mode] = process.argv.slice(2);
const out = { mode, channels: {}, services: [], joint_states: 0, errors: [] };
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
const status = () =>
  JSON.parse(execFileSync(ftcctl, ["status", "--rig", rig, "--json"], { encoding: "utf8" }));
const deadline = setTimeout(() => finish("timed out"), 60000);

const ws = new WebSocket(url, ["foxglove.sdk.v1"]);
const client = new FoxgloveClient({ ws });
const channels = new Map(); // topic -> channel
const decoders = new Map(); // channel id -> decode(bytes)
const subs = new Map(); // subscription id -> topic
const received = new Map(); // topic -> [decoded]
let services = [];
const calls = new Map(); // call id -> resolve
let nextCall = 1;
const statuses = [];

client.on("error", (e) => out.errors.push(String(e)));
client.on("status", (s) => statuses.push(s.message));
client.on("advertise", (list) => {
  for (const c of list) {
    channels.set(c.topic, c);
    out.channels[c.topic] = { schemaName: c.schemaName, encoding: c.encoding, schemaEncoding: c.schemaEncoding };
    if (c.encoding === "protobuf") {
      const fds = descriptor.FileDescriptorSet.decode(Buffer.from(c.schema, "base64"));
      const type = protobuf.Root.fromDescriptor(fds).lookupType(c.schemaName);
      decoders.set(c.id, (b) => type.toObject(type.decode(b), { longs: Number, defaults: true }));
      out.channels[c.topic].descriptorBytes = Buffer.from(c.schema, "base64").length;
    } else {
      decoders.set(c.id, (b) => JSON.parse(Buffer.from(b).toString("utf8")));
    }
  }
});
client.on("advertiseServices", (list) => {
  services = services.concat(list);
  out.services = services.map((s) => s.name);
});
client.on("message", ({ subscriptionId, data }) => {
  const topic = subs.get(subscriptionId);
  const c = channels.get(topic);
  const bytes = new Uint8Array(data.buffer, data.byteOffset, data.byteLength);
  (received.get(topic) ?? received.set(topic, []).get(topic)).push({ at: Date.now(), m: decoders.get(c.id)(bytes) });
});
const answer = (kind) => (r) => {
  const resolve = calls.get(r.callId);
  calls.delete(r.callId);
  if (!resolve) return;
  if (kind === "ok") resolve({ ok: true, text: Buffer.from(r.data.buffer, r.data.byteOffset, r.data.byteLength).toString("utf8") });
  else resolve({ ok: false, text: r.message });
};
client.on("serviceCallResponse", answer("ok"));
client.on("serviceCallFailure", answer("failure"));

function call(serviceId, payload) {
  const callId = nextCall++;
  const data = new TextEncoder().encode(typeof payload === "string" ? payload : JSON.stringify(payload));
  return new Promise((resolve) => {
    calls.set(callId, resolve);
    client.sendServiceCallRequest({ serviceId, callId, encoding: "json", data });
    setTimeout(() => calls.has(callId) && (calls.delete(callId), resolve({ ok: false, text: "no answer in 5 s" })), 5000);
  });
}
const service = (name) => services.find((s) => s.name === name);
function subscribe(topic) {
  const c = channels.get(topic);
  if (!c) throw new Error(`no channel ${topic} advertised; have ${[...channels.keys()]}`);
  subs.set(client.subscribe(c.id), topic);
}
const law = () => status().controller.active;

async function control() {
  // 2 s of joint states, beside `ftcctl status` (each read at its own moment: the nearest message).
  const t0 = Date.now();
  const agree = [];
  while (Date.now() - t0 < 2500) {
    await sleep(500);
    const s = status();
    const at = Date.now();
    await sleep(300);
    // The messages of the 300 ms either side of the status answer bracket its q.
    const win = (received.get("/joint_states") ?? []).filter((x) => Math.abs(x.at - at) <= 300);
    const q = s.controller.q ?? [];
    const lo = q.map((_, i) => Math.min(...win.map((x) => x.m.joints[i].position)));
    const hi = q.map((_, i) => Math.max(...win.map((x) => x.m.joints[i].position)));
    agree.push({ status_q: q, lo, hi, messages: win.length, inside: win.length > 0 && q.length > 0 && q.every((v, i) => v >= lo[i] - 1e-9 && v <= hi[i] + 1e-9) });
  }
  const js = received.get("/joint_states") ?? [];
  out.joint_states = js.length;
  out.joint_states_span_s = js.length > 1 ? (js[js.length - 1].at - js[0].at) / 1000 : 0;
  out.joint_names = js.length ? js[0].m.joints.map((j) => j.name) : [];
  out.positions_finite = js.every((x) => x.m.joints.every((j) => Number.isFinite(j.position)));
  out.agree = agree;
  const applied = received.get("/applied") ?? [];
  out.applied = applied.length;
  out.applied_finite = applied.every((x) => x.m.tau.length === 3 && x.m.tau.every(Number.isFinite));
  // A switch made with ftcctl, seen on /log.
  const before = law();
  const target = before === "s-tsmc1" ? "s-tsmc2" : "s-tsmc1";
  execFileSync(ftcctl, ["switch", target, "--rig", rig], { encoding: "utf8" });
  await sleep(1500);
  out.switch_logs = (received.get("/log") ?? []).map((x) => ({ level: x.m.level, message: x.m.message })).filter((l) => l.message.startsWith("switch"));
  out.switched_by_ftcctl_to = target;
  // The switch service.
  const sw = service("/ftc/switch");
  out.service_switch = sw ? await call(sw.id, { law: "baseline", hard: true }) : null;
  await sleep(300);
  out.law_after_service = law();
  // Bad input: each refused with a reason, counted, the rig unchanged.
  const lawBefore = law();
  ws.send("{this is not json");
  client.subscribe(987654);
  out.bad_args = [];
  if (sw) {
    out.bad_args.push(await call(sw.id, { law: 5 }));
    out.bad_args.push(await call(sw.id, { law: "s-tsmc2", bogus: true }));
    out.bad_args.push(await call(sw.id, "{not json"));
  }
  const inject = service("/ftc/fault/inject");
  if (inject) out.bad_args.push(await call(inject.id, { joint: 1 }));
  await sleep(1500);
  out.law_after_bad_input = law();
  out.law_before_bad_input = lawBefore;
}

async function readonly() {
  await sleep(1000);
  const before = law();
  out.law_before = before;
  const st = service("/ftc/status");
  out.status_call = st ? await call(st.id, {}) : null;
  // A call to a service the view does not offer (the next id after the ones it offers).
  const id = Math.max(0, ...services.map((s) => s.id)) + 1;
  out.unoffered_call = await call(id, { law: before === "s-tsmc1" ? "s-tsmc2" : "s-tsmc1" });
  await sleep(300);
  out.law_after = law();
  const js = received.get("/joint_states") ?? [];
  out.joint_states = js.length;
}

function finish(error) {
  clearTimeout(deadline);
  if (error) out.errors.push(error);
  out.statuses = statuses;
  const view = received.get("/ftc/view") ?? [];
  out.view = view.length ? view[view.length - 1].m : null;
  process.stdout.write(JSON.stringify(out) + "\n");
  ws.close();
  process.exit(0);
}

client.on("open", async () => {
  try {
    await sleep(500); // the advertisements
    for (const t of ["/joint_states", "/joint_states/desired", "/signals", "/applied", "/log", "/ftc/view"]) subscribe(t);
    await (mode === "control" ? control() : readonly());
    await sleep(1200); // one more /ftc/view
    finish();
  } catch (e) {
    finish(String(e?.stack ?? e));
  }
});
