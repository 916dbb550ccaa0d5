//! `run.mcap` (record and replay): a `sim` run's recording has every cycle on every stream and
//! JSON equal to its trace; a lockstep `up` run's recording equals the `sim` run's message for
//! message (stamps and compute times set aside); replay reproduces the torques bit for bit in
//! process and through controller-svc, and another law gives a difference; bad files exit 2 and
//! leave nothing; MCAP's own Python library reads the file; `ftcctl record` attached to running
//! rigs keeps every lockstep cycle and counts what real time could not keep.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use controller_svc::recording::codec::{self, Recorded};
use controller_svc::recording::Recording;
use ftc_shared::ipc::frames::{DriveFrame, EncoderFrame, PlantFrame, TelemetryFrame, TorqueFrame};
use ftc_shared::ipc::stream::Stream;
use ftc_tests::{bin, busy_slot, config, realtime_config, realtime_slot, run_ok, scratch, trace};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::OnceLock;

const CYCLES: usize = 1500;

/// 3 s of the paper scenario at 500 Hz with a bumpless switch at cycle 600, by `verb` (`sim` or
/// `up`) into a scratch folder, once per test process.
fn run(verb: &'static str) -> &'static Path {
    static SIM: OnceLock<PathBuf> = OnceLock::new();
    static UP: OnceLock<PathBuf> = OnceLock::new();
    let cell = if verb == "sim" { &SIM } else { &UP };
    cell.get_or_init(|| {
        let _slot = busy_slot();
        let out = scratch(&format!("mcap-{verb}"));
        let cfg = config("paper-sim.toml");
        let mut cmd = Command::new(bin("ftcctl"));
        cmd.args([verb, "--config", cfg.to_str().unwrap(), "--controller", "s-tsmc1", "--duration", "3"])
            .args(["--switch-at", "600:s-tsmc2", "--quiet", "--out", out.to_str().unwrap()]);
        if verb == "up" {
            cmd.args(["--rig", "mcap-up"]);
        }
        run_ok(&mut cmd);
        out
    })
}

fn open(dir: &Path) -> Recording {
    Recording::open(&dir.join("run.mcap")).unwrap()
}

fn num(v: &serde_json::Value) -> f64 {
    match v {
        serde_json::Value::String(s) if s == "NaN" => f64::NAN,
        other => other.as_f64().unwrap_or_else(|| panic!("{other} is not a number")),
    }
}

#[test]
fn a_sim_recording_has_every_cycle_and_json_equal_to_its_trace() {
    let dir = run("sim");
    let rec = open(dir);
    let counts: std::collections::BTreeMap<String, u64> =
        rec.channels().unwrap().into_iter().map(|c| (c.topic, c.messages)).collect();
    for s in ["encoder", "torque", "drive", "telemetry"] {
        assert_eq!(counts[&format!("/{s}")], CYCLES as u64, "{s}");
        assert_eq!(counts[&format!("/{s}/raw")], CYCLES as u64, "{s}");
    }
    assert_eq!(counts["/plant"], CYCLES as u64 + 1, "the plant's state at every tick, the end's included");
    let frames: Vec<EncoderFrame> = rec.frames().unwrap();
    assert!(frames.iter().enumerate().all(|(k, f)| f.k == k as u64), "one encoder frame per cycle, in order");

    let (header, rows) = trace(dir);
    assert_eq!(rows.len(), CYCLES);
    let col =
        |name: &str| header.iter().position(|h| h == name).unwrap_or_else(|| panic!("no column {name}"));
    let telemetry = rec.json(Stream::Telemetry).unwrap();
    let drive = rec.json(Stream::Drive).unwrap();
    let plant = rec.json(Stream::Plant).unwrap();
    let mut compared = 0;
    for (k, row) in rows.iter().enumerate() {
        let (t, d) = (&telemetry[k], &drive[k]);
        assert_eq!(t["cycle"], k as u64);
        assert_eq!(t["controller"].as_str().unwrap(), row[col("controller")], "cycle {k}");
        for g in ["q_des", "q", "e", "tau", "phi_hat", "sync", "ed", "s"] {
            for j in 1..=3 {
                let name = format!("{g}_{j}");
                let csv: f64 = row[col(&name)].parse().unwrap();
                assert_eq!(num(&t[&name]).to_bits(), csv.to_bits(), "cycle {k}, {name}");
                compared += 1;
            }
        }
        for j in 1..=3 {
            let csv: f64 = row[col(&format!("tau_applied_{j}"))].parse().unwrap();
            assert_eq!(num(&d[&format!("tau_applied_{j}")]).to_bits(), csv.to_bits(), "cycle {k}");
            let csv: f64 = row[col(&format!("q_true_{j}"))].parse().unwrap();
            assert_eq!(num(&plant[k][&format!("q_true_{j}")]).to_bits(), csv.to_bits(), "cycle {k}");
            // PlantFrame{k+1} carries cycle k's true disturbance.
            let csv: f64 = row[col(&format!("phi_true_{j}"))].parse().unwrap();
            assert_eq!(
                num(&plant[k + 1][&format!("phi_true_prev_{j}")]).to_bits(),
                csv.to_bits(),
                "cycle {k}"
            );
        }
        assert_eq!(d["clamped"].as_u64().unwrap().to_string(), row[col("clamped")]);
        assert_eq!(t["fault_detected"].as_u64().unwrap().to_string(), row[col("fault_detected")]);
        assert_eq!(num(&t["blend"]).to_bits(), row[col("blend")].parse::<f64>().unwrap().to_bits());
    }
    assert_eq!(compared, CYCLES * 24);
    assert_eq!(telemetry[600]["switch_from"], "s-tsmc1", "the switch is marked at its cycle");
    assert_eq!(telemetry[600]["controller"], "s-tsmc2");
    let names: Vec<String> = rec.attachments().unwrap().into_iter().map(|(n, _)| n).collect();
    for want in ["config.toml", "fara_at2_3dof.urdf", "report.json"] {
        assert!(names.iter().any(|n| n == want), "{want} attached: {names:?}");
    }
    let (start, end, _) = rec.time_range().unwrap();
    assert_eq!((start, end), (0, CYCLES as u64 * 2_000_000), "log time is k·T from the start");
}

/// A frame with its wall-clock stamps and compute time zeroed.
fn stampless<F: Recorded>(bytes: &[u8], zero: impl Fn(&mut F)) -> Vec<u8> {
    let mut f: F = codec::from_raw(bytes).unwrap();
    zero(&mut f);
    codec::raw(&f).to_vec()
}

/// A recording's messages with the stamps that differ between runs set aside.
fn comparable(rec: &Recording) -> Vec<(String, u64, u32, Vec<u8>)> {
    rec.messages()
        .unwrap()
        .into_iter()
        .map(|m| {
            let (topic, log_time, seq, data) = (m.topic, m.log_time, m.sequence, m.data);
            let data = match topic.as_str() {
                "/encoder/raw" => stampless::<EncoderFrame>(&data, |f| f.t_latch_ns = 0),
                "/torque/raw" => stampless::<TorqueFrame>(&data, |f| {
                    (f.t_latch_ns, f.t_sent_ns, f.compute_ns) = (0, 0, 0);
                }),
                "/drive/raw" => stampless::<DriveFrame>(&data, |f| (f.t_sent_ns, f.t_answer_ns) = (0, 0)),
                "/plant/raw" => stampless::<PlantFrame>(&data, |f| f.t_sent_ns = 0),
                "/telemetry/raw" => stampless::<TelemetryFrame>(&data, |f| f.compute_ns = 0),
                // Protobuf, stamped with the log time alone (k·T in lockstep).
                "/joint_states" | "/joint_states/desired" | "/log" => data,
                _ => {
                    let mut v: serde_json::Value = serde_json::from_slice(&data).unwrap();
                    for key in ["t_latch_ns", "t_sent_ns", "compute_us"] {
                        v.as_object_mut().unwrap().remove(key);
                    }
                    v.to_string().into_bytes()
                }
            };
            (topic, log_time, seq, data)
        })
        .collect()
}

#[test]
fn a_lockstep_up_recording_equals_the_sim_recording_message_for_message() {
    let (sim, up) = (open(run("sim")), open(run("up")));
    let by_topic = |rec: &Recording| {
        let mut m: std::collections::BTreeMap<String, Vec<(u64, u32, Vec<u8>)>> = Default::default();
        for (topic, t, seq, data) in comparable(rec) {
            m.entry(topic).or_default().push((t, seq, data));
        }
        m
    };
    let (a, b) = (by_topic(&sim), by_topic(&up));
    assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>());
    for (topic, msgs) in &a {
        assert_eq!(msgs.len(), b[topic].len(), "{topic}");
        for (i, (x, y)) in msgs.iter().zip(&b[topic]).enumerate() {
            assert_eq!(x, y, "{topic}, message {i} differs");
        }
    }
    assert_eq!(up.metadata().unwrap()["mode"], "lockstep");
}

