//! What a gateway has carried and refused: atomics its threads count into, read as JSON by its
//! status queryable (`ftc/<rig>/gateway/<side>`) and summed in its log every ten seconds.

use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicU64, Ordering};

/// The torque's index in [`Counts::frames_out`] and [`Counts::frames_in`].
pub const TORQUE: usize = 1;

#[derive(Debug, Default)]
pub struct Counts {
    /// Frames sent to the link, by stream: encoder, torque, drive, plant, telemetry (to zenoh, or
    /// on a UDP cycle path as a datagram).
    pub frames_out: [AtomicU64; 5],
    /// Frames from the link (zenoh, or a UDP cycle path) published on this host, by stream.
    pub frames_in: [AtomicU64; 5],
    /// Frames from zenoh whose size is not the stream's frame: refused.
    pub malformed_frames: AtomicU64,
    /// Requests from zenoh that are no request of their channel (size, kind): refused.
    pub malformed_requests: AtomicU64,
    /// Requests that would change the rig, refused without `--allow-control`.
    pub refused_requests: AtomicU64,
    /// Requests carried to their channel and answered.
    pub answered_requests: AtomicU64,
    /// Requests carried whose channel did not answer (or was not served).
    pub unanswered_requests: AtomicU64,
    /// A UDP cycle path (`cycle_udp`): datagrams sent, frames taken from it, datagrams refused
    /// (no token, unknown kind, wrong size), sends that failed.
    pub cycle_udp_out: AtomicU64,
    pub cycle_udp_in: AtomicU64,
    pub cycle_udp_refused: AtomicU64,
    pub cycle_udp_failed: AtomicU64,
}

/// A snapshot of [`Counts`].
#[derive(Debug, Serialize, Deserialize, PartialEq, Eq, Clone, Copy)]
pub struct Snapshot {
    pub frames_out: [u64; 5],
    pub frames_in: [u64; 5],
    pub malformed_frames: u64,
    pub malformed_requests: u64,
    pub refused_requests: u64,
    pub answered_requests: u64,
    pub unanswered_requests: u64,
    #[serde(default)]
    pub cycle_udp_out: u64,
    #[serde(default)]
    pub cycle_udp_in: u64,
    #[serde(default)]
    pub cycle_udp_refused: u64,
    #[serde(default)]
    pub cycle_udp_failed: u64,
}

pub fn add(counter: &AtomicU64) -> u64 {
    counter.fetch_add(1, Ordering::Relaxed) + 1
}

impl Counts {
    pub fn snapshot(&self) -> Snapshot {
        let get = |c: &AtomicU64| c.load(Ordering::Relaxed);
        Snapshot {
            frames_out: std::array::from_fn(|i| get(&self.frames_out[i])),
            frames_in: std::array::from_fn(|i| get(&self.frames_in[i])),
            malformed_frames: get(&self.malformed_frames),
            malformed_requests: get(&self.malformed_requests),
            refused_requests: get(&self.refused_requests),
            answered_requests: get(&self.answered_requests),
            unanswered_requests: get(&self.unanswered_requests),
            cycle_udp_out: get(&self.cycle_udp_out),
            cycle_udp_in: get(&self.cycle_udp_in),
            cycle_udp_refused: get(&self.cycle_udp_refused),
            cycle_udp_failed: get(&self.cycle_udp_failed),
        }
    }
}

impl Snapshot {
    /// One log line: frames each way and every refusal.
    pub fn line(&self) -> String {
        let udp = self.cycle_udp_out + self.cycle_udp_in + self.cycle_udp_refused + self.cycle_udp_failed;
        let udp = if udp == 0 {
            String::new()
        } else {
            format!(
                "; the cycle over UDP: datagrams out {}, frames in {}, refused {}, failed {}",
                self.cycle_udp_out, self.cycle_udp_in, self.cycle_udp_refused, self.cycle_udp_failed
            )
        };
        format!(
            "frames out {}, in {}; requests answered {}, unanswered {}, refused {}; malformed requests {}, frames {}{udp}",
            self.frames_out.iter().sum::<u64>(),
            self.frames_in.iter().sum::<u64>(),
            self.answered_requests,
            self.unanswered_requests,
            self.refused_requests,
            self.malformed_requests,
            self.malformed_frames
        )
    }
}

/// A warning for the first few of a kind of refusal, then one in a thousand: a flood from the
/// network never floods the log, and every refusal is still counted.
pub fn worth_logging(n: u64) -> bool {
    n <= 10 || n % 1000 == 0
}
