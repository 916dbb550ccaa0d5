//! The UDP cycle path's keys and seals (`cycle_udp`): every datagram carries an HMAC-SHA256 tag
//! (`ring`) over its header and body, so a host that does not have the key can neither forge a
//! frame nor have one taken, and a counter, so a frame recorded on the wire is not taken twice.
//!
//! The rig's gateway draws the run's key and tells it to the other host in its info over zenoh
//! (TLS where zenoh is configured for it: the datagrams are as safe as that session). The run's
//! key seals only the handshake: the other host's hello with its nonce, and the rig host's welcome
//! with one of its own, fresh for each new hello. Frames are sealed with the session's key, derived
//! from the run's key and both nonces, so a replayed hello of an earlier session never opens a
//! session anyone can send in. The datagrams are authenticated, not encrypted.

use ring::hmac;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// What a datagram carries; its byte on the wire.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum Kind {
    /// The other host's hello: its nonce under the run's key; a keep-alive under the session's.
    Hello = 0,
    Encoder = 1,
    Torque = 2,
    /// The rig host's answer to a hello: both nonces, under the run's key.
    Welcome = 3,
}

/// Every kind, in the order of its byte.
pub const KINDS: [Kind; 4] = [Kind::Hello, Kind::Encoder, Kind::Torque, Kind::Welcome];

impl Kind {
    pub fn index(self) -> usize {
        self as usize
    }
}

/// The kind's byte, zeros, the session (0: the handshake, under the run's key), the counter.
pub const HEADER: usize = 24;
/// The HMAC-SHA256 tag after the body.
pub const TAG: usize = 32;
/// The largest datagram: the header, the largest cycle-path frame with its hand-overs, the tag.
pub const MAX_DATAGRAM: usize = 512;
const SESSION_LABEL: &[u8] = b"ftc cycle over UDP, session key v1";

/// Why a datagram is refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum Refused {
    #[error("{0} bytes is shorter than a sealed cycle datagram")]
    Short(usize),
    #[error("kind {0} is no cycle datagram's")]
    Kind(u8),
    #[error("its seal is not this run's: a host without the key, or a changed datagram")]
    Seal,
    #[error("session {0:#x} is none this gateway has opened")]
    Session(u64),
    #[error("counter {counter} is not past the last taken ({last}): a replayed or reordered datagram")]
    Stale { counter: u64, last: u64 },
    #[error("a {0:?} this end does not take")]
    Handshake(Kind),
    #[error("a {0:?} goes the other way: one of this end's own, sent back")]
    Direction(Kind),
}

/// The run's key: 32 random bytes, drawn by the rig's gateway; hexadecimal in the gateway's info.
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct CycleKey([u8; 32]);

impl std::fmt::Debug for CycleKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("CycleKey(…)") // never in a log
    }
}

impl CycleKey {
    /// A fresh key from the operating system's randomness.
    pub fn random() -> Self {
        CycleKey(rand::random())
    }

    #[cfg(test)]
    pub fn from_bytes(bytes: [u8; 32]) -> Self {
        CycleKey(bytes)
    }

    fn hex(&self) -> String {
        self.0.iter().map(|b| format!("{b:02x}")).collect()
    }

    fn from_hex(text: &str) -> Option<Self> {
        let mut key = [0u8; 32];
        if text.len() != 64 || !text.is_ascii() {
            return None;
        }
        for (byte, pair) in key.iter_mut().zip(text.as_bytes().chunks(2)) {
            *byte = u8::from_str_radix(std::str::from_utf8(pair).ok()?, 16).ok()?;
        }
        Some(CycleKey(key))
    }
}

impl Serialize for CycleKey {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&self.hex())
    }
}

impl<'de> Deserialize<'de> for CycleKey {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let text = String::deserialize(d)?;
        CycleKey::from_hex(&text).ok_or_else(|| serde::de::Error::custom("a cycle key is 64 hex digits"))
    }
}

/// A key that seals and opens datagrams: the run's (session 0) or a session's.
#[derive(Clone)]
pub struct Seal {
    /// The session's number (the rig host's nonce), 0 for the run's key.
    pub session: u64,
    /// The other host's nonce the session was opened for (0 for the run's key).
    pub hello: u64,
    key: hmac::Key,
}

impl std::fmt::Debug for Seal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Seal").field("session", &self.session).finish_non_exhaustive()
    }
}

impl Seal {
    /// The run's key, for the handshake.
    pub fn run(key: &CycleKey) -> Self {
        Seal { session: 0, hello: 0, key: hmac::Key::new(hmac::HMAC_SHA256, &key.0) }
    }

