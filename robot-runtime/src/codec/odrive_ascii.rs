//! ODrive ASCII protocol (serial over USB or UART), the subset a velocity-controlled
//! differential drive uses.
//!
//! ```text
//!  host → ODrive, one command per line, terminated by '\n' (the ODrive also ends a line at
//!  '\r' and '!'):
//!
//!    v <axis> <turns/s> [<torque_ff>]        velocity set-point (feeds the watchdog; no reply)
//!    f <axis>                                 → "<pos turns> <vel turns/s>"
//!    u <axis>                                 watchdog feed (no reply)
//!    w axis<N>.requested_state <s>            8 closed loop, 1 idle (no reply)
//!    w axis<N>.controller.config.control_mode <m>   2 velocity (no reply)
//!    r axis<N>.error                          → "<integer>"
//!    r axis<N>.current_state                  → "<integer>" (8 closed loop)
//!    r vbus_voltage                           → "<float>"
//!    sc                                       clear errors (no reply)
//!
//!  optional checksum:   <command>*<NN>      NN = decimal XOR of every byte before '*'
//!                                            (e.g. "r vbus_voltage *93")
//!  a bad checksum → the line is ignored; a reply carries "*NN" only if the command did.
//! ```
//!
//! Quirk: an *empty* line gets the reply `unknown command`, so a host that ends commands with
//! `\r\n` receives an extra `unknown command` after every command. [`encode_command`] ends lines
//! with `\n` only, and [`decode_reply`] classifies `unknown command` so a driver can skip it.
//!
//! Encoding writes into a fixed [`LineBuf`] (no allocation; `core::fmt` only).

use core::fmt::Write as _;

/// The reply to an empty or unknown line.
pub const UNKNOWN_COMMAND: &str = "unknown command";
/// Longest line this codec writes or accepts.
pub const MAX_LINE: usize = 96;

/// A property the driver reads or writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Property {
    /// `axis<N>.requested_state`.
    RequestedState(u8),
    /// `axis<N>.controller.config.control_mode`.
    ControlMode(u8),
    /// `axis<N>.error`.
    AxisError(u8),
    /// `axis<N>.current_state`.
    CurrentState(u8),
    /// `vbus_voltage`.
    VbusVoltage,
}

/// A host → ODrive command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Command {
    /// `v <axis> <vel> [ff]`.
    SetVelocity {
        /// Axis 0 or 1.
        axis: u8,
        /// turns/s.
        vel_turns_s: f32,
        /// Torque feed-forward, Nm.
        torque_ff_nm: Option<f32>,
    },
    /// `f <axis>`.
    Feedback {
        /// Axis.
        axis: u8,
    },
    /// `u <axis>`.
    WatchdogFeed {
        /// Axis.
        axis: u8,
    },
    /// `w <property> <value>`.
    Write {
        /// Property.
        property: Property,
        /// Value.
        value: i32,
    },
    /// `r <property>`.
    Read {
        /// Property.
        property: Property,
    },
    /// `sc`.
    ClearErrors,
}

/// A reply line, classified.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Reply {
    /// `pos vel` (reply to `f`).
    Feedback {
        /// turns.
        pos_turns: f32,
        /// turns/s.
        vel_turns_s: f32,
    },
    /// One number (reply to `r`).
    Value(f64),
    /// `unknown command` (an empty or unknown line; see the module doc).
    UnknownCommand,
}

/// Why a line is not a valid command or reply.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// An empty line (the ODrive answers it with `unknown command`).
    #[error("odrive ascii: empty line")]
    Empty,
    /// The `*NN` checksum does not match.
    #[error("odrive ascii: checksum {expected} expected, line says {found}")]
    BadChecksum {
        /// XOR of the bytes before '*'.
        expected: u8,
        /// The number after '*'.
        found: u16,
    },
    /// The command letter or property is not one this codec knows.
    #[error("odrive ascii: unknown command")]
    UnknownCommand,
    /// An argument is missing, not a number, or out of range.
    #[error("odrive ascii: bad argument {index}")]
    BadArgument {
        /// 0-based argument index.
        index: u8,
    },
    /// The line does not fit [`MAX_LINE`].
    #[error("odrive ascii: line longer than {MAX_LINE} bytes")]
    TooLong,
}

/// A line being built, at most [`MAX_LINE`] bytes.
#[derive(Clone)]
pub struct LineBuf {
    buf: [u8; MAX_LINE],
    len: usize,
}

impl Default for LineBuf {
    fn default() -> Self {
        Self { buf: [0; MAX_LINE], len: 0 }
    }
}

impl core::fmt::Debug for LineBuf {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{:?}", self.as_str())
    }
}

