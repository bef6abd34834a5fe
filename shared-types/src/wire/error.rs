//! Errors of the envelope and of message validation.

use crate::names::RobotNameError;

/// Why a frame was refused. Every variant maps to a [`RefusalReason`] the gateway can send back.
///
/// [`RefusalReason`]: crate::robot_to_planner::RefusalReason
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    /// Fewer bytes than a header and a tag.
    #[error("frame is {actual} bytes, shorter than the minimum {min}")]
    TooShort {
        /// Header + tag length.
        min: usize,
        /// Bytes received.
        actual: usize,
    },
    /// The first two bytes are not the magic `DT`.
    #[error("bad magic {found:02x?}, expected {expected:02x?}")]
    BadMagic {
        /// The expected magic.
        expected: [u8; 2],
        /// The bytes found.
        found: [u8; 2],
    },
    /// The sender speaks another protocol version.
    #[error("protocol version {theirs} is not supported; this side speaks version {ours}")]
    UnsupportedVersion {
        /// The version this side speaks.
        ours: u8,
        /// The version in the frame.
        theirs: u8,
    },
    /// The frame (or the body length it declares) exceeds the cap.
    #[error("frame of {len} bytes exceeds the {max}-byte cap")]
    Oversize {
        /// Declared or actual frame length.
        len: usize,
        /// The cap.
        max: usize,
    },
    /// Fewer bytes than the header declares.
    #[error("frame truncated: header declares {expected} bytes, got {actual}")]
    Truncated {
        /// Length the header declares.
        expected: usize,
        /// Bytes received.
        actual: usize,
    },
    /// More bytes than the header declares.
    #[error("{extra} trailing bytes after a {expected}-byte frame")]
    TrailingBytes {
        /// Length the header declares.
        expected: usize,
        /// Bytes beyond it.
        extra: usize,
    },
    /// The authentication tag does not match (wrong key or tampered frame).
    #[error("authentication tag does not match (wrong key or altered frame)")]
    BadTag,
    /// A kind this side does not know.
    #[error("unknown message kind {kind:#04x}")]
    UnknownKind {
        /// The kind byte.
        kind: u8,
    },
    /// A kind of the other direction (e.g. a robot→planner message sent to the robot).
    #[error("message kind {kind:#04x} travels the other way")]
    WrongDirection {
        /// The kind byte.
        kind: u8,
    },
    /// The sequence number is not above the last one accepted from this sender.
    #[error("sequence {got} from sender {sender} is not above the last accepted {last} (replay or reorder)")]
    Replay {
        /// The sender id.
        sender: u32,
        /// Last sequence accepted from that sender.
        last: u64,
        /// Sequence in the frame.
        got: u64,
    },
    /// The sequence number is above the highest the receiver accepts (see
    /// [`ReplayGuard::check`](super::ReplayGuard::check)): refused and not recorded, so that one
    /// frame cannot lock its sender out.
    #[error("sequence {got} from sender {sender} is above the highest accepted now, {max} (sender clock ahead, or a corrupt counter)")]
    SequenceAhead {
        /// The sender id.
        sender: u32,
        /// Sequence in the frame.
        got: u64,
        /// The ceiling.
        max: u64,
    },
    /// The replay guard already tracks its maximum number of senders (no longer produced by
    /// [`ReplayGuard`](super::ReplayGuard), which evicts instead; kept for its wire mapping).
    #[error("too many distinct senders ({max}); refusing new sender {sender}")]
    TooManySenders {
        /// The guard's capacity.
        max: usize,
        /// The new sender's id.
        sender: u32,
    },
    /// The body is not a valid postcard encoding of the kind's message.
    #[error("body of kind {kind:#04x} does not decode: {detail}")]
    MalformedBody {
        /// The kind byte.
        kind: u8,
        /// What postcard reported.
        detail: &'static str,
    },
    /// The body decodes but leaves bytes unread.
    #[error("body of kind {kind:#04x} has {extra} unread bytes")]
    BodyTrailingBytes {
        /// The kind byte.
        kind: u8,
        /// Unread bytes.
        extra: usize,
    },
    /// The message decodes but its values are out of bounds.
    #[error("invalid message: {0}")]
    Invalid(#[from] ValidationError),
}

/// Why a message's values were refused (on encode or after decode).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ValidationError {
    /// More waypoints than allowed.
    #[error("{actual} waypoints, at most {max} allowed")]
    TooManyWaypoints {
        /// The limit.
        max: usize,
        /// The count found.
        actual: usize,
    },
    /// A plan without waypoints.
    #[error("a plan needs at least one waypoint")]
    NoWaypoints,
    /// A coordinate beyond ±1000 m.
    #[error("{field} = {value_mm} mm is beyond ±{limit_mm} mm")]
    CoordinateOutOfBounds {
        /// Which field (`waypoints[12].x`, `start.y`).
        field: FieldPath,
        /// The value in millimetres.
        value_mm: i64,
        /// The bound.
        limit_mm: i64,
    },
    /// A speed above the type's bound or zero where a positive speed is needed.
    #[error("{field} = {value_mm_s} mm/s is outside 1..={max_mm_s} mm/s")]
    SpeedOutOfBounds {
        /// Which field.
        field: FieldPath,
        /// The value.
        value_mm_s: i64,
        /// The bound.
        max_mm_s: i64,
    },
    /// An angle outside (-π, π].
    #[error("{field} = {value_mrad} mrad is outside ±{limit_mrad} mrad")]
    AngleOutOfRange {
        /// Which field.
        field: FieldPath,
        /// The value.
        value_mrad: i64,
        /// The bound.
        limit_mrad: i64,
    },
    /// A goal tolerance outside its bounds.
    #[error("goal tolerance {value_mm} mm is outside {min_mm}..={max_mm} mm")]
    ToleranceOutOfBounds {
        /// The value.
        value_mm: i64,
        /// Lower bound.
        min_mm: i64,
        /// Upper bound.
        max_mm: i64,
    },
    /// A value that must be finite is NaN or infinite.
    #[error("{field} is not finite")]
    NonFinite {
        /// Which field.
        field: FieldPath,
    },
    /// A value outside its documented range (progress outside 0..=1, a negative speed…).
    #[error("{field} is out of range")]
    OutOfRange {
        /// Which field.
        field: FieldPath,
    },
    /// The robot name is invalid.
    #[error("robot name: {0}")]
    RobotName(#[from] RobotNameError),
}

/// A field's path in a message, with an optional index (`waypoints[12].x`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FieldPath {
    /// The field or collection name.
    pub name: &'static str,
    /// Element index within the collection, if any.
    pub index: Option<u32>,
    /// Component within the element (`x`, `speed_cap`), if any.
    pub component: Option<&'static str>,
}

impl FieldPath {
    /// A plain field.
    pub const fn field(name: &'static str) -> Self {
        Self { name, index: None, component: None }
    }

    /// A component of a collection element.
    pub const fn element(name: &'static str, index: u32, component: &'static str) -> Self {
        Self { name, index: Some(index), component: Some(component) }
    }
}

impl core::fmt::Display for FieldPath {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name)?;
        if let Some(i) = self.index {
            write!(f, "[{i}]")?;
        }
        if let Some(c) = self.component {
            write!(f, ".{c}")?;
        }
        Ok(())
    }
}
