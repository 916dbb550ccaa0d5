//! Allocations on the IPC hops of the cycle path, through real iceoryx2 shared memory, counted by
//! a global allocator once the ports are up.
//!
//! Receiving (`try_recv`, the deadline wait `recv_until`), sending and notifying allocate nothing.
//! Stock iceoryx2 0.10 allocates one `Rc` per sent sample (`ChunkMutSharedState::new`); the
//! workspace carries a patched `Publisher::send_copy` without it (patches/README.md), and this
//! test fails if that patch is lost or any allocation of ours comes onto these hops.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use ftc_shared::config::Mode;
use ftc_shared::ipc::frames::EncoderFrame;
use ftc_shared::ipc::stream::{RigNode, Stream};
use ftc_shared::platform::clock::monotonic_ns;
use ftc_shared::test_support::alloc_count::{count, CountingAllocator};
use std::time::Duration;

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

#[test]
fn sending_and_receiving_a_frame_allocate_nothing() {
    for mode in [Mode::Lockstep, Mode::Realtime] {
        let rig = format!("test-noalloc-{}-{:?}", std::process::id(), mode).to_lowercase();
        let node = RigNode::new(&rig, "test", mode).unwrap();
        let out = node.outlet::<EncoderFrame>(Stream::Encoder).unwrap();
        let inp = node.inlet::<EncoderFrame>(Stream::Encoder).unwrap();
        let mut frame =
            EncoderFrame { k: 0, t_latch_ns: 0, applied_nm: [1.0, 2.0, 3.0], counts: [4, 5, 6], status: 0 };
        // Warm up: the first deliveries map the segments.
        for k in 0..10 {
            frame.k = k;
            out.send(frame).unwrap();
            assert!(inp.recv_timeout(Duration::from_secs(1), Duration::ZERO).unwrap().is_some());
        }
        let (mut received, mut on_send, mut on_receive) = (0, 0, 0);
        for k in 10..2010 {
            frame.k = k;
            let ((), n) = count(|| out.send(frame).unwrap());
            on_send += n;
            let (got, n) = count(|| {
                if k % 2 == 0 {
                    inp.try_recv().unwrap()
                } else {
                    inp.recv_until(
                        monotonic_ns() + 1_000_000,
                        Duration::from_micros(50),
                        Duration::from_micros(10),
                    )
                    .unwrap()
                }
            });
            on_receive += n;
            received += u64::from(got.is_some());
        }
        // A wait that ends at its deadline with nothing there.
        let (none, n) = count(|| {
            inp.recv_until(monotonic_ns() + 200_000, Duration::from_micros(50), Duration::from_micros(10))
                .unwrap()
        });
        on_receive += n;
        assert_eq!(received, 2000);
        assert!(none.is_none());
        assert_eq!(on_receive, 0, "{mode:?}: receiving allocated");
        assert_eq!(on_send, 0, "{mode:?}: sending allocated (is patches/iceoryx2 in use?)");
    }
}