impl LineBuf {
    /// The bytes written.
    pub fn as_bytes(&self) -> &[u8] {
        &self.buf[..self.len]
    }
    /// The text written.
    pub fn as_str(&self) -> &str {
        core::str::from_utf8(self.as_bytes()).unwrap_or("")
    }
    /// Forgets the contents.
    pub fn clear(&mut self) {
        self.len = 0;
    }
}

impl core::fmt::Write for LineBuf {
    fn write_str(&mut self, s: &str) -> core::fmt::Result {
        let b = s.as_bytes();
        if self.len + b.len() > MAX_LINE {
            return Err(core::fmt::Error);
        }
        self.buf[self.len..self.len + b.len()].copy_from_slice(b);
        self.len += b.len();
        Ok(())
    }
}

/// XOR of every byte (the protocol's checksum).
pub fn checksum(bytes: &[u8]) -> u8 {
    bytes.iter().fold(0u8, |a, b| a ^ b)
}

impl core::fmt::Display for Property {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::RequestedState(a) => write!(f, "axis{a}.requested_state"),
            Self::ControlMode(a) => write!(f, "axis{a}.controller.config.control_mode"),
            Self::AxisError(a) => write!(f, "axis{a}.error"),
            Self::CurrentState(a) => write!(f, "axis{a}.current_state"),
            Self::VbusVoltage => f.write_str("vbus_voltage"),
        }
    }
}

impl core::fmt::Display for Command {
    /// The command text without checksum or terminator.
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::SetVelocity { axis, vel_turns_s, torque_ff_nm: None } => write!(f, "v {axis} {vel_turns_s:.4}"),
            Self::SetVelocity { axis, vel_turns_s, torque_ff_nm: Some(t) } => {
                write!(f, "v {axis} {vel_turns_s:.4} {t:.4}")
            }
            Self::Feedback { axis } => write!(f, "f {axis}"),
            Self::WatchdogFeed { axis } => write!(f, "u {axis}"),
            Self::Write { property, value } => write!(f, "w {property} {value}"),
            Self::Read { property } => write!(f, "r {property}"),
            Self::ClearErrors => f.write_str("sc"),
        }
    }
}

/// Writes `cmd` as one line (`\n`-terminated, with `*NN` when `with_checksum`) into `out`.
pub fn encode_command(cmd: &Command, with_checksum: bool, out: &mut LineBuf) -> Result<(), DecodeError> {
    out.clear();
    write!(out, "{cmd}").map_err(|_| DecodeError::TooLong)?;
    if with_checksum {
        let c = checksum(out.as_bytes());
        write!(out, "*{c}").map_err(|_| DecodeError::TooLong)?;
    }
    out.write_str("\n").map_err(|_| DecodeError::TooLong)
}

/// Writes a reply line (`\r\n`-terminated, as the firmware does) carrying `text`, with a
/// checksum when the command had one.
pub fn encode_reply(text: &str, with_checksum: bool, out: &mut LineBuf) -> Result<(), DecodeError> {
    out.clear();
    out.write_str(text).map_err(|_| DecodeError::TooLong)?;
    if with_checksum {
        let c = checksum(text.as_bytes());
        write!(out, "*{c}").map_err(|_| DecodeError::TooLong)?;
    }
    out.write_str("\r\n").map_err(|_| DecodeError::TooLong)
}

/// Splits off and verifies an optional `*NN` checksum; returns the text before it and whether
/// a checksum was present. Trailing `\r`/`\n` and `; comment`s are removed.
pub fn strip_checksum(line: &str) -> Result<(&str, bool), DecodeError> {
    let line = line.trim_end_matches(['\r', '\n', '!']);
    let line = match line.find(';') {
        Some(i) => &line[..i],
        None => line,
    };
    if line.len() > MAX_LINE {
        return Err(DecodeError::TooLong);
    }
    match line.find('*') {
        None => Ok((line, false)),
        Some(i) => {
            let (body, rest) = (&line[..i], line[i + 1..].trim());
            let found: u16 = rest.parse().map_err(|_| DecodeError::BadChecksum { expected: checksum(body.as_bytes()), found: u16::MAX })?;
            let expected = checksum(body.as_bytes());
            if u16::from(expected) != found {
                return Err(DecodeError::BadChecksum { expected, found });
            }
            Ok((body, true))
        }
    }
}

fn parse_axis(s: Option<&str>, index: u8) -> Result<u8, DecodeError> {
    match s.and_then(|s| s.parse::<u8>().ok()) {
        Some(a) if a <= 1 => Ok(a),
        _ => Err(DecodeError::BadArgument { index }),
    }
}

fn parse_f32(s: Option<&str>, index: u8) -> Result<f32, DecodeError> {
    match s.and_then(|s| s.parse::<f32>().ok()) {
        Some(v) if v.is_finite() => Ok(v),
        _ => Err(DecodeError::BadArgument { index }),
    }
}

