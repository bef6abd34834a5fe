//! Finding and loading the ONNX Runtime shared library at run time (ort's `load-dynamic`).
//!
//! Where we look, in order:
//!
//! 1. the path in the detector config (a library file, or a folder holding one, or an
//!    `onnxruntime` Python package folder with `capi/` inside);
//! 2. the `ORT_DYLIB_PATH` environment variable (same forms);
//! 3. the `onnxruntime` package of `python3` on `PATH`
//!    (`python3 -c 'import onnxruntime, os; print(os.path.dirname(onnxruntime.__file__))'`);
//! 4. `site-packages`/`dist-packages` folders of the usual Python installations (system,
//!    `/usr/local`, `~/.local`, `$VIRTUAL_ENV`, `./.venv`, pyenv) for `onnxruntime/capi/`.
//!
//! The PyPI wheel `onnxruntime==1.31.1` ships `onnxruntime/capi/libonnxruntime.so.1.31.1`, which
//! needs only libc/libstdc++. ort 2.0.0-rc.15 refuses libraries older than 1.31. The library is
//! loaded once per process; later detectors reuse it whatever path they configure.
//! `ort::init()` is never called without a library in hand (it would panic).

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Mutex;

use super::DetectError;

/// The pinned Python package that carries the library.
pub const PIP_PACKAGE: &str = "onnxruntime==1.31.1";

/// The loaded runtime: where it came from and the ort environment (one per process).
static RUNTIME: Mutex<Option<(PathBuf, ort::environment::Environment)>> = Mutex::new(None);

/// Library file names we accept inside a folder, most specific first.
fn is_library_name(name: &str) -> bool {
    (name.starts_with("libonnxruntime.so") || (name.starts_with("libonnxruntime.") && name.ends_with(".dylib")))
        && !name.contains("providers")
        || name.eq_ignore_ascii_case("onnxruntime.dll")
}

/// The library inside `dir` (or `dir/capi`), highest version first.
fn library_in_dir(dir: &Path) -> Option<PathBuf> {
    newest_library([dir.to_path_buf(), dir.join("capi"), dir.join("onnxruntime").join("capi")], is_library_name)
}

/// In the first of `dirs` that holds any, the file whose name `is_name` accepts with the
/// highest version in its name.
pub(crate) fn newest_library(dirs: impl IntoIterator<Item = PathBuf>, is_name: fn(&str) -> bool) -> Option<PathBuf> {
    for d in dirs {
        let Ok(entries) = std::fs::read_dir(&d) else { continue };
        let mut libs: Vec<PathBuf> = entries
            .filter_map(|e| e.ok())
            .map(|e| e.path())
            .filter(|p| p.is_file() && p.file_name().and_then(|n| n.to_str()).is_some_and(is_name))
            .collect();
        libs.sort_by_key(|p| std::cmp::Reverse(version_key(p)));
        if let Some(l) = libs.into_iter().next() {
            return Some(l);
        }
    }
    None
}

fn version_key(p: &Path) -> Vec<u32> {
    let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
    name.split(|c: char| !c.is_ascii_digit()).filter_map(|s| s.parse().ok()).collect()
}

/// `path` itself if it is a file, else what `library_in` finds in the folder.
fn resolve(path: &Path, library_in: fn(&Path) -> Option<PathBuf>) -> Option<PathBuf> {
    if path.is_file() {
        Some(path.to_path_buf())
    } else if path.is_dir() {
        library_in(path)
    } else {
        None
    }
}

/// The folder of the Python package `package` as `python3` on `PATH` imports it.
fn python_package_dir(package: &str) -> Option<PathBuf> {
    let out = Command::new("python3")
        .args(["-c", &format!("import {package}, os; print(os.path.dirname({package}.__file__))")])
        .stdin(Stdio::null())
        .stderr(Stdio::null())
        .output()
        .ok()?;
    if !out.status.success() {
        return None;
    }
    let s = String::from_utf8_lossy(&out.stdout).trim().to_string();
    (!s.is_empty()).then(|| PathBuf::from(s))
}

/// Python library roots to scan for `*/site-packages/onnxruntime/capi`.
fn python_roots() -> Vec<PathBuf> {
    let mut roots = vec![PathBuf::from("/usr/lib"), PathBuf::from("/usr/local/lib"), PathBuf::from(".venv/lib")];
    if let Some(home) = std::env::var_os("HOME").map(PathBuf::from) {
        roots.push(home.join(".local/lib"));
        if let Ok(vs) = std::fs::read_dir(home.join(".pyenv/versions")) {
            roots.extend(vs.filter_map(|e| e.ok()).map(|e| e.path().join("lib")));
        }
    }
    if let Some(venv) = std::env::var_os("VIRTUAL_ENV").map(PathBuf::from) {
        roots.push(venv.join("lib"));
    }
    roots
}

