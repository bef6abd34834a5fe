//! Unitree Go2 high-level "sport" service: the three DDS types it speaks, in XCDR1 (plain CDR),
//! little-endian, exactly as unitree_sdk2's IDL declares them (`@final`, keyless).
//!
//! Wire type names: [`REQUEST_TYPE`], [`RESPONSE_TYPE`], [`SPORT_MODE_STATE_TYPE`]. Topics:
//! [`TOPIC_SPORT_REQUEST`] / [`TOPIC_SPORT_RESPONSE`], [`TOPIC_MOTION_SWITCHER_REQUEST`] /
//! [`TOPIC_MOTION_SWITCHER_RESPONSE`], [`TOPIC_SPORT_MODE_STATE`] (~500 Hz) and
//! [`TOPIC_LF_SPORT_MODE_STATE`] (~20 Hz).
//!
//! A serialized sample starts with the 4-byte encapsulation header `00 01 00 00` (CDR_LE, no
//! options); every primitive is aligned to its own size (8 for `int64`) counted from the first
//! byte after that header. Strings are a `u32` length that counts the terminating NUL, the bytes,
//! then the NUL; sequences a `u32` count, then the elements.
//!
//! ```text
//!  Request_ (unitree_api::msg::dds_::Request_)     Response_ (unitree_api::msg::dds_::Response_)
//!  off size field                                  off size field
//!    0   8  header.identity.id i64 (request id)      0   8  header.identity.id i64 (echoed)
//!    8   8  header.identity.api_id i64               8   8  header.identity.api_id i64
//!   16   8  header.lease.id i64 (0: no lease)       16   4  header.status.code i32 (0 = ok)
//!   24   4  header.policy.priority i32              20   4  data: length incl. NUL u32
//!   28   1  header.policy.noreply bool              24   n  data bytes (JSON text), NUL
//!   29   3  (padding)                               ..   ..  (pad to 4)
//!   32   4  parameter: length incl. NUL u32         ..   4  binary: count u32, then bytes
//!   36   n  parameter bytes (JSON text), NUL
//!   ..  ..  (pad to 4)
//!   ..   4  binary: count u32, then bytes
//!
//!  SportModeState_ (unitree_go::msg::dds_::SportModeState_), 512 bytes, no strings
//!  off size field                                  off size field
//!    0   8  stamp {sec i32, nanosec u32}            92   4  body_height f32, m
//!    8   4  error_code u32                          96  12  velocity[3] f32, m/s (odometry frame)
//!   12  16  imu_state.quaternion[4] f32 (w,x,y,z)  108   4  yaw_speed f32, rad/s
//!   28  12  imu_state.gyroscope[3] f32             112  16  range_obstacle[4] f32
//!   40  12  imu_state.accelerometer[3] f32         128   8  foot_force[4] i16
//!   52  12  imu_state.rpy[3] f32, rad              136  48  foot_position_body[12] f32
//!   64   1  imu_state.temperature u8               184  48  foot_speed_body[12] f32
//!   65   1  mode u8                                232 280  path_point[10] {t_from_start, x, y,
//!   66   2  (padding)                                       yaw, vx, vy, vyaw} f32
//!   68   4  progress f32
//!   72   1  gait_type u8
//!   73   3  (padding)
//!   76   4  foot_raise_height f32
//!   80  12  position[3] f32, m (the robot's odometry)
//! ```
//!
//! Decoding refuses trailing bytes, except the up to three zero bytes of padding a DDS stack
//! may add to bring a sample to a multiple of four (XCDR's end padding). Strings must be UTF-8.
//! Needs `alloc` (strings and sequences), nothing else.

extern crate alloc;

use alloc::string::String;
use alloc::vec::Vec;

/// `unitree_api::msg::dds_::Request_`.
pub const REQUEST_TYPE: &str = "unitree_api::msg::dds_::Request_";
/// `unitree_api::msg::dds_::Response_`.
pub const RESPONSE_TYPE: &str = "unitree_api::msg::dds_::Response_";
/// `unitree_go::msg::dds_::SportModeState_` (the SDK's layout, with `path_point`).
pub const SPORT_MODE_STATE_TYPE: &str = "unitree_go::msg::dds_::SportModeState_";