fn parse_property(s: &str) -> Result<Property, DecodeError> {
    if s == "vbus_voltage" {
        return Ok(Property::VbusVoltage);
    }
    let rest = s.strip_prefix("axis").ok_or(DecodeError::UnknownCommand)?;
    let (axis, field) = rest.split_once('.').ok_or(DecodeError::UnknownCommand)?;
    let axis = parse_axis(Some(axis), 0)?;
    match field {
        "requested_state" => Ok(Property::RequestedState(axis)),
        "controller.config.control_mode" => Ok(Property::ControlMode(axis)),
        "error" => Ok(Property::AxisError(axis)),
        "current_state" => Ok(Property::CurrentState(axis)),
        _ => Err(DecodeError::UnknownCommand),
    }
}

impl Command {
    /// Parses one line (the ODrive's side); returns the command and whether it carried a
    /// checksum (so the reply must carry one too).
    pub fn parse(line: &str) -> Result<(Command, bool), DecodeError> {
        let (body, had_checksum) = strip_checksum(line)?;
        let mut it = body.split_ascii_whitespace();
        let Some(op) = it.next() else { return Err(DecodeError::Empty) };
        let cmd = match op {
            "v" => {
                let axis = parse_axis(it.next(), 0)?;
                let vel_turns_s = parse_f32(it.next(), 1)?;
                let torque_ff_nm = match it.next() {
                    Some(t) => Some(parse_f32(Some(t), 2)?),
                    None => None,
                };
                Command::SetVelocity { axis, vel_turns_s, torque_ff_nm }
            }
            "f" => Command::Feedback { axis: parse_axis(it.next(), 0)? },
            "u" => Command::WatchdogFeed { axis: parse_axis(it.next(), 0)? },
            "w" => {
                let property = parse_property(it.next().ok_or(DecodeError::BadArgument { index: 0 })?)?;
                let value = it.next().and_then(|v| v.parse::<i32>().ok()).ok_or(DecodeError::BadArgument { index: 1 })?;
                Command::Write { property, value }
            }
            "r" => Command::Read { property: parse_property(it.next().ok_or(DecodeError::BadArgument { index: 0 })?)? },
            "sc" => Command::ClearErrors,
            _ => return Err(DecodeError::UnknownCommand),
        };
        Ok((cmd, had_checksum))
    }
}

/// Classifies one reply line (the host's side), verifying a checksum if present.
pub fn decode_reply(line: &str) -> Result<Reply, DecodeError> {
    decode_tagged_reply(line).map(|(r, _)| r)
}

/// [`decode_reply`], and whether the line carried a (valid) checksum. A reply carries one
/// exactly when its command did, so that bit tells apart the replies to two requests of the
/// same shape sent one with and one without a checksum (the driver's request tag).
pub fn decode_tagged_reply(line: &str) -> Result<(Reply, bool), DecodeError> {
    let (body, had_checksum) = strip_checksum(line)?;
    decode_body(body).map(|r| (r, had_checksum))
}

