//! The UDP cycle path's seal per datagram (`cycle_key`), side by side with what it replaced: an
//! encoder frame with its hand-overs sealed (HMAC-SHA256 over header and body) and opened (the tag
//! checked), against the bare copy into the datagram the bare-token build did. Each cycle pays
//! one seal and one open per frame, two frames a cycle.
#![allow(clippy::expect_used)]

// The gateway is a binary; its one module the bench needs is read in whole.
#[allow(dead_code, unused_imports)]
#[path = "../src/cycle_key.rs"]
mod cycle_key;

use bytemuck::Zeroable;
use criterion::{criterion_group, criterion_main, Criterion};
use cycle_key::{CycleKey, Kind, Seal, MAX_DATAGRAM};
use ftc_shared::ipc::frames::EncoderFrame;
use ftc_shared::monitor::link::Handovers;
use std::hint::black_box;

fn seal(c: &mut Criterion) {
    let frame = EncoderFrame { k: 7, ..EncoderFrame::zeroed() };
    let h = Handovers { a_latch_ns: 11, ..Handovers::default() };
    let parts: [&[u8]; 2] = [bytemuck::bytes_of(&frame), bytemuck::bytes_of(&h)];
    let session = Seal::run(&CycleKey::random()).derive(3, 5);
    let mut buf = [0u8; MAX_DATAGRAM];
    let mut counter = 0u64;
    let mut g = c.benchmark_group("cycle datagram (encoder frame and hand-overs)");
    g.bench_function("bare copy, the token build", |b| {
        b.iter(|| {
            buf[..8].copy_from_slice(&black_box(0xfeed_u64).to_le_bytes());
            let mut end = 16;
            for part in black_box(&parts) {
                buf[end..end + part.len()].copy_from_slice(part);
                end += part.len();
            }
            black_box(end)
        })
    });
    g.bench_function("seal", |b| {
        b.iter(|| {
            counter += 1;
            black_box(session.seal(&mut buf, Kind::Encoder, counter, black_box(&parts)))
        })
    });
    let n = session.seal(&mut buf, Kind::Encoder, 1, &parts);
    g.bench_function("open (the tag checked)", |b| b.iter(|| black_box(session.opens(black_box(&buf[..n])))));
    g.finish();
    println!("datagram: {n} bytes");
}

criterion_group!(benches, seal);
criterion_main!(benches);
