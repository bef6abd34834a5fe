//! The framed, authenticated envelope every host↔robot message travels in.
//!
//! ```text
//!  offset  size  field
//!  0       2     magic            "DT" (0x44 0x54)
//!  2       1     protocol version PROTOCOL_VERSION
//!  3       1     message kind     0x01..0x7F planner→robot, 0x81..0xFF robot→planner
//!  4       4     sender id        u32 little-endian
//!  8       8     sequence number  u64 little-endian, strictly increasing per sender
//!  16      2     body length n    u16 little-endian
//!  18      n     body             postcard encoding of the kind's message struct
//!  18+n    32    tag              HMAC-SHA256(pre-shared key, bytes 0 .. 18+n)
//! ```
//!
//! A frame is at most [`MAX_FRAME_LEN`] (64 KiB) long. The receiver refuses, in this order:
//! a frame shorter than a header and a tag, a wrong magic, a version it does not speak (the
//! error names both), an oversize or truncated frame or trailing bytes after the tag, a bad
//! tag (checked in constant time), a kind of the wrong direction or unknown, a sequence number
//! not above the last one accepted from that sender ([`ReplayGuard`]), and then a body that
//! does not decode exactly or fails validation.
//!
//! Sequence numbers: a sender starts its session at a number above any it used before — the
//! recommended start is the Unix time in microseconds ([`SequenceCounter::starting_now`]) —
//! so a planner that restarts is not mistaken for a replay and a recorded frame never becomes
//! valid again while the receiver remembers the sender.

pub(crate) mod error;
pub(crate) mod frame;
mod key;
mod replay;

pub use error::{FieldPath, FrameError, ValidationError};
pub use frame::{
    decode_frame, encode_frame, frame_len_from_header, Message, Opened, RawFrame, Received, HEADER_LEN,
    MAGIC, MAX_BODY_LEN, MAX_FRAME_LEN, PROTOCOL_VERSION, TAG_LEN,
};
pub use key::{AuthKey, KeyError};
pub use replay::{MAX_SEQUENCE, ReplayGuard, SenderId, SequenceCounter};