/// Requests to the sport service.
pub const TOPIC_SPORT_REQUEST: &str = "rt/api/sport/request";
/// Its answers (every client sees every answer).
pub const TOPIC_SPORT_RESPONSE: &str = "rt/api/sport/response";
/// Requests to the motion switcher.
pub const TOPIC_MOTION_SWITCHER_REQUEST: &str = "rt/api/motion_switcher/request";
/// Its answers.
pub const TOPIC_MOTION_SWITCHER_RESPONSE: &str = "rt/api/motion_switcher/response";
/// The sport state, about 500 Hz.
pub const TOPIC_SPORT_MODE_STATE: &str = "rt/sportmodestate";
/// The sport state, about 20 Hz.
pub const TOPIC_LF_SPORT_MODE_STATE: &str = "rt/lf/sportmodestate";

/// The encapsulation header of a little-endian plain-CDR (XCDR1) sample.
pub const ENCAPSULATION_CDR_LE: [u8; 4] = [0x00, 0x01, 0x00, 0x00];
/// Serialized size of a `SportModeState_` body (after the encapsulation header).
pub const SPORT_MODE_STATE_LEN: usize = 512;

/// Sport API: damping (joints soft).
pub const API_DAMP: i64 = 1001;
/// Sport API: balance stand (mode 1; accepts Move).
pub const API_BALANCE_STAND: i64 = 1002;
/// Sport API: stop moving (controlled stop, stays standing).
pub const API_STOP_MOVE: i64 = 1003;
/// Sport API: stand up (mode 6: joints locked, Move is ignored).
pub const API_STAND_UP: i64 = 1004;
/// Sport API: stand down (lie down).
pub const API_STAND_DOWN: i64 = 1005;
/// Sport API: recovery stand.
pub const API_RECOVERY_STAND: i64 = 1006;
/// Sport API: move `{"x": vx, "y": vy, "z": vyaw}` (body frame, m/s, rad/s), sent `noreply`.
pub const API_MOVE: i64 = 1008;

/// Motion switcher API: which service runs (`{"form":"0","name":NAME}`).
pub const API_CHECK_MODE: i64 = 1001;
/// Motion switcher API: select a service `{"name":NAME}`.
pub const API_SELECT_MODE: i64 = 1002;
/// Motion switcher API: release the running service.
pub const API_RELEASE_MODE: i64 = 1003;

/// Answer code: success.
pub const CODE_OK: i32 = 0;
/// Answer code: the API is not available in this mode.
pub const CODE_NOT_AVAILABLE: i32 = 3203;
/// Answer code: bad parameter.
pub const CODE_BAD_PARAMETER: i32 = 3204;
/// Answer code: lease denied.
pub const CODE_LEASE_DENIED: i32 = 3205;
/// Client-side code: no answer within the timeout.
pub const CODE_CLIENT_TIMEOUT: i32 = 3104;

/// `mode`: idle.
pub const MODE_IDLE: u8 = 0;
/// `mode`: balance stand.
pub const MODE_BALANCE_STAND: u8 = 1;
/// `mode`: locomotion.
pub const MODE_LOCOMOTION: u8 = 3;
/// `mode`: lie down.
pub const MODE_LIE_DOWN: u8 = 5;
/// `mode`: joint lock (after StandUp).
pub const MODE_JOINT_LOCK: u8 = 6;
/// `mode`: damping.
pub const MODE_DAMPING: u8 = 7;
/// `mode`: recovery stand.
pub const MODE_RECOVERY_STAND: u8 = 8;

