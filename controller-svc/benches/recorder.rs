//! The recorder's work per cycle, five frames (encoder, torque, drive, plant, telemetry), for each
//! way of writing them: lz4 as it goes (real time, `sim`), uncompressed without CRCs (a lockstep
//! `up`: [`Live::Plain`]), and the bare floor of copying the frames' bytes into a buffered file
//! (what the spool of the build before did, writing the JSON channels after the run); and the
//! JSON text alone (the five messages, no file).
#![allow(clippy::expect_used)]

use bytemuck::Zeroable;
use controller_svc::recording::codec::JsonWriter;
use controller_svc::recording::{Live, McapLog, RunInfo};
use criterion::{criterion_group, criterion_main, Criterion};
use ftc_shared::ipc::frames::{DriveFrame, EncoderFrame, PlantFrame, TelemetryFrame, TorqueFrame};
use std::io::Write;
use std::time::{Duration, Instant};

/// One cycle's frames with moving numbers (the JSON text's length varies as in a run).
struct Cycle {
    e: EncoderFrame,
    t: TorqueFrame,
    d: DriveFrame,
    p: PlantFrame,
    m: TelemetryFrame,
}

impl Cycle {
    fn at(k: u64) -> Self {
        let x = (k as f64 * 0.002).sin();
        let mut c = Cycle {
            e: EncoderFrame::zeroed(),
            t: TorqueFrame::zeroed(),
            d: DriveFrame::zeroed(),
            p: PlantFrame::zeroed(),
            m: TelemetryFrame::zeroed(),
        };
        (c.e.k, c.t.k, c.d.k, c.p.k, c.m.k) = (k, k, k, k, k);
        c.e.counts = [k as i32, -(k as i32), 7];
        c.t.tau_nm = [x * 31.7, -200.0 + x, 12.5 * x];
        c.d.applied_nm = c.t.tau_nm;
        (c.p.q, c.p.qd, c.p.phi_prev) = ([x, -x, 0.5 * x], [0.1 * x; 3], [3.3 * x; 3]);
        (c.m.q, c.m.e, c.m.phi_hat, c.m.tau_nm) = ([x; 3], [1e-4 * x; 3], [3.2 * x; 3], c.t.tau_nm);
        c
    }
}

fn record(log: &mut McapLog, c: &Cycle) {
    log.record(&c.e, 0).expect("encoder");
    log.record(&c.t, 0).expect("torque");
    log.record(&c.d, 0).expect("drive");
    log.record(&c.p, 0).expect("plant");
    log.record(&c.m, 0).expect("telemetry");
}

fn mcap(live: Live, iters: u64) -> Duration {
    let dir = std::env::temp_dir().join(format!("ftc-bench-recorder-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let info = RunInfo {
        rig: "bench".into(),
        mode: "lockstep".into(),
        law: "s-tsmc2".into(),
        rate_hz: 500.0,
        cycles: iters,
        start_wall_ns: 0,
        arm: Default::default(),
    };
    let mut log = McapLog::create_with(&dir.join("run.mcap"), &info, live).expect("create");
    let start = Instant::now();
    for k in 0..iters {
        record(&mut log, &Cycle::at(k));
    }
    let spent = start.elapsed();
    log.abandon();
    spent
}

fn spool(iters: u64) -> Duration {
    let path = std::env::temp_dir().join(format!("ftc-bench-spool-{}", std::process::id()));
    let mut w = std::io::BufWriter::new(std::fs::File::create(&path).expect("spool"));
    let start = Instant::now();
    for k in 0..iters {
        let c = Cycle::at(k);
        for bytes in [
            bytemuck::bytes_of(&c.e),
            bytemuck::bytes_of(&c.t),
            bytemuck::bytes_of(&c.d),
            bytemuck::bytes_of(&c.p),
            bytemuck::bytes_of(&c.m),
        ] {
            w.write_all(bytes).expect("write");
        }
    }
    w.flush().expect("flush");
    let spent = start.elapsed();
    let _ = std::fs::remove_file(path);
    spent
}

fn json_text(iters: u64) -> Duration {
    let mut w = JsonWriter::default();
    let mut bytes = 0;
    let start = Instant::now();
    for k in 0..iters {
        let c = Cycle::at(k);
        bytes += w.message(&c.e, 0.0).len() + w.message(&c.t, 0.0).len() + w.message(&c.d, 0.0).len();
        bytes += w.message(&c.p, 0.0).len() + w.message(&c.m, 0.0).len();
    }
    let spent = start.elapsed();
    std::hint::black_box(bytes);
    spent
}

fn benches(c: &mut Criterion) {
    let mut g = c.benchmark_group("recorder_cycle");
    g.sample_size(20).measurement_time(Duration::from_secs(3));
    g.bench_function("lz4_live_with_json", |b| b.iter_custom(|n| mcap(Live::Lz4, n)));
    g.bench_function("plain_with_json", |b| b.iter_custom(|n| mcap(Live::Plain, n)));
    g.bench_function("spool_floor", |b| b.iter_custom(spool));
    g.bench_function("json_text_only", |b| b.iter_custom(json_text));
    g.finish();
}

criterion_group!(recorder, benches);
criterion_main!(recorder);
