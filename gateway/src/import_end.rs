//! The iceoryx2 end of an import: what the link carries of a stream, published on this host with
//! the rig's QoS; on the cycle path with its hand-overs stamped, and on the controller's host the
//! torque's way back (`answer`).

use crate::answer::Answerer;
use crate::carry::Carry;
use crate::error::CarryError;
use crate::hops::{self, Frame, HandoverRing};
use crate::status::{add, worth_logging, Counts};
use ftc_shared::ipc::frames::LinkFrame;
use ftc_shared::ipc::stream::{Outlet, RigNode, Stream};
use ftc_shared::ipc::IpcError;
use ftc_shared::platform::clock::monotonic_ns;
use iceoryx2::prelude::ZeroCopySend;
use std::fmt::Debug;
use std::sync::Arc;

/// The iceoryx2 end of an import: its node and its publishers. It is used by one thread at a
/// time: under the import's mutex from zenoh's callback threads, or by the one thread of a UDP
/// import (`datagrams`) that made it.
pub struct ImportEnd<T: Debug + Copy + ZeroCopySend + 'static> {
    outlet: Outlet<T>,
    /// The rig's host, torque: each cycle's hand-overs.
    link: Option<Outlet<LinkFrame>>,
    /// The controller's host in real time, encoder: the torque's way back.
    answerer: Option<Answerer>,
    _node: RigNode,
    pub stream: Stream,
    cycle_path: bool,
    ring: Option<Arc<HandoverRing>>,
    /// Hand-overs that could not be published.
    unlinked: u64,
}

impl<T: Frame> ImportEnd<T> {
    /// The publishers of `stream` (and of the cycle's hand-overs, and the torque's way back).
    pub fn new(carry: &Carry, stream: Stream) -> Result<Self, CarryError> {
        let node = RigNode::new(&carry.rig, &format!("gateway-in-{}", stream.as_str()), carry.mode)?;
        let outlet = node
            .outlet::<T>(stream)
            .map_err(|source| CarryError::ProducedHere { stream: stream.as_str(), source })?;
        let link = if carry.cycle_path && stream == Stream::Torque {
            Some(
                node.outlet::<LinkFrame>(Stream::Link)
                    .map_err(|source| CarryError::ProducedHere { stream: Stream::Link.as_str(), source })?,
            )
        } else {
            None
        };
        let answerer = match (&carry.ring, carry.answer) {
            (Some(ring), true) => Some(Answerer::new(
                &node,
                &carry.session,
                &carry.rig,
                (Arc::clone(ring), carry.udp.as_ref()),
                Arc::clone(&carry.counts),
            )?),
            _ => None,
        };
        Ok(ImportEnd {
            outlet,
            link,
            answerer,
            _node: node,
            stream,
            cycle_path: carry.cycle_path,
            ring: carry.ring.clone(),
            unlinked: 0,
        })
    }

    /// A frame of `len` bytes that is no frame of the stream: counted, and warned now and then.
    pub fn refuse(&self, key: &str, counts: &Counts, len: usize) {
        let n = add(&counts.malformed_frames);
        if worth_logging(n) {
            tracing::warn!(
                "{key}: refused a {len}-byte frame ({} bytes expected; {n} malformed frames so far)",
                hops::wire_size::<T>(self.cycle_path)
            );
        }
    }

    /// Publishes a frame from the link, taken at `taken`: its cycle, or `None` for bytes of the
    /// wrong size.
    pub fn publish(&mut self, bytes: &[u8], taken: u64) -> Option<Result<u64, IpcError>> {
        let (frame, mut h) = hops::from_wire::<T>(bytes, self.cycle_path)?;
        if !self.cycle_path {
            return Some(self.outlet.send(frame).map(|()| frame.k()));
        }
        hops::imported(self.stream, &mut h, taken, monotonic_ns());
        if let Some(ring) = &self.ring {
            ring.put(frame.k(), &h);
        }
        let clock = frame.on_the_clock().then_some(h.a_latch_ns);
        if let Some(Err(e)) = self.answerer.as_mut().map(|a| a.before(frame.k(), clock)) {
            return Some(Err(e));
        }
        let sent = self.outlet.send(frame);
        if let Some(Err(e)) = self.answerer.as_mut().filter(|_| sent.is_ok()).map(|a| a.after(frame.k(), &h))
        {
            return Some(Err(e));
        }
        if let Some(link) = self.link.as_ref().filter(|_| sent.is_ok()) {
            frame.stamp(&mut h);
            if let Err(e) = link.send(LinkFrame { k: frame.k(), handovers: h }) {
                self.unlinked += 1;
                let n = self.unlinked;
                if worth_logging(n) {
                    tracing::warn!("a remote cycle's hand-overs were not published ({n} so far): {e}");
                }
            }
        }
        Some(sent.map(|()| frame.k()))
    }
}

// SAFETY: iceoryx2's `ipc` ports are not `Send` because their handles share single-threaded
// reference counts with the node and service they came from. An `ImportEnd` owns its node and
// every handle made from it, and nothing outside refers to them. One thread at a time touches any
// of them: zenoh's callbacks take the mutex around it (the subscriber drops it with itself), and
// a UDP import keeps it in the thread that made it.
unsafe impl<T: Debug + Copy + ZeroCopySend + 'static> Send for ImportEnd<T> {}
