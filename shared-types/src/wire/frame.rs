//! Encoding and decoding of the envelope; see the [module docs](super) for the layout.

use alloc::vec::Vec;

use hmac::{Hmac, KeyInit, Mac};
use sha2::Sha256;

use super::{AuthKey, FrameError, ReplayGuard, SenderId, SequenceCounter, ValidationError};

type HmacSha256 = Hmac<Sha256>;

/// The two magic bytes that start every frame.
pub const MAGIC: [u8; 2] = *b"DT";
/// The protocol version this build speaks.
pub const PROTOCOL_VERSION: u8 = 1;
/// Header length: magic, version, kind, sender, sequence, body length.
pub const HEADER_LEN: usize = 18;
/// Authentication tag length (HMAC-SHA256).
pub const TAG_LEN: usize = 32;
/// Largest frame accepted or produced (64 KiB).
pub const MAX_FRAME_LEN: usize = 64 * 1024;
/// Largest body that fits in a frame.
pub const MAX_BODY_LEN: usize = MAX_FRAME_LEN - HEADER_LEN - TAG_LEN;

/// A message family: one direction's set of message kinds.
///
/// Implemented by [`PlannerMessage`](crate::planner_to_robot::PlannerMessage) and
/// [`RobotMessage`](crate::robot_to_planner::RobotMessage).
pub trait Message: Sized {
    /// Whether `kind` belongs to this direction (its high bit).
    fn is_own_direction(kind: u8) -> bool;
    /// The kind byte of this message.
    fn kind(&self) -> u8;
    /// Validates and postcard-encodes the message's body.
    fn encode_body(&self) -> Result<Vec<u8>, FrameError>;
    /// Decodes (exactly) and validates a body of `kind`.
    fn decode_body(kind: u8, body: &[u8]) -> Result<Self, FrameError>;

    /// Encodes `self` into a complete authenticated frame, taking the next sequence number.
    fn encode(&self, seq: &mut SequenceCounter, key: &AuthKey) -> Result<Vec<u8>, FrameError> {
        let body = self.encode_body()?;
        encode_frame(self.kind(), seq.sender(), seq.take(), &body, key)
    }

    /// Authenticates, replay-checks, decodes and validates one complete frame.
    fn decode(bytes: &[u8], key: &AuthKey, guard: &mut ReplayGuard) -> Result<Received<Self>, FrameError> {
        let opened = Self::open(bytes, key)?;
        guard.check_and_record(opened.sender, opened.seq)?;
        Ok(Received { sender: opened.sender, seq: opened.seq, message: opened.message? })
    }

    /// Authenticates one complete frame and decodes its body, without the replay check: for a
    /// receiver that checks, persists and records the sequence number itself (in that order,
    /// before it acts on the message). Refuses a bad frame, a bad tag, a kind of the other
    /// direction and an unknown kind; a body that does not decode or validate comes back in
    /// [`Opened::message`], since its sequence number still counts as used.
    fn open(bytes: &[u8], key: &AuthKey) -> Result<Opened<Self>, FrameError> {
        let raw = decode_frame(bytes, key)?;
        if !Self::is_own_direction(raw.kind) {
            return Err(FrameError::WrongDirection { kind: raw.kind });
        }
        let message = Self::decode_body(raw.kind, raw.body);
        if let Err(FrameError::UnknownKind { kind }) = message {
            return Err(FrameError::UnknownKind { kind });
        }
        Ok(Opened { sender: raw.sender, seq: raw.seq, message })
    }
}

/// An authenticated frame whose sequence number has not been checked yet; see [`Message::open`].
#[derive(Debug, Clone, PartialEq)]
pub struct Opened<M> {
    /// Who sent it.
    pub sender: SenderId,
    /// Its sequence number.
    pub seq: u64,
    /// The decoded message, or why its body was refused.
    pub message: Result<M, FrameError>,
}

/// A decoded, authenticated message with the envelope fields it came with.
#[derive(Debug, Clone, PartialEq)]
pub struct Received<M> {
    /// Who sent it.
    pub sender: SenderId,
    /// Its sequence number.
    pub seq: u64,
    /// The message.
    pub message: M,
}

/// An authenticated frame whose body is not decoded yet.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RawFrame<'a> {
    /// The kind byte.
    pub kind: u8,
    /// The sender.
    pub sender: SenderId,
    /// The sequence number.
    pub seq: u64,
    /// The body bytes.
    pub body: &'a [u8],
}

/// Builds a frame around `body`.
pub fn encode_frame(
    kind: u8,
    sender: SenderId,
    seq: u64,
    body: &[u8],
    key: &AuthKey,
) -> Result<Vec<u8>, FrameError> {
    let total = HEADER_LEN + body.len() + TAG_LEN;
    if body.len() > MAX_BODY_LEN {
        return Err(FrameError::Oversize { len: total, max: MAX_FRAME_LEN });
    }
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(&MAGIC);
    out.push(PROTOCOL_VERSION);
    out.push(kind);
    out.extend_from_slice(&sender.0.to_le_bytes());
    out.extend_from_slice(&seq.to_le_bytes());
    // MAX_BODY_LEN < u16::MAX, checked above.
    out.extend_from_slice(&(body.len() as u16).to_le_bytes());
    out.extend_from_slice(body);
    let tag = mac(key, &out);
    out.extend_from_slice(&tag);
    Ok(out)
}

