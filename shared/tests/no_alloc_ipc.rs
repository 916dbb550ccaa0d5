//! Allocations on the IPC hops of the cycle path, through real iceoryx2 shared memory, counted by
//! a global allocator once the ports are up.
//!
//! Receiving (`try_recv`, the deadline wait `recv_until`) and notifying allocate nothing. Sending
//! allocates exactly one small block per frame *inside iceoryx2 0.10*: every loaned sample gets a
//! new `Arc` for its shared state (`ChunkMutSharedState::new`), whatever publisher API is used
//! (`send_copy`, `loan_uninit`). This test pins that number, so any allocation of ours on these
//! hops fails it; removing the library's own is an open issue.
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
fn receiving_allocates_nothing_and_sending_only_what_iceoryx2_itself_does() {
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
                    inp.recv_until(monotonic_ns() + 1_000_000, Duration::from_micros(10)).unwrap()
                }
            });
            on_receive += n;
            received += u64::from(got.is_some());
        }
        // A wait that ends at its deadline with nothing there.
        let (none, n) =
            count(|| inp.recv_until(monotonic_ns() + 200_000, Duration::from_micros(10)).unwrap());
        on_receive += n;
        assert_eq!(received, 2000);
        assert!(none.is_none());
        assert_eq!(on_receive, 0, "{mode:?}: receiving allocated");
        assert_eq!(on_send, 2000, "{mode:?}: exactly iceoryx2's one allocation per sent frame");
    }
}