fn replay(file: &Path, out: &Path, extra: &[&str]) -> serde_json::Value {
    let mut cmd = Command::new(bin("ftcctl"));
    cmd.args(["replay", file.to_str().unwrap(), "--out", out.to_str().unwrap()]).args(extra);
    run_ok(&mut cmd);
    serde_json::from_str(&std::fs::read_to_string(out.join("replay.json")).unwrap()).unwrap()
}

#[test]
fn replay_with_the_runs_own_law_reproduces_its_torques_bit_for_bit() {
    let up = run("up");
    let file = up.join("run.mcap");
    for (name, extra) in [("in-process", &[][..]), ("through-service", &["--through-service"][..])] {
        let _slot = busy_slot();
        let out = scratch(&format!("mcap-replay-{name}"));
        let r = replay(&file, &out, extra);
        let d = &r["difference"];
        assert_eq!(d["cycles_compared"], CYCLES as u64, "{name}");
        assert_eq!(d["differing_cycles"], 0, "{name}: {d}");
        assert_eq!(d["first_differing_cycle"], serde_json::Value::Null, "{name}");
        assert_eq!(r["switches_replayed"], 1, "{name}: the recorded switch at cycle 600");
        assert_eq!(r["law"], "s-tsmc1");
        // Its trace is the run's: the replayed law's columns and the recorded drive and plant.
        let a = std::fs::read_to_string(up.join("trace.csv")).unwrap();
        let b = std::fs::read_to_string(out.join("trace.csv")).unwrap();
        assert_eq!(a, b, "{name}: the replay's trace equals the run's");
        let replayed = Recording::open(&out.join("run.mcap")).unwrap();
        let tau: Vec<TorqueFrame> = replayed.frames().unwrap();
        assert_eq!(tau.len(), CYCLES);
        assert!(std::fs::read_to_string(out.join("replay.md")).unwrap().contains("bit for bit"));
    }
}