    /// The run's seal (`self`) → session `session` (the rig host's nonce, not 0) for the other
    /// host's nonce `hello`.
    pub fn derive(&self, session: u64, hello: u64) -> Self {
        let mut derive = hmac::Context::with_key(&self.key);
        derive.update(SESSION_LABEL);
        derive.update(&session.to_le_bytes());
        derive.update(&hello.to_le_bytes());
        let tag = derive.sign();
        Seal { session, hello, key: hmac::Key::new(hmac::HMAC_SHA256, tag.as_ref()) }
    }

    /// `parts` as one datagram of `kind`, number `counter`, in `buf`; its length.
    pub fn seal(&self, buf: &mut [u8; MAX_DATAGRAM], kind: Kind, counter: u64, parts: &[&[u8]]) -> usize {
        buf[..HEADER].fill(0);
        buf[0] = kind as u8;
        buf[8..16].copy_from_slice(&self.session.to_le_bytes());
        buf[16..HEADER].copy_from_slice(&counter.to_le_bytes());
        let mut end = HEADER;
        for part in parts {
            buf[end..end + part.len()].copy_from_slice(part);
            end += part.len();
        }
        let tag = hmac::sign(&self.key, &buf[..end]);
        buf[end..end + TAG].copy_from_slice(tag.as_ref());
        end + TAG
    }

    /// Whether `bytes` (a whole datagram) carries this key's tag.
    pub fn opens(&self, bytes: &[u8]) -> Result<(), Refused> {
        let body_end = bytes.len().checked_sub(TAG).ok_or(Refused::Short(bytes.len()))?;
        hmac::verify(&self.key, &bytes[..body_end], &bytes[body_end..]).map_err(|_| Refused::Seal)
    }
}

/// A datagram's header, before its seal is checked.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Header {
    pub kind: Kind,
    pub session: u64,
    pub counter: u64,
}

/// `bytes`' header, and where its body lies in it.
pub fn header(bytes: &[u8]) -> Result<(Header, std::ops::Range<usize>), Refused> {
    if bytes.len() < HEADER + TAG {
        return Err(Refused::Short(bytes.len()));
    }
    let kind = *KINDS.get(bytes[0] as usize).ok_or(Refused::Kind(bytes[0]))?;
    let word = |at: usize| u64::from_le_bytes(bytes[at..at + 8].try_into().unwrap_or_default());
    Ok((Header { kind, session: word(8), counter: word(16) }, HEADER..bytes.len() - TAG))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn a_datagram_opens_only_with_its_own_key_and_unchanged() {
        let key = CycleKey::from_bytes([7; 32]);
        let session = Seal::run(&key).derive(0xa, 0xb);
        let mut buf = [0; MAX_DATAGRAM];
        let n = session.seal(&mut buf, Kind::Torque, 3, &[b"frame", b"hops"]);
        assert_eq!(n, HEADER + 9 + TAG);
        let (h, body) = header(&buf[..n]).unwrap();
        assert_eq!(h, Header { kind: Kind::Torque, session: 0xa, counter: 3 });
        assert_eq!(&buf[body], b"framehops");
        assert_eq!(session.opens(&buf[..n]), Ok(()));
        assert_eq!(Seal::run(&key).derive(0xa, 0xc).opens(&buf[..n]), Err(Refused::Seal), "another hello");
        assert_eq!(Seal::run(&key).opens(&buf[..n]), Err(Refused::Seal), "the run's key");
        let stranger = Seal::run(&CycleKey::from_bytes([8; 32])).derive(0xa, 0xb);
        assert_eq!(stranger.opens(&buf[..n]), Err(Refused::Seal), "another run's key");
        buf[HEADER] ^= 1;
        assert_eq!(session.opens(&buf[..n]), Err(Refused::Seal), "a changed byte");
        buf[0] = 9;
        assert_eq!(header(&buf[..n]), Err(Refused::Kind(9)));
        assert_eq!(header(&buf[..HEADER + TAG - 1]), Err(Refused::Short(HEADER + TAG - 1)));
    }

    #[test]
    fn the_key_goes_as_hex_both_ways_and_never_into_a_log() {
        let key = CycleKey::random();
        let text = serde_json::to_string(&key).unwrap();
        assert_eq!(text.len(), 66);
        assert_eq!(serde_json::from_str::<CycleKey>(&text).unwrap(), key);
        assert!(serde_json::from_str::<CycleKey>("\"00ff\"").is_err());
        assert!(serde_json::from_str::<CycleKey>(&format!("\"{}\"", "zz".repeat(32))).is_err());
        assert_eq!(format!("{key:?}"), "CycleKey(…)");
    }
}
