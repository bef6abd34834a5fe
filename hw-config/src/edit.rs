//! Edits of a robot or camera file's text that keep everything else as written (comments,
//! order, the other sections): for derived copies such as a loopback test rig's or a simulated
//! run's robot file ("this robot, but its gateway on 127.0.0.1:9 and its driver on the
//! simulator"). Keys are addressed by section and name (`"network.listen"`), so a key of the
//! same name in another section is never touched. The result is text: load it with
//! [`crate::RobotConfig`] / [`crate::CameraConfig`] to validate it.
//!
//! ```
//! let text = hw_config::profiles::ROBOT_GO1;
//! let mut e = hw_config::edit::TomlEdit::parse(text).unwrap();
//! e.set_str("network.listen", "127.0.0.1:9").unwrap();
//! let out = e.finish();
//! assert!(out.contains("listen = \"127.0.0.1:9\""));
//! ```

use toml_edit::{value, DocumentMut, Item, Table};

use crate::robot::{DriverConfig, DriverProtocol, Go1StateCrc};

/// Why an edit failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EditError {
    /// The text (or a replacement section) is not TOML.
    #[error("not valid TOML: {0}")]
    Parse(String),
    /// A key path is not `section.key` (or a bare top-level `key`).
    #[error("`{0}` is not a key path (section.key)")]
    BadPath(String),
    /// A section named in a path exists but is not a table.
    #[error("`{0}` is not a section")]
    NotATable(String),
    /// A replacement text does not hold the section it is to replace.
    #[error("the replacement text has no [{0}] section")]
    MissingSection(String),
    /// A value cannot be written as TOML text (a path that is not UTF-8).
    #[error("{0} is not UTF-8 text")]
    NotText(String),
}

/// A TOML document being edited.
#[derive(Debug, Clone)]
pub struct TomlEdit {
    doc: DocumentMut,
}

impl TomlEdit {
    /// Parses `text`.
    pub fn parse(text: &str) -> Result<Self, EditError> {
        text.parse::<DocumentMut>().map(|doc| Self { doc }).map_err(|e| EditError::Parse(e.to_string()))
    }