#[test]
fn replay_with_another_law_reports_how_far_its_torques_are() {
    let out = scratch("mcap-replay-other");
    let r = replay(&run("sim").join("run.mcap"), &out, &["--controller", "baseline"]);
    let d = &r["difference"];
    assert_eq!(d["cycles_compared"], CYCLES as u64);
    assert!(d["differing_cycles"].as_u64().unwrap() > 0, "{d}");
    let first = d["first_differing_cycle"].as_u64().unwrap();
    assert!(first < 10, "the laws differ from the start: {first}");
    for j in 0..3 {
        assert!(d["max_abs_nm"][j].as_f64().unwrap() > 0.0 && d["rms_nm"][j].as_f64().unwrap() > 0.0, "{d}");
    }
    assert_eq!(r["switches_replayed"], 0, "a law given on the command line runs throughout");
    let md = std::fs::read_to_string(out.join("replay.md")).unwrap();
    assert!(md.contains("does not react"), "{md}");
}

/// The byte ranges of the chunk records' bodies in an MCAP file (opcode 0x06; records are an
/// opcode byte and a little-endian u64 length after the 8-byte magic).
fn chunk_bodies(file: &[u8]) -> Vec<(usize, usize)> {
    let (mut pos, mut chunks) = (8, Vec::new());
    while pos + 9 <= file.len() {
        let len = u64::from_le_bytes(file[pos + 1..pos + 9].try_into().unwrap()) as usize;
        if file[pos] == 0x06 {
            chunks.push((pos + 9, pos + 9 + len));
        }
        pos += 9 + len;
    }
    chunks
}

