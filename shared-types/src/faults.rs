//! Fault bits, shared by the IPC status payloads and the wire `Status`.
//!
//! A `u32` bit set so the value is fixed-size in shared memory and one varint on the wire.

use serde::{Deserialize, Serialize};

/// A set of fault bits. Unknown bits are kept (a newer peer may send more) and shown as such.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(transparent)]
#[repr(transparent)]
pub struct Faults(pub u32);

macro_rules! fault_bits {
    ($($(#[$doc:meta])* $name:ident = $bit:expr, $label:literal;)*) => {
        impl Faults {
            $($(#[$doc])* pub const $name: Faults = Faults(1 << $bit);)*

            /// Every known bit with its label, in bit order.
            pub const ALL: &'static [(Faults, &'static str)] = &[$((Faults::$name, $label),)*];
        }
    };
}

fault_bits! {
    /// Velocity commands stopped arriving within the command timeout.
    COMMAND_STALE = 0, "command stale";
    /// Odometry stopped arriving within the odometry timeout.
    ODOMETRY_STALE = 1, "odometry stale";
    /// The motor controller's heartbeat was lost.
    CONTROLLER_HEARTBEAT_LOST = 2, "controller heartbeat lost";
    /// The motor controller reports an error.
    CONTROLLER_ERROR = 3, "controller error";
    /// The CAN bus is off or the interface is down.
    BUS_DOWN = 4, "bus down";
    /// The serial port is gone or unresponsive.
    SERIAL_LOST = 5, "serial link lost";
    /// The quadruped's UDP state stopped arriving.
    UDP_SILENT = 6, "udp silent";
    /// The platform reports an emergency stop.
    EMERGENCY_STOP = 7, "emergency stop";
    /// The driver process is not publishing status.
    DRIVER_DEAD = 8, "driver not running";
    /// The follower process is not publishing status.
    FOLLOWER_DEAD = 9, "follower not running";
    /// The robot left the path by more than the abort distance.
    OFF_PATH = 10, "off path";
    /// The battery is below its limit.
    LOW_BATTERY = 11, "low battery";
    /// A configuration problem prevents operation.
    CONFIG = 12, "configuration";
    /// An external pose was expected but is stale.
    POSE_STALE = 13, "external pose stale";
    /// The driver cannot trust its odometry: too many controller replies could not be
    /// attributed to a request, or two odometry sources of the platform disagree.
    ODOMETRY_UNTRUSTED = 14, "odometry untrusted";
}

impl Faults {
    /// No faults.
    pub const NONE: Faults = Faults(0);

    /// Whether no bit is set.
    pub const fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// Whether every bit of `other` is set in `self`.
    pub const fn contains(self, other: Faults) -> bool {
        self.0 & other.0 == other.0
    }

    /// The union of both sets.
    #[must_use]
    pub const fn with(self, other: Faults) -> Faults {
        Faults(self.0 | other.0)
    }

    /// `self` without the bits of `other`.
    #[must_use]
    pub const fn without(self, other: Faults) -> Faults {
        Faults(self.0 & !other.0)
    }

    /// Labels of the set bits (unknown bits are not listed; see [`Faults::unknown_bits`]).
    pub fn labels(self) -> impl Iterator<Item = &'static str> {
        Faults::ALL.iter().filter(move |(f, _)| self.contains(*f)).map(|(_, l)| *l)
    }

    /// Bits set that this version does not know.
    pub fn unknown_bits(self) -> u32 {
        let known = Faults::ALL.iter().fold(0u32, |acc, (f, _)| acc | f.0);
        self.0 & !known
    }
}

impl core::ops::BitOr for Faults {
    type Output = Faults;
    fn bitor(self, rhs: Faults) -> Faults {
        self.with(rhs)
    }
}

impl core::fmt::Display for Faults {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        if self.is_empty() {
            return f.write_str("none");
        }
        let mut first = true;
        for label in self.labels() {
            if !first {
                f.write_str(", ")?;
            }
            f.write_str(label)?;
            first = false;
        }
        let unknown = self.unknown_bits();
        if unknown != 0 {
            if !first {
                f.write_str(", ")?;
            }
            write!(f, "unknown bits {unknown:#x}")?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use alloc::string::ToString;

    #[test]
    fn display_lists_labels_and_unknown_bits() {
        let f = Faults::COMMAND_STALE | Faults::BUS_DOWN | Faults(1 << 31);
        assert_eq!(f.to_string(), "command stale, bus down, unknown bits 0x80000000");
        assert_eq!(Faults::NONE.to_string(), "none");
        assert!(f.contains(Faults::BUS_DOWN));
        assert!(!f.without(Faults::BUS_DOWN).contains(Faults::BUS_DOWN));
    }
}
