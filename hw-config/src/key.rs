//! Pre-shared key files: read with the checks a secret deserves, and written with them.
//!
//! A key file holds the HMAC key as hexadecimal text (whitespace ignored), 16 to 64 bytes;
//! make one with `dtn-robot keygen --out robot.key` or `(umask 077; openssl rand -hex 32 >
//! robot.key)`. [`load_key_file`] refuses, naming the file:
//!
//! * anything but a regular file (`/dev/zero`, a FIFO, a directory), and a file larger than
//!   [`MAX_KEY_FILE_BYTES`] (it reads at most that many bytes);
//! * a file that its group or others may read or write (mode `& 0o077 != 0`) unless the caller
//!   allows it ([`KeyFilePolicy::allow_shared_permissions`], then a warning is returned);
//! * text that is not a key ([`KeyError`]) and weak keys: fewer than [`MIN_DISTINCT_BYTES`]
//!   distinct byte values (an all-zero or repeated-pattern key; 16 random bytes have fewer
//!   than 8 distinct values with a probability below 10^-8).

use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use shared_types::wire::{AuthKey, KeyError};

/// The largest key file read: a 64-byte key is 128 hex digits; room for whitespace and a comment-free newline layout.
pub const MAX_KEY_FILE_BYTES: u64 = 1024;
/// The fewest distinct byte values a key may have.
pub const MIN_DISTINCT_BYTES: usize = 8;

/// Why a key file was refused.
#[derive(Debug, thiserror::Error)]
pub enum KeyFileError {
    /// The file could not be opened or read.
    #[error("{}: cannot read the key file: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// Not a regular file.
    #[error("{}: the key file is not a regular file ({what})", path.display())]
    NotAFile {
        /// The file.
        path: PathBuf,
        /// What it is.
        what: &'static str,
    },
    /// Larger than a key file can be.
    #[error("{}: the key file is {len} bytes, more than the {max} a hex key needs", path.display())]
    TooLarge {
        /// The file.
        path: PathBuf,
        /// Its size (or the bytes read before stopping).
        len: u64,
        /// The limit.
        max: u64,
    },
    /// Group or others may read or write it.
    #[error(
        "{}: the key file's mode is {mode:04o}: its group or others can read or change the key; run `chmod 600 {}` (or allow it explicitly)",
        path.display(), path.display()
    )]
    Permissions {
        /// The file.
        path: PathBuf,
        /// Its permission bits.
        mode: u32,
    },
    /// The text is not a key.
    #[error("{}: not a valid key: {source}", path.display())]
    Key {
        /// The file.
        path: PathBuf,
        /// The error.
        source: KeyError,
    },
    /// The key is too regular to be secret.
    #[error("{}: weak key: only {distinct} distinct byte values (at least {min}); make a random one with `openssl rand -hex 32`", path.display())]
    Weak {
        /// The file.
        path: PathBuf,
        /// Distinct byte values found.
        distinct: usize,
        /// The minimum.
        min: usize,
    },
}

/// What [`load_key_file`] tolerates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct KeyFilePolicy {
    /// Accept a key file its group or others can read or write (with a warning).
    pub allow_shared_permissions: bool,
}

/// A key, and what the caller should warn about.
#[derive(Debug, Clone)]
pub struct LoadedKey {
    /// The key.
    pub key: AuthKey,
    /// A warning to print (a tolerated permission problem), if any.
    pub warning: Option<String>,
}

/// Reads and checks a key file; see the [module docs](self).
pub fn load_key_file(path: &Path, policy: KeyFilePolicy) -> Result<LoadedKey, KeyFileError> {
    use std::os::unix::fs::{FileTypeExt, PermissionsExt};
    let io = |source| KeyFileError::Io { path: path.to_path_buf(), source };
    let meta = std::fs::metadata(path).map_err(io)?;
    let ft = meta.file_type();
    if !ft.is_file() {
        let what = if ft.is_dir() {
            "a directory"
        } else if ft.is_char_device() {
            "a character device"
        } else if ft.is_block_device() {
            "a block device"
        } else if ft.is_fifo() {
            "a FIFO"
        } else if ft.is_socket() {
            "a socket"
        } else {
            "not a regular file"
        };
        return Err(KeyFileError::NotAFile { path: path.to_path_buf(), what });
    }
    if meta.len() > MAX_KEY_FILE_BYTES {
        return Err(KeyFileError::TooLarge { path: path.to_path_buf(), len: meta.len(), max: MAX_KEY_FILE_BYTES });
    }
    let mode = meta.permissions().mode() & 0o7777;
    let mut warning = None;
    if mode & 0o077 != 0 {
        let e = KeyFileError::Permissions { path: path.to_path_buf(), mode };
        if !policy.allow_shared_permissions {
            return Err(e);
        }
        warning = Some(format!("warning: {e}"));
    }
    let mut text = String::new();
    let file = std::fs::File::open(path).map_err(io)?;
    // The size may change between the check and the read: never read more than the limit + 1.
    let n = file.take(MAX_KEY_FILE_BYTES + 1).read_to_string(&mut text).map_err(io)?;
    if n as u64 > MAX_KEY_FILE_BYTES {
        return Err(KeyFileError::TooLarge { path: path.to_path_buf(), len: n as u64, max: MAX_KEY_FILE_BYTES });
    }
    let key = AuthKey::from_hex(&text).map_err(|source| KeyFileError::Key { path: path.to_path_buf(), source })?;
    let distinct = distinct_bytes(key.as_bytes());
    if distinct < MIN_DISTINCT_BYTES {
        return Err(KeyFileError::Weak { path: path.to_path_buf(), distinct, min: MIN_DISTINCT_BYTES });
    }
    Ok(LoadedKey { key, warning })
}