/// The first `site-packages`/`dist-packages` folder of [`python_roots`] whose `package` folder
/// holds a library that `library_in` finds.
fn scan_site_packages(package: &str, searched: &mut Vec<String>, library_in: fn(&Path) -> Option<PathBuf>) -> Option<PathBuf> {
    for root in python_roots() {
        let Ok(entries) = std::fs::read_dir(&root) else { continue };
        let mut pythons: Vec<PathBuf> = entries
            .filter_map(|e| e.ok())
            .map(|e| e.path())
            .filter(|p| p.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.starts_with("python3")))
            .collect();
        pythons.sort();
        for py in pythons {
            for sp in ["site-packages", "dist-packages"] {
                let dir = py.join(sp).join(package);
                if let Some(l) = library_in(&dir) {
                    return Some(l);
                }
            }
        }
        searched.push(format!("{}/python3*/{{site,dist}}-packages/{package}", root.display()));
    }
    None
}

/// How one runtime's shared library is found: every runtime is searched in the same order
/// (the module doc's), with its own variable, Python package and folder layout.
pub(crate) struct LibrarySearch {
    /// The environment variable naming the library or its folder.
    pub env_var: &'static str,
    /// The Python package that ships it.
    pub package: &'static str,
    /// The package's folder that holds it (for the list of places searched).
    pub package_subdir: &'static str,
    /// The library inside a folder (or its usual subfolders), if any.
    pub library_in: fn(&Path) -> Option<PathBuf>,
}

impl LibrarySearch {
    /// The library: the configured path (which must be right: no silent fallback), else the
    /// environment variable, else `python3`'s package, else the usual `site-packages`. `Err` lists
    /// the places searched. Pure search: loads nothing.
    pub(crate) fn find(&self, configured: Option<&Path>) -> Result<PathBuf, Vec<String>> {
        if let Some(p) = configured {
            return resolve(p, self.library_in).ok_or_else(|| vec![format!("config: {}", p.display())]);
        }
        let mut searched = Vec::new();
        if let Some(p) = std::env::var_os(self.env_var).map(PathBuf::from) {
            if let Some(l) = resolve(&p, self.library_in) {
                return Ok(l);
            }
            searched.push(format!("{}={}", self.env_var, p.display()));
        }
        match python_package_dir(self.package) {
            Some(dir) => {
                if let Some(l) = (self.library_in)(&dir) {
                    return Ok(l);
                }
                searched.push(format!("{}/{} (python3's {} package)", dir.display(), self.package_subdir, self.package));
            }
            None => searched.push(format!("python3 -c 'import {}' (not importable)", self.package)),
        }
        scan_site_packages(self.package, &mut searched, self.library_in).ok_or(searched)
    }
}

const ONNXRUNTIME: LibrarySearch =
    LibrarySearch { env_var: "ORT_DYLIB_PATH", package: "onnxruntime", package_subdir: "capi", library_in: library_in_dir };

/// Find the ONNX Runtime library (see the module doc for the order). Pure search: loads nothing.
pub fn find_onnxruntime(configured: Option<&Path>) -> Result<PathBuf, DetectError> {
    ONNXRUNTIME.find(configured).map_err(|searched| DetectError::OnnxRuntimeMissing { searched })
}

/// Load ONNX Runtime once per process and return the environment sessions are built in.
pub(crate) fn environment(configured: Option<&Path>) -> Result<ort::environment::Environment, DetectError> {
    let mut guard = RUNTIME.lock().map_err(|_| DetectError::OnnxRuntimeLoad {
        path: PathBuf::new(),
        message: "runtime lock poisoned".to_string(),
    })?;
    if let Some((_, env)) = guard.as_ref() {
        if let Some(p) = configured {
            // Still validate an explicit path, so a typo is reported even after a first load.
            find_onnxruntime(Some(p))?;
        }
        return Ok(env.clone());
    }
    let path = find_onnxruntime(configured)?;
    let builder = ort::init_from(&path)
        .map_err(|e| DetectError::OnnxRuntimeLoad { path: path.clone(), message: e.to_string() })?;
    let env = builder
        .with_name("dreamtonav")
        .build()
        .map_err(|e| DetectError::OnnxRuntimeLoad { path: path.clone(), message: e.to_string() })?;
    *guard = Some((path, env.clone()));
    Ok(env)
}

/// The library this process loaded, if any.
pub fn loaded_onnxruntime() -> Option<PathBuf> {
    RUNTIME.lock().ok().and_then(|g| g.as_ref().map(|(p, _)| p.clone()))
}

/// Whether an ONNX Runtime library can be found (for tests that skip without one).
pub fn onnxruntime_available() -> bool {
    loaded_onnxruntime().is_some() || find_onnxruntime(None).is_ok()
}