/// The total frame length a header announces, for stream transports that read the header
/// first. Checks magic, version and the size cap.
pub fn frame_len_from_header(header: &[u8; HEADER_LEN]) -> Result<usize, FrameError> {
    check_header(header)?;
    let body_len = u16::from_le_bytes([header[16], header[17]]) as usize;
    let total = HEADER_LEN + body_len + TAG_LEN;
    if total > MAX_FRAME_LEN {
        return Err(FrameError::Oversize { len: total, max: MAX_FRAME_LEN });
    }
    Ok(total)
}

/// Checks a whole frame's structure and tag, and returns its parts.
///
/// Does not check the sequence number: that is [`ReplayGuard`]'s job, once the tag is known good.
pub fn decode_frame<'a>(bytes: &'a [u8], key: &AuthKey) -> Result<RawFrame<'a>, FrameError> {
    if bytes.len() > MAX_FRAME_LEN {
        return Err(FrameError::Oversize { len: bytes.len(), max: MAX_FRAME_LEN });
    }
    let min = HEADER_LEN + TAG_LEN;
    let Some(header) = bytes.first_chunk::<HEADER_LEN>() else {
        return Err(FrameError::TooShort { min, actual: bytes.len() });
    };
    if bytes.len() < min {
        return Err(FrameError::TooShort { min, actual: bytes.len() });
    }
    let expected = frame_len_from_header(header)?;
    if bytes.len() < expected {
        return Err(FrameError::Truncated { expected, actual: bytes.len() });
    }
    if bytes.len() > expected {
        return Err(FrameError::TrailingBytes { expected, extra: bytes.len() - expected });
    }
    let (signed, tag) = bytes.split_at(expected - TAG_LEN);
    verify(key, signed, tag)?;
    let mut sender = [0u8; 4];
    sender.copy_from_slice(&header[4..8]);
    let mut seq = [0u8; 8];
    seq.copy_from_slice(&header[8..16]);
    Ok(RawFrame {
        kind: header[3],
        sender: SenderId(u32::from_le_bytes(sender)),
        seq: u64::from_le_bytes(seq),
        body: &signed[HEADER_LEN..],
    })
}

fn check_header(header: &[u8; HEADER_LEN]) -> Result<(), FrameError> {
    let found = [header[0], header[1]];
    if found != MAGIC {
        return Err(FrameError::BadMagic { expected: MAGIC, found });
    }
    if header[2] != PROTOCOL_VERSION {
        return Err(FrameError::UnsupportedVersion { ours: PROTOCOL_VERSION, theirs: header[2] });
    }
    Ok(())
}

fn new_mac(key: &AuthKey) -> HmacSha256 {
    // RFC 2104 zero-pads a key shorter than the hash's 64-byte block; AuthKey stores its bytes
    // that way (and refuses keys over 64 bytes), so the infallible block-size constructor gives
    // exactly HMAC(key, ·).
    <HmacSha256 as KeyInit>::new(&(*key.zero_padded_block()).into())
}

fn mac(key: &AuthKey, data: &[u8]) -> [u8; TAG_LEN] {
    let mut m = new_mac(key);
    m.update(data);
    let out = m.finalize().into_bytes();
    let mut tag = [0u8; TAG_LEN];
    tag.copy_from_slice(&out);
    tag
}

fn verify(key: &AuthKey, data: &[u8], tag: &[u8]) -> Result<(), FrameError> {
    let mut m = new_mac(key);
    m.update(data);
    m.verify_slice(tag).map_err(|_| FrameError::BadTag)
}

/// Decodes a postcard body of `kind` exactly: trailing bytes in the body are an error.
pub(crate) fn decode_exact<'a, T: serde::Deserialize<'a>>(kind: u8, body: &'a [u8]) -> Result<T, FrameError> {
    match postcard::take_from_bytes::<T>(body) {
        Ok((value, [])) => Ok(value),
        Ok((_, rest)) => Err(FrameError::BodyTrailingBytes { kind, extra: rest.len() }),
        Err(e) => Err(FrameError::MalformedBody { kind, detail: postcard_detail(&e) }),
    }
}

/// Encodes a body with postcard.
pub(crate) fn encode_body<T: serde::Serialize>(kind: u8, value: &T) -> Result<Vec<u8>, FrameError> {
    let body = postcard::to_allocvec(value)
        .map_err(|e| FrameError::MalformedBody { kind, detail: postcard_detail(&e) })?;
    if body.len() > MAX_BODY_LEN {
        return Err(FrameError::Oversize { len: HEADER_LEN + body.len() + TAG_LEN, max: MAX_FRAME_LEN });
    }
    Ok(body)
}

fn postcard_detail(e: &postcard::Error) -> &'static str {
    use postcard::Error as E;
    match e {
        E::DeserializeUnexpectedEnd => "unexpected end of body",
        E::DeserializeBadVarint => "bad varint",
        E::DeserializeBadBool => "bad bool",
        E::DeserializeBadChar => "bad char",
        E::DeserializeBadUtf8 => "bad utf-8",
        E::DeserializeBadOption => "bad option tag",
        E::DeserializeBadEnum => "bad enum discriminant",
        E::DeserializeBadEncoding => "bad encoding",
        E::DeserializeBadCrc => "bad crc",
        E::SerdeDeCustom => "value refused by its type",
        E::SerializeBufferFull => "buffer full",
        _ => "postcard error",
    }
}

/// Turns a validation failure of an otherwise well-formed body into a frame error.
pub(crate) fn invalid(e: ValidationError) -> FrameError {
    FrameError::Invalid(e)
}