/// `ftcctl` with `args` exits 2 naming `expect`, and `out` stays empty.
fn refused(args: &[&str], out: &Path, expect: &str) {
    let o = Command::new(bin("ftcctl")).args(args).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
    assert!(err.contains(expect), "{args:?}: `{expect}` not in: {err}");
    assert!(!out.exists(), "{args:?} wrote {}", out.display());
}

/// A small MCAP file in ftc's shape with one channel `topic` whose schema is `schema`, the `ftc`
/// metadata saying `joints`, and one message of `data`.
fn foreign(path: &Path, topic: &str, schema: &str, joints: &str, data: &[u8]) {
    let file = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut w = mcap::WriteOptions::new().create(file).unwrap();
    let sid = w.add_schema(schema, "ftc.repr_c.layout", b"{}").unwrap();
    let cid = w.add_channel(sid, topic, "ftc.repr_c", &Default::default()).unwrap();
    let meta = [("joints".to_owned(), joints.to_owned()), ("rate_hz".to_owned(), "500.0".to_owned())];
    w.write_metadata(&mcap::records::Metadata { name: "ftc".into(), metadata: meta.into_iter().collect() })
        .unwrap();
    let header = mcap::records::MessageHeader { channel_id: cid, sequence: 0, log_time: 0, publish_time: 0 };
    w.write_to_known_channel(&header, data).unwrap();
    w.finish().unwrap();
}

#[test]
fn truncated_corrupt_and_foreign_recordings_exit_2_and_write_nothing() {
    let dir = scratch("mcap-bad");
    let good = std::fs::read(run("sim").join("run.mcap")).unwrap();
    let out = dir.join("out");
    let o = out.to_str().unwrap();
    let file = |name: &str, bytes: &[u8]| {
        let p = dir.join(name);
        std::fs::write(&p, bytes).unwrap();
        p.to_str().unwrap().to_owned()
    };
    // Cut before its first chunk of frames: nothing to read. Cut halfway: what it holds is read
    // (a recorder killed mid-run), and said to be truncated.
    let header_only = file("header-only.mcap", &good[..200]);
    refused(&["replay", &header_only, "--out", o], &out, "not a readable MCAP file");
    refused(&["mcap-info", &header_only], &out, "not a readable MCAP file");
    let half = file("half.mcap", &good[..good.len() / 2]);
    let info = run_ok(Command::new(bin("ftcctl")).args(["mcap-info", &half]));
    assert!(info.contains("truncated"), "{info}");
    let replayed = scratch("mcap-bad-half-replay");
    let r = replay(Path::new(&half), &replayed, &[]);
    let compared = r["difference"]["cycles_compared"].as_u64().unwrap();
    assert!(compared > 100 && compared < CYCLES as u64, "{compared}");
    assert_eq!(r["difference"]["differing_cycles"], 0);
    // Bytes flipped anywhere in the data — the chunks, at each eighth of the file: a clear error
    // every time, never a crash (the MCAP library trusts a chunk's inner lengths before its CRC;
    // ftc checks the CRC first). A message index between chunks is never read, so a flip there
    // changes nothing: the positions are moved into the chunk at or after them.
    let chunks = chunk_bodies(&good);
    for eighth in 1..8 {
        let mut flipped = good.clone();
        let want = flipped.len() * eighth / 8;
        let (start, end) = *chunks.iter().find(|(_, end)| *end > want + 64).expect("a chunk there");
        let at = want.max(start).min(end - 64);
        for b in &mut flipped[at..at + 64] {
            *b ^= 0x5a;
        }
        let corrupt = file(&format!("corrupt-{eighth}.mcap"), &flipped);
        refused(&["replay", &corrupt, "--out", o], &out, "corrupt");
    }
    refused(
        &["replay", &file("text.mcap", b"not an mcap file at all"), "--out", o],
        &out,
        "not a readable MCAP",
    );

    let encoder = [0u8; std::mem::size_of::<EncoderFrame>()];
    let old = dir.join("old-type.mcap");
    foreign(&old, "/encoder/raw", "ftc::EncoderFrame/v0", "3", &encoder);
    refused(&["replay", old.to_str().unwrap(), "--out", o], &out, "holds `ftc::EncoderFrame/v0");
    let six = dir.join("six-joints.mcap");
    foreign(&six, "/encoder/raw", "ftc::EncoderFrame/v1", "6", &encoder);
    refused(&["replay", six.to_str().unwrap(), "--out", o], &out, "recorded with 6 joints");
    let camera = dir.join("camera.mcap");
    foreign(&camera, "/camera", "sensor_msgs/Image", "3", b"pixels");
    refused(&["replay", camera.to_str().unwrap(), "--out", o], &out, "channel `/camera` is not one of ftc's");
    refused(&["mcap-info", camera.to_str().unwrap()], &out, "channel `/camera` is not one of ftc's");
    let sim = run("sim").join("run.mcap");
    refused(
        &["replay", sim.to_str().unwrap(), "--out", o, "--config", "/nonexistent/rig.toml"],
        &out,
        "/nonexistent/rig.toml",
    );
}