/// Why bytes are not a sample of the type.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// The encapsulation header is not CDR_LE.
    #[error("go2: encapsulation {header:02x?}, expected 00 01 00 00 (CDR_LE)")]
    Encapsulation {
        /// The first four bytes (or fewer).
        header: Vec<u8>,
    },
    /// The sample ended inside a field.
    #[error("go2: {what}: sample ends at byte {len}, field needs {needed}")]
    Truncated {
        /// The field.
        what: &'static str,
        /// Body length.
        len: usize,
        /// Bytes the field needs (offset + size).
        needed: usize,
    },
    /// Bytes after the last field beyond XCDR's end padding.
    #[error("go2: {extra} trailing bytes after the sample ({len} expected)")]
    TrailingBytes {
        /// Extra bytes.
        extra: usize,
        /// Where the sample ended.
        len: usize,
    },
    /// A string without its terminating NUL, or of length 0.
    #[error("go2: {what}: string at byte {offset} is not NUL-terminated (length {len})")]
    BadString {
        /// The field.
        what: &'static str,
        /// Offset of the length word.
        offset: usize,
        /// Declared length.
        len: u32,
    },
    /// A string that is not UTF-8.
    #[error("go2: {what}: string at byte {offset} is not UTF-8")]
    NotUtf8 {
        /// The field.
        what: &'static str,
        /// Offset of the length word.
        offset: usize,
    },
    /// A boolean other than 0 or 1.
    #[error("go2: {what}: boolean {value} at byte {offset}")]
    BadBool {
        /// The field.
        what: &'static str,
        /// Offset.
        offset: usize,
        /// The byte.
        value: u8,
    },
}

/// `RequestHeader_` flattened: identity, lease, policy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RequestHeader {
    /// `identity.id`: the client's request id (answers echo it).
    pub id: i64,
    /// `identity.api_id`.
    pub api_id: i64,
    /// `lease.id` (0: none).
    pub lease_id: i64,
    /// `policy.priority`.
    pub priority: i32,
    /// `policy.noreply`: the service sends no answer.
    pub noreply: bool,
}

/// `unitree_api::msg::dds_::Request_`.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Request {
    /// Header.
    pub header: RequestHeader,
    /// JSON text (`{}` for parameterless calls).
    pub parameter: String,
    /// Binary payload (unused by the sport API).
    pub binary: Vec<u8>,
}

/// `unitree_api::msg::dds_::Response_`.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Response {
    /// `header.identity.id`: the request's id.
    pub id: i64,
    /// `header.identity.api_id`.
    pub api_id: i64,
    /// `header.status.code` (0 = ok).
    pub code: i32,
    /// JSON text.
    pub data: String,
    /// Binary payload.
    pub binary: Vec<u8>,
}

/// `IMUState_`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ImuState {
    /// w, x, y, z.
    pub quaternion: [f32; 4],
    /// rad/s.
    pub gyroscope: [f32; 3],
    /// m/s².
    pub accelerometer: [f32; 3],
    /// Roll, pitch, yaw, rad.
    pub rpy: [f32; 3],
    /// °C.
    pub temperature: u8,
}

/// `PathPoint_`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PathPoint {
    /// s.
    pub t_from_start: f32,
    /// m.
    pub x: f32,
    /// m.
    pub y: f32,
    /// rad.
    pub yaw: f32,
    /// m/s.
    pub vx: f32,
    /// m/s.
    pub vy: f32,
    /// rad/s.
    pub vyaw: f32,
}

/// `unitree_go::msg::dds_::SportModeState_` (the SDK's layout).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SportModeState {
    /// `stamp.sec`.
    pub stamp_sec: i32,
    /// `stamp.nanosec`.
    pub stamp_nanosec: u32,
    /// Non-zero: the controller reports an error.
    pub error_code: u32,
    /// IMU.
    pub imu_state: ImuState,
    /// Mode (`MODE_*`).
    pub mode: u8,
    /// Progress of the running action.
    pub progress: f32,
    /// Gait.
    pub gait_type: u8,
    /// m.
    pub foot_raise_height: f32,
    /// Odometry position, m.
    pub position: [f32; 3],
    /// m.
    pub body_height: f32,
    /// m/s, odometry frame.
    pub velocity: [f32; 3],
    /// rad/s.
    pub yaw_speed: f32,
    /// m.
    pub range_obstacle: [f32; 4],
    /// Foot forces.
    pub foot_force: [i16; 4],
    /// m.
    pub foot_position_body: [f32; 12],
    /// m/s.
    pub foot_speed_body: [f32; 12],
    /// The planned path of the gait controller.
    pub path_point: [PathPoint; 10],
}

