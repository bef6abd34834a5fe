//! Pure hardware protocol codecs: bytes in, typed values out, no I/O.
//!
//! Each submodule covers one protocol, with a packet diagram in its module doc, the command ids
//! as named constants, a `DecodeError` of its own, and `From`/`TryFrom` conversions between the
//! typed messages and [`CanFrame`]s or byte slices. Nothing here allocates or touches the
//! operating system, so the codecs work unchanged in a `no_std` build (they use `core` only;
//! floating-point formatting of the ASCII protocol writes into a caller-supplied buffer).
//!
//! * [`odrive_can`] — ODrive "CAN Simple" (little-endian, id = node << 5 | cmd);
//! * [`agilex`] — AgileX CAN protocol v2 (big-endian, Scout / Scout Mini / Tracer);
//! * [`odrive_ascii`] — ODrive ASCII protocol over serial (lines, optional XOR checksum);
//! * [`go1`] — Unitree Go1 high-level UDP (HighCmd 129 B / HighState 1087 B, SDK CRC32).
//! * [`go2`] — Unitree Go2 sport service over DDS: `Request_`, `Response_`, `SportModeState_` in
//!   XCDR1 (needs `alloc`).
//!
//! Golden byte vectors, built from the documented layouts, pin every message in each
//! module's tests: a failing golden test means a protocol change, not a new vector.

pub mod agilex;
pub mod go1;
pub mod go2;
pub mod odrive_ascii;
pub mod odrive_can;

/// A classic CAN 2.0 data frame with an 11-bit (standard) identifier, as both CAN protocols
/// here use. A plain value type so codecs stay free of any CAN stack; the drivers convert it to
/// and from socketcan frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct CanFrame {
    id: u16,
    len: u8,
    data: [u8; 8],
}

/// Why a [`CanFrame`] could not be built.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum CanFrameError {
    /// The identifier does not fit in 11 bits.
    #[error("CAN id {id:#x} exceeds the 11-bit range (max 0x7ff)")]
    IdOutOfRange {
        /// The identifier given.
        id: u32,
    },
    /// More than 8 data bytes.
    #[error("CAN payload of {len} bytes exceeds 8")]
    TooLong {
        /// The length given.
        len: usize,
    },
}

impl CanFrame {
    /// Largest standard identifier.
    pub const MAX_ID: u16 = 0x7FF;

    /// A frame with `id` (≤ 0x7FF) and up to 8 bytes of `data`.
    pub fn new(id: u16, data: &[u8]) -> Result<Self, CanFrameError> {
        if id > Self::MAX_ID {
            return Err(CanFrameError::IdOutOfRange { id: u32::from(id) });
        }
        if data.len() > 8 {
            return Err(CanFrameError::TooLong { len: data.len() });
        }
        let mut d = [0u8; 8];
        d[..data.len()].copy_from_slice(data);
        Ok(Self { id, len: data.len() as u8, data: d })
    }

    /// A frame from parts the caller has already bounded (id masked to 11 bits, len ≤ 8).
    pub(crate) const fn from_parts(id: u16, len: u8, data: [u8; 8]) -> Self {
        let len = if len > 8 { 8 } else { len };
        Self { id: id & Self::MAX_ID, len, data }
    }

    /// The 11-bit identifier.
    pub const fn id(&self) -> u16 {
        self.id
    }

    /// The data bytes (0..=8 of them).
    pub fn data(&self) -> &[u8] {
        &self.data[..usize::from(self.len)]
    }

    /// The data length code.
    pub const fn dlc(&self) -> u8 {
        self.len
    }
}

impl core::fmt::Display for CanFrame {
    /// candump style: `123#DEADBEEF`.
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{:03X}#", self.id)?;
        for b in self.data() {
            write!(f, "{b:02X}")?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn can_frame_bounds_and_display() {
        assert_eq!(CanFrame::new(0x800, &[]), Err(CanFrameError::IdOutOfRange { id: 0x800 }));
        assert_eq!(CanFrame::new(1, &[0; 9]), Err(CanFrameError::TooLong { len: 9 }));
        let f = CanFrame::new(0x111, &[0xDE, 0xAD]).unwrap();
        assert_eq!(f.to_string(), "111#DEAD");
        assert_eq!(f.data(), &[0xDE, 0xAD]);
    }
}