#[test]
fn mcaps_own_python_library_reads_the_recording() {
    let dir = run("sim");
    let script = ftc_tests::root().join("tests/python/read_mcap.py");
    let o = Command::new(ftc_tests::python()).arg(script).arg(dir.join("run.mcap")).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    // Each stream's two channels, the plant's extra start frame and the sim's tick 0 (+2); the
    // Foxglove topics: four a cycle, the URDF once and the paper's fault as one /log event.
    assert_eq!(v["message_count"], (CYCLES * 10 + 2 + CYCLES * 4 + 1 + 1) as u64);
    assert_eq!(v["compression"], serde_json::json!(["lz4"]));
    assert!(v["chunks"].as_u64().unwrap() > 1, "chunked as it goes");
    let ch = &v["channels"];
    assert_eq!(ch["/telemetry"]["message_encoding"], "json");
    assert_eq!(ch["/telemetry"]["schema_encoding"], "jsonschema");
    assert_eq!(ch["/telemetry"]["schema"], "ftc::TelemetryFrame/v4");
    assert_eq!(ch["/encoder/raw"]["message_encoding"], "ftc.repr_c");
    assert_eq!(ch["/encoder/raw"]["schema_encoding"], "ftc.repr_c.layout");
    assert_eq!(ch["/plant"]["messages"], CYCLES as u64 + 1);
    // Python's first telemetry message is the Rust reader's.
    let ours = &open(dir).json(Stream::Telemetry).unwrap()[0];
    assert_eq!(&v["first"]["/telemetry"]["data"], ours);
    assert_eq!(v["first"]["/telemetry"]["sequence"], 0);
    assert_eq!(v["metadata"]["ftc"]["joints"], "3");
    assert!(v["attachments"].as_array().unwrap().iter().any(|a| a == "config.toml"));
}