impl SportModeState {
    /// Yaw from the IMU, rad.
    pub fn yaw_rad(&self) -> f32 {
        self.imu_state.rpy[2]
    }
}

/// Writes CDR with alignment counted from the start of the body.
struct Writer {
    buf: Vec<u8>,
}

impl Writer {
    fn new(capacity: usize) -> Self {
        let mut buf = Vec::with_capacity(capacity + 4);
        buf.extend_from_slice(&ENCAPSULATION_CDR_LE);
        Self { buf }
    }
    fn align(&mut self, n: usize) {
        while !(self.buf.len() - 4).is_multiple_of(n) {
            self.buf.push(0);
        }
    }
    fn bytes(&mut self, align: usize, b: &[u8]) {
        self.align(align);
        self.buf.extend_from_slice(b);
    }
    fn i64(&mut self, v: i64) {
        self.bytes(8, &v.to_le_bytes());
    }
    fn i32(&mut self, v: i32) {
        self.bytes(4, &v.to_le_bytes());
    }
    fn u32(&mut self, v: u32) {
        self.bytes(4, &v.to_le_bytes());
    }
    fn i16(&mut self, v: i16) {
        self.bytes(2, &v.to_le_bytes());
    }
    fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }
    fn f32s(&mut self, v: &[f32]) {
        for x in v {
            self.bytes(4, &x.to_le_bytes());
        }
    }
    fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
    }
    fn octets(&mut self, b: &[u8]) {
        self.u32(b.len() as u32);
        self.buf.extend_from_slice(b);
    }
}

/// Reads CDR from a body (no encapsulation header).
struct Reader<'a> {
    b: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, what: &'static str, align: usize, n: usize) -> Result<&'a [u8], DecodeError> {
        let start = self.at.next_multiple_of(align);
        let end = start + n;
        if end > self.b.len() {
            return Err(DecodeError::Truncated { what, len: self.b.len(), needed: end });
        }
        self.at = end;
        Ok(&self.b[start..end])
    }
    fn arr<const N: usize>(&mut self, what: &'static str, align: usize) -> Result<[u8; N], DecodeError> {
        let s = self.take(what, align, N)?;
        let mut a = [0u8; N];
        a.copy_from_slice(s);
        Ok(a)
    }
    fn i64(&mut self, what: &'static str) -> Result<i64, DecodeError> {
        Ok(i64::from_le_bytes(self.arr(what, 8)?))
    }
    fn i32(&mut self, what: &'static str) -> Result<i32, DecodeError> {
        Ok(i32::from_le_bytes(self.arr(what, 4)?))
    }
    fn u32(&mut self, what: &'static str) -> Result<u32, DecodeError> {
        Ok(u32::from_le_bytes(self.arr(what, 4)?))
    }
    fn i16(&mut self, what: &'static str) -> Result<i16, DecodeError> {
        Ok(i16::from_le_bytes(self.arr(what, 2)?))
    }
    fn u8(&mut self, what: &'static str) -> Result<u8, DecodeError> {
        Ok(self.arr::<1>(what, 1)?[0])
    }
    fn bool(&mut self, what: &'static str) -> Result<bool, DecodeError> {
        let offset = self.at;
        match self.u8(what)? {
            0 => Ok(false),
            1 => Ok(true),
            value => Err(DecodeError::BadBool { what, offset, value }),
        }
    }
    fn f32(&mut self, what: &'static str) -> Result<f32, DecodeError> {
        Ok(f32::from_le_bytes(self.arr(what, 4)?))
    }
    fn f32s<const N: usize>(&mut self, what: &'static str) -> Result<[f32; N], DecodeError> {
        let mut a = [0f32; N];
        for x in &mut a {
            *x = self.f32(what)?;
        }
        Ok(a)
    }
    fn string(&mut self, what: &'static str) -> Result<String, DecodeError> {
        let offset = self.at.next_multiple_of(4);
        let len = self.u32(what)?;
        let s = self.take(what, 1, len as usize)?;
        let Some((&0, text)) = s.split_last() else {
            return Err(DecodeError::BadString { what, offset, len });
        };
        core::str::from_utf8(text).map(String::from).map_err(|_| DecodeError::NotUtf8 { what, offset })
    }
    fn octets(&mut self, what: &'static str) -> Result<Vec<u8>, DecodeError> {
        let n = self.u32(what)?;
        Ok(self.take(what, 1, n as usize)?.to_vec())
    }
    /// Refuses what follows the last field, but XCDR's end padding (< 4 zero bytes that bring
    /// the body to a multiple of 4).
    fn finish(self) -> Result<(), DecodeError> {
        let extra = self.b.len() - self.at;
        let padding = extra < 4 && self.b.len().is_multiple_of(4) && self.b[self.at..].iter().all(|&b| b == 0);
        if extra == 0 || padding { Ok(()) } else { Err(DecodeError::TrailingBytes { extra, len: self.at }) }
    }
}

