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

use toml_edit::{DocumentMut, Item, Table};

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
    fn bad_edits_are_errors() {
        assert!(matches!(TomlEdit::parse("name = "), Err(EditError::Parse(_))));
        let mut e = TomlEdit::parse(TEXT).unwrap();
        assert_eq!(e.set_str("network.", "x"), Err(EditError::BadPath("network.".into())));
        assert_eq!(e.set_str("name.x", "y"), Err(EditError::NotATable("name".into())));
        assert_eq!(e.replace_section("driver", "[other]\na = 1\n"), Err(EditError::MissingSection("driver".into())));
        assert!(matches!(e.replace_section("driver", "[driver"), Err(EditError::Parse(_))));
    }
}