/// Starts `ftcctl up` with `args` in the background.
fn up_in_background(args: &[&str]) -> std::process::Child {
    Command::new(bin("ftcctl"))
        .arg("up")
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn finish(child: std::process::Child) -> String {
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success(), "up failed: {}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

#[test]
fn record_attached_to_a_lockstep_rig_keeps_every_cycle() {
    let _slot = busy_slot();
    let dir = scratch("mcap-record-lockstep");
    let cfg = config("paper-sim.toml");
    let rig = "mcap-rec-ls";
    let up = up_in_background(&[
        "--config",
        cfg.to_str().unwrap(),
        "--duration",
        "12",
        "--rig",
        rig,
        "--quiet",
        "--no-mcap",
        "--out",
        dir.join("run").to_str().unwrap(),
    ]);
    assert!(ftc_tests::wait_for_cycle(rig, 100).is_some(), "the rig runs");
    let file = dir.join("attached.mcap");
    let out = run_ok(
        Command::new(bin("ftcctl"))
            .args(["record", "--rig", rig, "--out", file.to_str().unwrap()])
            .args(["--config", cfg.to_str().unwrap()]),
    );
    assert!(out.contains("(the run ended)"), "{out}");
    assert!(out.contains("no gaps"), "{out}");
    finish(up);
    assert!(!dir.join("run").join("run.mcap").exists(), "--no-mcap leaves run.mcap out");
    let rec = Recording::open(&file).unwrap();
    let enc: Vec<EncoderFrame> = rec.frames().unwrap();
    assert!(enc.len() > 1000, "{} frames", enc.len());
    assert!(enc.windows(2).all(|w| w[1].k == w[0].k + 1), "every cycle from the first recorded on");
    assert_eq!(enc.last().unwrap().k, 5999, "to the run's last cycle");
    let tele: Vec<TelemetryFrame> = rec.frames().unwrap();
    assert_eq!(tele.first().unwrap().k, enc[0].k);
    assert_eq!(tele.len(), enc.len());
    let info = run_ok(Command::new(bin("ftcctl")).args(["mcap-info", file.to_str().unwrap()]));
    assert!(info.contains("attachments: config.toml"), "{info}");
}

#[test]
fn record_attached_to_a_realtime_rig_counts_what_it_could_not_keep() {
    let _slot = realtime_slot();
    let dir = scratch("mcap-record-rt");
    let cfg = realtime_config(&dir, &[]);
    let rig = "mcap-rec-rt";
    let up = up_in_background(&[
        "--config",
        cfg.to_str().unwrap(),
        "--mode",
        "realtime",
        "--duration",
        "6",
        "--rig",
        rig,
        "--quiet",
        "--out",
        dir.join("run").to_str().unwrap(),
    ]);
    assert!(ftc_tests::wait_for_cycle(rig, 50).is_some(), "the rig runs");
    let file = dir.join("attached.mcap");
    let out = run_ok(
        Command::new(bin("ftcctl"))
            .args(["record", "--rig", rig, "--out", file.to_str().unwrap()])
            .args(["--duration", "2"]),
    );
    assert!(out.contains("(--duration reached)"), "{out}");
    assert!(out.contains("no gaps") || out.contains("cycles missing"), "it says what it kept: {out}");
    assert!(out.contains("no config attached"), "{out}");
    let up_out = finish(up);
    let rec = Recording::open(&file).unwrap();
    let meta = rec.metadata().unwrap();
    assert_eq!(meta["mode"], "realtime");
    let start: u64 = meta["start_wall_ns"].parse().unwrap();
    let now = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_nanos() as u64;
    assert!(start > now - 60_000_000_000 && start < now, "log times are wall-clock: {start}");
    let enc: Vec<EncoderFrame> = rec.frames().unwrap();
    assert!(enc.len() > 500, "about 2 s at 500 Hz: {}", enc.len());
    // The rig's own recording: every cycle it ran, wall-clock stamped.
    let own = Recording::open(&dir.join("run").join("run.mcap")).unwrap();
    assert_eq!(own.metadata().unwrap()["mode"], "realtime");
    let enc: Vec<EncoderFrame> = own.frames().unwrap();
    assert!(enc.windows(2).all(|w| w[1].k > w[0].k), "in cycle order");
    assert_eq!(enc.last().unwrap().k, 2999, "{up_out}");
    let plant: Vec<PlantFrame> = own.frames().unwrap();
    assert_eq!(plant.first().unwrap().k, 0, "the state at rest before the clock is cycle 0");
}

/// Kills `ftcctl up` (SIGKILL) once its rig reached `at`, right after asking its cycle: the
/// run.mcap.part it leaves is read by MCAP's Python library up to a cycle within a second of it,
/// `mcap-info` says truncated, and `replay` replays it. Returns the part, the asked cycle and
/// the last cycle Python read.
fn kill_up_mid_run(name: &str, mode_args: &[&str], cfg: &Path, at: u64) -> (PathBuf, u64, u64) {
    let dir = scratch(&format!("mcap-killed-{name}"));
    let rig = format!("mcap-kill-{name}");
    let run = dir.join("run");
    let mut args = vec!["--config", cfg.to_str().unwrap(), "--duration", "30", "--rig", &rig, "--quiet"];
    args.extend(mode_args);
    args.extend(["--out", run.to_str().unwrap()]);
    let mut up = up_in_background(&args);
    assert!(ftc_tests::wait_for_cycle(&rig, at).is_some(), "the rig runs");
    let asked = ftc_tests::rig_status(&rig).expect("status")["cycle"].as_u64().unwrap();
    up.kill().unwrap();
    up.wait().unwrap();
    // Its children get SIGTERM from the kernel (PR_SET_PDEATHSIG) and stop the rig.
    let start = std::time::Instant::now();
    while ftc_tests::rig_status(&rig).is_some() {
        assert!(start.elapsed().as_secs() < 30, "the rig outlived its ftcctl");
    }
    let part = run.join("run.mcap.part");
    assert!(part.exists() && !run.join("run.mcap").exists(), "a killed up leaves the part");
    assert!(!run.join("run.mcap.spool").exists(), "and no spool");
    let script = ftc_tests::root().join("tests/python/read_truncated_mcap.py");
    let o = Command::new(ftc_tests::python()).arg(script).arg(&part).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_ne!(v["ended"], "footer", "{v}");
    assert!(v["chunks"].as_u64().unwrap() >= 2, "{v}");
    let last = v["last_cycle"]["/encoder"].as_u64().unwrap();
    let rate = 500;
    assert!(
        last.abs_diff(asked) <= rate,
        "{name}: the file ends at cycle {last}, the rig was at {asked}: {v}"
    );
    // The recorder takes each stream's waiting frames in turn, so their ends differ by a batch.
    for topic in
        ["/torque", "/drive", "/telemetry", "/plant"].iter().flat_map(|t| [t.to_string(), format!("{t}/raw")])
    {
        let k = v["last_cycle"][&topic].as_u64().unwrap_or_else(|| panic!("{name}: no {topic} message: {v}"));
        assert!(k.abs_diff(asked) <= rate, "{name}: {topic} ends at {k}, the rig was at {asked}");
    }
    let info = run_ok(Command::new(bin("ftcctl")).args(["mcap-info", part.to_str().unwrap()]));
    assert!(info.contains("truncated"), "{info}");
    let json = run_ok(Command::new(bin("ftcctl")).args(["mcap-info", "--json", part.to_str().unwrap()]));
    let i: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert_eq!(i["truncated"], true);
    assert!(i["last_cycle"].as_u64().unwrap().abs_diff(asked) <= rate, "{i}");
    assert!(info.contains("config.toml"), "the config is attached at the start: {info}");
    (part, asked, last)
}

#[test]
fn a_killed_lockstep_up_leaves_a_recording_that_replays_its_trace_up_to_the_kill() {
    let _slot = busy_slot();
    let cfg = config("paper-sim.toml");
    let (part, _, last) = kill_up_mid_run("lockstep", &[], &cfg, 3000);
    let out = scratch("mcap-killed-lockstep-replay");
    let r = replay(&part, &out, &[]);
    let d = &r["difference"];
    assert_eq!(d["differing_cycles"], 0, "{d}");
    let compared = d["cycles_compared"].as_u64().unwrap();
    assert!(compared + 500 >= last, "{compared} cycles compared, the file holds {last}");
    // The run is deterministic: the replay's trace is the uninterrupted run's, row for row.
    let whole = scratch("mcap-killed-lockstep-whole");
    run_ok(
        Command::new(bin("ftcctl"))
            .args(["sim", "--config", cfg.to_str().unwrap(), "--duration", "30"])
            .args(["--quiet", "--no-mcap", "--out", whole.to_str().unwrap()]),
    );
    let ours = std::fs::read_to_string(out.join("trace.csv")).unwrap();
    let full = std::fs::read_to_string(whole.join("trace.csv")).unwrap();
    let rows = ours.lines().count();
    assert!(rows as u64 + 500 >= last, "{rows} rows");
    let differing = ours.lines().zip(full.lines()).position(|(a, b)| a != b);
    assert_eq!(differing, None, "the replay's trace differs from the whole run's at that line");
}

#[test]
fn a_killed_realtime_up_leaves_a_recording_readable_up_to_the_kill() {
    let _slot = realtime_slot();
    let dir = scratch("mcap-killed-rt-cfg");
    let cfg = realtime_config(&dir, &[]);
    let (part, asked, _) = kill_up_mid_run("realtime", &["--mode", "realtime"], &cfg, 1500);
    let out = scratch("mcap-killed-realtime-replay");
    let r = replay(&part, &out, &[]);
    let compared = r["difference"]["cycles_compared"].as_u64().unwrap();
    assert!(compared + 500 >= asked, "{compared} cycles compared; the rig was at {asked}");
}