/// The body of a serialized sample: the bytes after a CDR_LE encapsulation header.
fn body(bytes: &[u8]) -> Result<&[u8], DecodeError> {
    match bytes.split_at_checked(4) {
        Some((h, b)) if h == ENCAPSULATION_CDR_LE => Ok(b),
        _ => Err(DecodeError::Encapsulation { header: bytes[..bytes.len().min(4)].to_vec() }),
    }
}

impl Request {
    /// A request with `parameter` and no lease, priority 0.
    pub fn new(id: i64, api_id: i64, parameter: impl Into<String>, noreply: bool) -> Self {
        Self { header: RequestHeader { id, api_id, noreply, ..RequestHeader::default() }, parameter: parameter.into(), binary: Vec::new() }
    }

    /// The serialized sample: encapsulation header, then the body.
    pub fn encode(&self) -> Vec<u8> {
        let mut w = Writer::new(48 + self.parameter.len() + self.binary.len());
        let h = &self.header;
        w.i64(h.id);
        w.i64(h.api_id);
        w.i64(h.lease_id);
        w.i32(h.priority);
        w.u8(u8::from(h.noreply));
        w.string(&self.parameter);
        w.octets(&self.binary);
        w.buf
    }

    /// Decodes a serialized sample (with its encapsulation header).
    pub fn decode(bytes: &[u8]) -> Result<Self, DecodeError> {
        Self::decode_body(body(bytes)?)
    }

    /// Decodes the body alone (DDS stacks hand it over without the encapsulation header).
    pub fn decode_body(b: &[u8]) -> Result<Self, DecodeError> {
        let mut r = Reader { b, at: 0 };
        let header = RequestHeader {
            id: r.i64("header.identity.id")?,
            api_id: r.i64("header.identity.api_id")?,
            lease_id: r.i64("header.lease.id")?,
            priority: r.i32("header.policy.priority")?,
            noreply: r.bool("header.policy.noreply")?,
        };
        let parameter = r.string("parameter")?;
        let binary = r.octets("binary")?;
        r.finish()?;
        Ok(Self { header, parameter, binary })
    }
}

impl Response {
    /// The serialized sample: encapsulation header, then the body.
    pub fn encode(&self) -> Vec<u8> {
        let mut w = Writer::new(32 + self.data.len() + self.binary.len());
        w.i64(self.id);
        w.i64(self.api_id);
        w.i32(self.code);
        w.string(&self.data);
        w.octets(&self.binary);
        w.buf
    }

    /// Decodes a serialized sample (with its encapsulation header).
    pub fn decode(bytes: &[u8]) -> Result<Self, DecodeError> {
        Self::decode_body(body(bytes)?)
    }