fn decode_body(body: &str) -> Result<Reply, DecodeError> {
    let body = body.trim();
    if body.is_empty() {
        return Err(DecodeError::Empty);
    }
    if body == UNKNOWN_COMMAND {
        return Ok(Reply::UnknownCommand);
    }
    let mut it = body.split_ascii_whitespace();
    let a = it.next().and_then(|s| s.parse::<f64>().ok()).ok_or(DecodeError::BadArgument { index: 0 })?;
    match it.next() {
        None => Ok(Reply::Value(a)),
        Some(b) => {
            let b = b.parse::<f32>().map_err(|_| DecodeError::BadArgument { index: 1 })?;
            if it.next().is_some() || !a.is_finite() || !b.is_finite() {
                return Err(DecodeError::BadArgument { index: 2 });
            }
            Ok(Reply::Feedback { pos_turns: a as f32, vel_turns_s: b })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn enc(c: Command, ck: bool) -> String {
        let mut b = LineBuf::default();
        encode_command(&c, ck, &mut b).unwrap();
        b.as_str().to_string()
    }

    #[test]
    fn checksum_matches_the_documented_example() {
        // docs/ascii-protocol.md: "r vbus_voltage *93" — the XOR covers the space before '*'.
        assert_eq!(checksum(b"r vbus_voltage "), 93);
        assert_eq!(strip_checksum("r vbus_voltage *93\n"), Ok(("r vbus_voltage ", true)));
        assert_eq!(Command::parse("r vbus_voltage *93"), Ok((Command::Read { property: Property::VbusVoltage }, true)));
    }

    #[test]
    fn golden_command_lines() {
        let golden: Vec<(Command, bool, &str)> = vec![
            (Command::SetVelocity { axis: 0, vel_turns_s: 1.5, torque_ff_nm: None }, false, "v 0 1.5000\n"),
            // XOR("v 1 -2.2500") = 113 (cross-checked with python: functools.reduce(xor, b"v 1 -2.2500"))
            (Command::SetVelocity { axis: 1, vel_turns_s: -2.25, torque_ff_nm: None }, true, "v 1 -2.2500*113\n"),
            (Command::SetVelocity { axis: 0, vel_turns_s: 1.0, torque_ff_nm: Some(0.0) }, false, "v 0 1.0000 0.0000\n"),
            (Command::Feedback { axis: 1 }, false, "f 1\n"),
            // XOR("f 0") = 'f'^' '^'0' = 0x66^0x20^0x30 = 0x76 = 118
            (Command::Feedback { axis: 0 }, true, "f 0*118\n"),
            (Command::WatchdogFeed { axis: 0 }, false, "u 0\n"),
            (Command::Write { property: Property::RequestedState(0), value: 8 }, false, "w axis0.requested_state 8\n"),
            (
                Command::Write { property: Property::ControlMode(1), value: 2 },
                false,
                "w axis1.controller.config.control_mode 2\n",
            ),
            (Command::Read { property: Property::AxisError(1) }, false, "r axis1.error\n"),
            (Command::Read { property: Property::CurrentState(0) }, false, "r axis0.current_state\n"),
            (Command::ClearErrors, false, "sc\n"),
        ];
        for (cmd, ck, line) in golden {
            assert_eq!(enc(cmd, ck), line, "{cmd:?}");
            assert_eq!(Command::parse(line), Ok((cmd, ck)), "{line:?}");
        }
    }

    #[test]
    fn bad_checksum_empty_line_and_unknown() {
        assert_eq!(Command::parse("f 0*117\n"), Err(DecodeError::BadChecksum { expected: 118, found: 117 }));
        assert_eq!(Command::parse("\r"), Err(DecodeError::Empty));
        assert_eq!(Command::parse("x 0"), Err(DecodeError::UnknownCommand));
        assert_eq!(Command::parse("v 2 1"), Err(DecodeError::BadArgument { index: 0 }));
        assert_eq!(Command::parse("v 0 nan"), Err(DecodeError::BadArgument { index: 1 }));
    }

    #[test]
    fn a_reply_tells_whether_its_command_carried_a_checksum() {
        let mut b = LineBuf::default();
        encode_reply("1.250000 -0.500000", true, &mut b).unwrap();
        assert_eq!(decode_tagged_reply(b.as_str()), Ok((Reply::Feedback { pos_turns: 1.25, vel_turns_s: -0.5 }, true)));
        encode_reply("1.250000 -0.500000", false, &mut b).unwrap();
        assert_eq!(decode_tagged_reply(b.as_str()), Ok((Reply::Feedback { pos_turns: 1.25, vel_turns_s: -0.5 }, false)));
        assert!(matches!(decode_tagged_reply("1.25 -0.5*7\n"), Err(DecodeError::BadChecksum { .. })));
    }

    #[test]
    fn golden_replies() {
        assert_eq!(decode_reply("1.250000 -0.500000\r\n"), Ok(Reply::Feedback { pos_turns: 1.25, vel_turns_s: -0.5 }));
        let mut b = LineBuf::default();
        encode_reply("1.250000 -0.500000", true, &mut b).unwrap();
        let ck = checksum(b"1.250000 -0.500000");
        assert_eq!(b.as_str(), format!("1.250000 -0.500000*{ck}\r\n"));
        assert_eq!(decode_reply(b.as_str()), Ok(Reply::Feedback { pos_turns: 1.25, vel_turns_s: -0.5 }));
        assert_eq!(decode_reply("2048\r\n"), Ok(Reply::Value(2048.0)));
        assert_eq!(decode_reply("unknown command\r\n"), Ok(Reply::UnknownCommand));
        assert_eq!(decode_reply("\r\n"), Err(DecodeError::Empty));
        assert!(matches!(decode_reply("1.0 2.0*1\r\n"), Err(DecodeError::BadChecksum { .. })));
    }

    proptest::proptest! {
        #[test]
        fn velocity_round_trips_to_wire_resolution(axis in 0u8..=1, v in -100f32..100.0, ck in proptest::bool::ANY) {
            let line = enc(Command::SetVelocity { axis, vel_turns_s: v, torque_ff_nm: None }, ck);
            let (c, had) = Command::parse(&line).unwrap();
            proptest::prop_assert_eq!(had, ck);
            match c {
                Command::SetVelocity { axis: a, vel_turns_s, .. } => {
                    proptest::prop_assert_eq!(a, axis);
                    proptest::prop_assert!((vel_turns_s - v).abs() <= 5e-5 + 1e-6 * v.abs());
                }
                other => proptest::prop_assert!(false, "{:?}", other),
            }
        }
    }
}