    /// The table holding `path`'s key (created when missing) and the key's name.
    fn slot<'a>(&'a mut self, path: &'a str) -> Result<(&'a mut Table, &'a str), EditError> {
        let (section, key) = match path.rsplit_once('.') {
            Some((s, k)) => (Some(s), k),
            None => (None, path),
        };
        if key.is_empty() || section.is_some_and(|s| s.is_empty() || s.contains('.')) {
            return Err(EditError::BadPath(path.to_string()));
        }
        let table = match section {
            None => self.doc.as_table_mut(),
            Some(s) => {
                let item = self.doc.as_table_mut().entry(s).or_insert_with(|| Item::Table(Table::new()));
                item.as_table_mut().ok_or_else(|| EditError::NotATable(s.to_string()))?
            }
        };
        Ok((table, key))
    }

    /// Sets `path` (`section.key`) to a string.
    pub fn set_str(&mut self, path: &str, value: &str) -> Result<(), EditError> {
        let (t, k) = self.slot(path)?;
        t[k] = toml_edit::value(value);
        Ok(())
    }

    /// Sets `path` to a float.
    pub fn set_f64(&mut self, path: &str, value: f64) -> Result<(), EditError> {
        let (t, k) = self.slot(path)?;
        t[k] = toml_edit::value(value);
        Ok(())
    }

    /// The number at `path` (an integer reads as a float), if there is one.
    pub fn get_f64(&self, path: &str) -> Option<f64> {
        let (section, key) = match path.rsplit_once('.') {
            Some((s, k)) => (self.doc.get(s)?.as_table()?, k),
            None => (self.doc.as_table(), path),
        };
        let v = section.get(key)?;
        v.as_float().or_else(|| v.as_integer().map(|i| i as f64))
    }

    /// Replaces the section `name` (all its keys) with the `[name]` section of `text`.
    pub fn replace_section(&mut self, name: &str, text: &str) -> Result<(), EditError> {
        let other = text.parse::<DocumentMut>().map_err(|e| EditError::Parse(e.to_string()))?;
        let table = other.get(name).and_then(Item::as_table).ok_or_else(|| EditError::MissingSection(name.to_string()))?;
        self.doc[name] = Item::Table(table.clone());
        Ok(())
    }

    /// Replaces the `[driver]` section with `driver`: its protocol, `dry_run` and every field
    /// that protocol takes, under the names the robot file's schema gives them
    /// ([`crate::robot::DriverConfig`]). A typed driver for a derived copy (a simulated run's,
    /// a test rig's) instead of a section written by hand.
    pub fn set_driver(&mut self, driver: &DriverConfig) -> Result<(), EditError> {
        let mut t = Table::new();
        t["protocol"] = value(driver.protocol.as_str());
        t["dry_run"] = value(driver.dry_run);
        match &driver.protocol {
            DriverProtocol::OdriveCan(c) => {
                t["interface"] = value(c.interface.as_str());
                t["left_node_id"] = value(i64::from(c.left_node_id));
                t["right_node_id"] = value(i64::from(c.right_node_id));
            }
            DriverProtocol::AgilexCan(c) => {
                t["interface"] = value(c.interface.as_str());
                t["odometry_left_sign"] = value(c.odometry_left_sign);
                t["odometry_right_sign"] = value(c.odometry_right_sign);
                t["command_rate_hz"] = value(c.command_rate_hz);
            }
            DriverProtocol::OdriveSerial(c) => {
                let device = c.device.to_str().ok_or_else(|| EditError::NotText(format!("driver.device {}", c.device.display())))?;
                t["device"] = value(device);
                t["baud"] = value(i64::from(c.baud));
                t["left_axis"] = value(i64::from(c.left_axis));
                t["right_axis"] = value(i64::from(c.right_axis));
                t["checksum"] = value(c.checksum);
            }
            DriverProtocol::UnitreeGo1Udp(c) => {
                t["local_addr"] = value(c.local_addr.to_string());
                t["robot_addr"] = value(c.robot_addr.to_string());
                t["state_crc"] = value(match c.state_crc {
                    Go1StateCrc::Sdk => "sdk",
                    Go1StateCrc::Plain => "plain",
                    Go1StateCrc::None => "none",
                });
            }
            DriverProtocol::UnitreeGo2Dds(c) => {
                t["interface"] = value(c.interface.as_str());
                t["domain_id"] = value(i64::from(c.domain_id));
                if let Some(m) = &c.motion_service {
                    t["motion_service"] = value(m.as_str());
                }
            }
        }
        self.doc["driver"] = Item::Table(t);
        Ok(())
    }

    /// The edited text.
    pub fn finish(self) -> String {
        self.doc.to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TEXT: &str = "# robot\nname = \"x\"  # its name\n\n[driver]\nprotocol = \"odrive-can\"\ninterface = \"can0\"\n\n[network]\nlisten = \"0.0.0.0:7450\" # all interfaces\nmax_clients = 4\n\n[safety]\ncommand_timeout_s = 0.2\nmax_path_length_m = 20\n";

    #[test]
    fn edits_keep_the_rest_as_written() {
        let mut e = TomlEdit::parse(TEXT).unwrap();
        e.set_str("network.listen", "127.0.0.1:9").unwrap();
        e.set_str("network.key_file", "/tmp/k").unwrap();
        assert_eq!(e.get_f64("safety.command_timeout_s"), Some(0.2));
        assert_eq!(e.get_f64("safety.max_path_length_m"), Some(20.0));
        assert_eq!(e.get_f64("safety.nope"), None);
        e.set_f64("safety.command_timeout_s", 1.0).unwrap();
        e.replace_section("driver", "[driver]\nprotocol = \"odrive-serial\"\nport = \"/dev/pts/3\"\n").unwrap();
        let out = e.finish();
        assert!(out.starts_with("# robot\nname = \"x\"  # its name\n"), "{out}");
        assert!(out.contains("listen = \"127.0.0.1:9\"") && out.contains("key_file = \"/tmp/k\"") && out.contains("max_clients = 4"), "{out}");
        assert!(out.contains("command_timeout_s = 1.0") && !out.contains("can0") && out.contains("port = \"/dev/pts/3\""), "{out}");
        // Section-aware: a `listen` elsewhere is left alone.
        let mut e = TomlEdit::parse("[a]\nlisten = 1\n[network]\nlisten = 2\n").unwrap();
        e.set_f64("network.listen", 3.0).unwrap();
        assert_eq!(e.finish(), "[a]\nlisten = 1\n[network]\nlisten = 3.0\n");
    }

    #[test]
    fn a_typed_driver_reads_back_as_itself() {
        use crate::robot::{OdriveSerial, UnitreeGo1Udp};
        use crate::RobotConfig;
        let serial = DriverProtocol::OdriveSerial(OdriveSerial { device: "/tmp/odrive-tty".into(), baud: 115_200, left_axis: 0, right_axis: 1, checksum: true });
        let go1 = DriverProtocol::UnitreeGo1Udp(UnitreeGo1Udp { local_addr: "127.0.0.1:9001".parse().unwrap(), robot_addr: "127.0.0.1:9002".parse().unwrap(), state_crc: Go1StateCrc::Sdk });
        // Every shipped profile's own driver, and the loopback drivers of `demo --execute`,
        // written into a profile of the matching kind, load back unchanged.
        let mut cases: Vec<(&str, DriverConfig)> = crate::profiles::ROBOTS
            .iter()
            .map(|(name, text)| (*text, RobotConfig::from_toml_str(text, name).unwrap().driver))
            .collect();
        cases.push((crate::profiles::ROBOT_UGV_ODRIVE, DriverConfig { dry_run: false, protocol: serial }));
        cases.push((crate::profiles::ROBOT_GO1, DriverConfig { dry_run: true, protocol: go1 }));
        for (text, driver) in cases {
            let mut e = TomlEdit::parse(text).unwrap();
            e.set_driver(&driver).unwrap();
            let out = e.finish();
            let back = RobotConfig::from_toml_str(&out, "edited.toml").unwrap_or_else(|err| panic!("{err}\n{out}"));
            assert_eq!(back.driver, driver, "{out}");
        }
    }

    #[test]
    fn bad_edits_are_errors() {
        assert!(matches!(TomlEdit::parse("name = "), Err(EditError::Parse(_))));
        let mut e = TomlEdit::parse(TEXT).unwrap();
        assert_eq!(e.set_str("network.", "x"), Err(EditError::BadPath("network.".into())));
        assert_eq!(e.set_str("name.x", "y"), Err(EditError::NotATable("name".into())));
        assert_eq!(e.replace_section("driver", "[other]\na = 1\n"), Err(EditError::MissingSection("driver".into())));
        assert!(matches!(e.replace_section("driver", "[driver"), Err(EditError::Parse(_))));
    }
}