    /// Decodes the body alone.
    pub fn decode_body(b: &[u8]) -> Result<Self, DecodeError> {
        let mut r = Reader { b, at: 0 };
        let id = r.i64("header.identity.id")?;
        let api_id = r.i64("header.identity.api_id")?;
        let code = r.i32("header.status.code")?;
        let data = r.string("data")?;
        let binary = r.octets("binary")?;
        r.finish()?;
        Ok(Self { id, api_id, code, data, binary })
    }
}

impl SportModeState {
    /// The serialized sample: encapsulation header, then the 512-byte body.
    pub fn encode(&self) -> Vec<u8> {
        let mut w = Writer::new(SPORT_MODE_STATE_LEN);
        w.i32(self.stamp_sec);
        w.u32(self.stamp_nanosec);
        w.u32(self.error_code);
        let imu = &self.imu_state;
        w.f32s(&imu.quaternion);
        w.f32s(&imu.gyroscope);
        w.f32s(&imu.accelerometer);
        w.f32s(&imu.rpy);
        w.u8(imu.temperature);
        w.u8(self.mode);
        w.f32s(&[self.progress]);
        w.u8(self.gait_type);
        w.f32s(&[self.foot_raise_height]);
        w.f32s(&self.position);
        w.f32s(&[self.body_height]);
        w.f32s(&self.velocity);
        w.f32s(&[self.yaw_speed]);
        w.f32s(&self.range_obstacle);
        for f in self.foot_force {
            w.i16(f);
        }
        w.f32s(&self.foot_position_body);
        w.f32s(&self.foot_speed_body);
        for p in &self.path_point {
            w.f32s(&[p.t_from_start, p.x, p.y, p.yaw, p.vx, p.vy, p.vyaw]);
        }
        debug_assert_eq!(w.buf.len(), 4 + SPORT_MODE_STATE_LEN);
        w.buf
    }

    /// Decodes a serialized sample (with its encapsulation header).
    pub fn decode(bytes: &[u8]) -> Result<Self, DecodeError> {
        Self::decode_body(body(bytes)?)
    }

    /// Decodes the body alone.
    pub fn decode_body(b: &[u8]) -> Result<Self, DecodeError> {
        let mut r = Reader { b, at: 0 };
        let mut s = SportModeState {
            stamp_sec: r.i32("stamp.sec")?,
            stamp_nanosec: r.u32("stamp.nanosec")?,
            error_code: r.u32("error_code")?,
            ..SportModeState::default()
        };
        s.imu_state = ImuState {
            quaternion: r.f32s("imu_state.quaternion")?,
            gyroscope: r.f32s("imu_state.gyroscope")?,
            accelerometer: r.f32s("imu_state.accelerometer")?,
            rpy: r.f32s("imu_state.rpy")?,
            temperature: r.u8("imu_state.temperature")?,
        };
        s.mode = r.u8("mode")?;
        s.progress = r.f32("progress")?;
        s.gait_type = r.u8("gait_type")?;
        s.foot_raise_height = r.f32("foot_raise_height")?;
        s.position = r.f32s("position")?;
        s.body_height = r.f32("body_height")?;
        s.velocity = r.f32s("velocity")?;
        s.yaw_speed = r.f32("yaw_speed")?;
        s.range_obstacle = r.f32s("range_obstacle")?;
        for f in &mut s.foot_force {
            *f = r.i16("foot_force")?;
        }
        s.foot_position_body = r.f32s("foot_position_body")?;
        s.foot_speed_body = r.f32s("foot_speed_body")?;
        for p in &mut s.path_point {
            let [t_from_start, x, y, yaw, vx, vy, vyaw] = r.f32s::<7>("path_point")?;
            *p = PathPoint { t_from_start, x, y, yaw, vx, vy, vyaw };
        }
        r.finish()?;
        Ok(s)
    }
}