fn distinct_bytes(b: &[u8]) -> usize {
    let mut seen = [false; 256];
    b.iter().for_each(|&v| seen[usize::from(v)] = true);
    seen.iter().filter(|&&s| s).count()
}

/// Writes `hex` as a key file readable by its owner only (mode 0600), replacing any file there.
pub fn write_key_file(path: &Path, hex: &str) -> std::io::Result<()> {
    use std::os::unix::fs::{OpenOptionsExt, PermissionsExt};
    let mut f = std::fs::OpenOptions::new().write(true).create(true).truncate(true).mode(0o600).open(path)?;
    // An existing file keeps its mode through open(): set it.
    f.set_permissions(std::fs::Permissions::from_mode(0o600))?;
    f.write_all(hex.as_bytes())?;
    f.write_all(b"\n")?;
    f.sync_all()
}

/// A new random 32-byte key as hex, from the kernel's random source (`/dev/urandom`).
pub fn random_key_hex() -> std::io::Result<String> {
    let mut b = [0u8; 32];
    std::fs::File::open("/dev/urandom")?.read_exact(&mut b)?;
    Ok(b.iter().map(|v| format!("{v:02x}")).collect())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn dir(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("hwcfg-key-{tag}-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn a_private_random_key_loads() {
        let p = dir("ok").join("robot.key");
        write_key_file(&p, &random_key_hex().unwrap()).unwrap();
        let k = load_key_file(&p, KeyFilePolicy::default()).unwrap();
        assert_eq!((k.key.as_bytes().len(), k.warning), (32, None));
    }

    #[test]
    fn shared_permissions_are_refused_unless_allowed() {
        use std::os::unix::fs::PermissionsExt;
        let p = dir("perm").join("robot.key");
        write_key_file(&p, "8f1e2d3c4b5a69788796a5b4c3d2e1f0").unwrap();
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o644)).unwrap();
        let e = load_key_file(&p, KeyFilePolicy::default()).unwrap_err();
        assert!(matches!(e, KeyFileError::Permissions { mode: 0o644, .. }), "{e}");
        assert!(e.to_string().contains("chmod 600"), "{e}");
        let k = load_key_file(&p, KeyFilePolicy { allow_shared_permissions: true }).unwrap();
        assert!(k.warning.unwrap().contains("0644"));
    }

    #[test]
    fn devices_huge_files_and_weak_keys_are_refused() {
        let e = load_key_file(Path::new("/dev/zero"), KeyFilePolicy::default()).unwrap_err();
        assert!(matches!(e, KeyFileError::NotAFile { what: "a character device", .. }), "{e}");
        let d = dir("bad");
        let big = d.join("big.key");
        write_key_file(&big, &"ab".repeat(600)).unwrap();
        assert!(matches!(load_key_file(&big, KeyFilePolicy::default()), Err(KeyFileError::TooLarge { .. })));
        let zero = d.join("zero.key");
        write_key_file(&zero, &"00".repeat(32)).unwrap();
        let e = load_key_file(&zero, KeyFilePolicy::default()).unwrap_err();
        assert!(matches!(e, KeyFileError::Weak { distinct: 1, min: 8, .. }), "{e}");
        let pattern = d.join("pattern.key");
        write_key_file(&pattern, &"00112233".repeat(8)).unwrap();
        assert!(matches!(load_key_file(&pattern, KeyFilePolicy::default()), Err(KeyFileError::Weak { distinct: 4, .. })));
        let short = d.join("short.key");
        write_key_file(&short, "0011").unwrap();
        assert!(matches!(load_key_file(&short, KeyFilePolicy::default()), Err(KeyFileError::Key { .. })));
        assert!(matches!(load_key_file(&d, KeyFilePolicy::default()), Err(KeyFileError::NotAFile { what: "a directory", .. })));
    }
}
