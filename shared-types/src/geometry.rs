//! Small geometry value types shared by both sides.
//!
//! Frames (the README's "Frames and units"): the *plan frame* is the ground plane under the first (captured)
//! camera — origin directly below the camera centre, +x along the optical axis projected onto
//! the ground, +y to its left, +z up. Robot frame: x forward, y left, z up. Yaw is
//! counter-clockwise about +z, in radians, in `(-π, π]`.

#![cfg_attr(feature = "ipc", allow(unsafe_code))] // only the ZeroCopySend derive; SAFETY: as in crate::ipc

#[cfg(feature = "ipc")]
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;
use serde::{Deserialize, Serialize};

/// A planar pose (position on the ground and heading) in metres and radians.
///
/// `#[repr(C)]` and plain-old-data, so IPC payloads embed it (see [`crate::ipc`]).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, bytemuck::Pod, bytemuck::Zeroable)]
#[cfg_attr(feature = "ipc", derive(iceoryx2_bb_derive_macros::ZeroCopySend), type_name("dtn::Pose2"))]
#[repr(C)]
pub struct Pose2 {
    /// x in metres.
    pub x_m: f32,
    /// y in metres.
    pub y_m: f32,
    /// Heading in radians, counter-clockwise about +z.
    pub yaw_rad: f32,
}

impl Pose2 {
    /// A pose from its components.
    pub const fn new(x_m: f32, y_m: f32, yaw_rad: f32) -> Self {
        Self { x_m, y_m, yaw_rad }
    }

    /// Whether every component is finite.
    pub fn is_finite(&self) -> bool {
        self.x_m.is_finite() && self.y_m.is_finite() && self.yaw_rad.is_finite()
    }
}

/// Wraps an angle in radians into `(-π, π]`.
pub fn wrap_angle_rad(angle: f64) -> f64 {
    use core::f64::consts::PI;
    if !angle.is_finite() {
        return angle;
    }
    let mut a = angle % (2.0 * PI);
    if a <= -PI {
        a += 2.0 * PI;
    } else if a > PI {
        a -= 2.0 * PI;
    }
    a
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::f64::consts::PI;

    #[test]
    fn wrap_angle_stays_in_half_open_interval() {
        assert!((wrap_angle_rad(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_angle_rad(-PI) - PI).abs() < 1e-12);
        assert!((wrap_angle_rad(0.5) - 0.5).abs() < 1e-12);
        assert!((wrap_angle_rad(-7.0) - (-7.0 + 2.0 * PI)).abs() < 1e-12);
    }
}