/// The Move parameter `{"x":vx,"y":vy,"z":vyaw}` (body frame, m/s, rad/s), as the SDK's
/// `SportClient::Move` writes it (JSON numbers; shortest round-trip form of each `f32`).
pub fn move_parameter(vx_m_s: f32, vy_m_s: f32, yaw_rate_rad_s: f32) -> String {
    let num = |v: f32| if v.is_finite() { alloc::format!("{v:?}") } else { String::from("0.0") };
    alloc::format!("{{\"x\":{},\"y\":{},\"z\":{}}}", num(vx_m_s), num(vy_m_s), num(yaw_rate_rad_s))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hex(s: &str) -> Vec<u8> {
        let s: String = s.split_whitespace().collect();
        (0..s.len()).step_by(2).map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap()).collect()
    }

    /// A Move request (id 7, vx 0.5, vy 0, vyaw -0.25, noreply), written out by hand from the
    /// IDL's layout: a failing test here means a protocol change, not a new vector.
    #[test]
    fn golden_move_request() {
        let r = Request::new(7, API_MOVE, move_parameter(0.5, 0.0, -0.25), true);
        assert_eq!(r.parameter, r#"{"x":0.5,"y":0.0,"z":-0.25}"#);
        let golden = hex(
            "00 01 00 00
             07 00 00 00 00 00 00 00  f0 03 00 00 00 00 00 00
             00 00 00 00 00 00 00 00  00 00 00 00 01 00 00 00
             1c 00 00 00
             7b 22 78 22 3a 30 2e 35 2c 22 79 22 3a 30 2e 30 2c 22 7a 22 3a 2d 30 2e 32 35 7d 00
             00 00 00 00",
        );
        assert_eq!(r.encode(), golden);
        assert_eq!(Request::decode(&golden).unwrap(), r);
    }

    #[test]
    fn golden_stop_move_request_and_response() {
        let r = Request::new(-2, API_STOP_MOVE, "{}", false);
        let golden = hex(
            "00 01 00 00
             fe ff ff ff ff ff ff ff  eb 03 00 00 00 00 00 00
             00 00 00 00 00 00 00 00  00 00 00 00 00 00 00 00
             03 00 00 00 7b 7d 00 00  00 00 00 00",
        );
        assert_eq!(r.encode(), golden);
        assert_eq!(Request::decode(&golden).unwrap(), r);

        let a = Response { id: -2, api_id: API_STOP_MOVE, code: CODE_NOT_AVAILABLE, data: String::new(), binary: alloc::vec![9] };
        let golden = hex(
            "00 01 00 00
             fe ff ff ff ff ff ff ff  eb 03 00 00 00 00 00 00
             83 0c 00 00 01 00 00 00  00 00 00 00 01 00 00 00 09",
        );
        assert_eq!(a.encode(), golden);
        assert_eq!(Response::decode(&golden).unwrap(), a);
    }

    /// A SportModeState sample with a distinct value in every field, built by hand from the
    /// IDL's layout (offsets in the module doc).
    #[test]
    fn golden_sport_mode_state() {
        let mut s = SportModeState {
            stamp_sec: 1,
            stamp_nanosec: 2,
            error_code: 3,
            imu_state: ImuState { quaternion: [1.0, 0.0, 0.0, 0.0], gyroscope: [0.5; 3], accelerometer: [0.0, 0.0, 9.75], rpy: [0.0, 0.0, -1.5], temperature: 40 },
            mode: MODE_LOCOMOTION,
            progress: 0.25,
            gait_type: 1,
            foot_raise_height: 0.08,
            position: [1.5, -2.0, 0.0],
            body_height: 0.32,
            velocity: [0.5, 0.0, 0.0],
            yaw_speed: 0.125,
            range_obstacle: [2.0; 4],
            foot_force: [10, -20, 30, -40],
            ..SportModeState::default()
        };
        s.foot_position_body[11] = 4.0;
        s.foot_speed_body[0] = -4.0;
        s.path_point[9].vyaw = 8.0;
        let mut g = alloc::vec![0u8; 4 + 512];
        g[..4].copy_from_slice(&ENCAPSULATION_CDR_LE);
        let put = |g: &mut Vec<u8>, off: usize, b: &[u8]| g[4 + off..4 + off + b.len()].copy_from_slice(b);
        put(&mut g, 0, &hex("01 00 00 00 02 00 00 00 03 00 00 00"));
        put(&mut g, 12, &hex("00 00 80 3f")); // quaternion w = 1
        put(&mut g, 28, &hex("00 00 00 3f 00 00 00 3f 00 00 00 3f")); // gyroscope 0.5
        put(&mut g, 48, &hex("00 00 1c 41")); // accelerometer z 9.75
        put(&mut g, 60, &hex("00 00 c0 bf")); // rpy yaw -1.5
        put(&mut g, 64, &hex("28 03")); // temperature 40, mode 3
        put(&mut g, 68, &hex("00 00 80 3e 01")); // progress 0.25, gait 1
        put(&mut g, 76, &0.08f32.to_le_bytes());
        put(&mut g, 80, &hex("00 00 c0 3f 00 00 00 c0")); // position 1.5, -2.0
        put(&mut g, 92, &0.32f32.to_le_bytes());
        put(&mut g, 96, &hex("00 00 00 3f")); // velocity x 0.5
        put(&mut g, 108, &hex("00 00 00 3e")); // yaw_speed 0.125
        put(&mut g, 112, &hex("00 00 00 40 00 00 00 40 00 00 00 40 00 00 00 40"));
        put(&mut g, 128, &hex("0a 00 ec ff 1e 00 d8 ff"));
        put(&mut g, 180, &hex("00 00 80 40")); // foot_position_body[11] 4
        put(&mut g, 184, &hex("00 00 80 c0")); // foot_speed_body[0] -4
        put(&mut g, 508, &hex("00 00 00 41")); // path_point[9].vyaw 8
        assert_eq!(s.encode(), g);
        assert_eq!(SportModeState::decode(&g).unwrap(), s);
        assert_eq!(SportModeState::decode(&g).unwrap().yaw_rad(), -1.5);
    }

    #[test]
    fn decode_refuses_bad_input_with_the_field() {
        let g = SportModeState::default().encode();
        assert_eq!(SportModeState::decode(&g[..100]), Err(DecodeError::Truncated { what: "velocity", len: 96, needed: 100 }));
        let mut long = g.clone();
        long.extend_from_slice(&[0, 0, 0, 0]);
        assert_eq!(SportModeState::decode(&long), Err(DecodeError::TrailingBytes { extra: 4, len: 512 }));
        assert!(matches!(SportModeState::decode(&[0, 0, 0, 0]), Err(DecodeError::Encapsulation { .. })));
        assert_eq!(
            SportModeState::decode(&[0x00, 0x00, 0x00, 0x00]),
            Err(DecodeError::Encapsulation { header: alloc::vec![0, 0, 0, 0] })
        );
        // XCDR end padding (zeros to a multiple of 4) is accepted, anything else is not.
        let mut a = Response { id: 1, api_id: 1, code: 0, data: String::from("{}"), binary: alloc::vec![1] }.encode();
        a.extend_from_slice(&[0, 0, 0]);
        assert!(Response::decode(&a).is_ok());
        a.pop();
        a.push(1);
        assert_eq!(Response::decode(&a), Err(DecodeError::TrailingBytes { extra: 3, len: 33 }));
        let mut bad = Request::new(1, 1, "{}", true).encode();
        bad[4 + 28] = 2;
        assert_eq!(Request::decode(&bad), Err(DecodeError::BadBool { what: "header.policy.noreply", offset: 28, value: 2 }));
        let mut bad = Request::new(1, 1, "{}", true).encode();
        bad[4 + 38] = 1; // the NUL
        assert_eq!(Request::decode(&bad), Err(DecodeError::BadString { what: "parameter", offset: 32, len: 3 }));
    }

    #[test]
    fn move_parameter_is_json() {
        let p = move_parameter(1.25, -0.5, f32::NAN);
        let v: serde_json::Value = serde_json::from_str(&p).unwrap();
        assert_eq!(v["x"], 1.25);
        assert_eq!(v["y"], -0.5);
        assert_eq!(v["z"], 0.0);
    }
}
