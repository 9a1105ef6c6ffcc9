//! A scratch directory for one test under the system's temporary folder:
//! removed when the test passes, kept (and its path printed) when it fails,
//! so a test run leaves nothing behind but the evidence of a failure.

#![allow(dead_code)] // each test crate uses what it needs

use std::ops::Deref;
use std::path::{Path, PathBuf};

/// `eecpp-<name>-<pid>` under the temporary folder; derefs to its path.
#[derive(Debug)]
pub struct TestDir(PathBuf);

impl TestDir {
    /// A fresh, existing, empty directory (a left-over one is removed first).
    pub fn new(name: &str) -> Self {
        let d = Self::absent(name);
        std::fs::create_dir_all(&d.0).expect("a temporary directory");
        d
    }

    /// The path only, nothing there yet (for code that must create it itself).
    pub fn absent(name: &str) -> Self {
        let d = std::env::temp_dir().join(format!("eecpp-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        TestDir(d)
    }
}

impl Deref for TestDir {
    type Target = PathBuf;
    fn deref(&self) -> &PathBuf {
        &self.0
    }
}

impl AsRef<Path> for TestDir {
    fn as_ref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<std::ffi::OsStr> for TestDir {
    fn as_ref(&self) -> &std::ffi::OsStr {
        self.0.as_os_str()
    }
}

impl Drop for TestDir {
    fn drop(&mut self) {
        if std::thread::panicking() {
            eprintln!("kept for the failed test: {}", self.0.display());
        } else {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

/// One file written in its own [`TestDir`]; derefs to the file's path.
#[derive(Debug)]
pub struct TestFile {
    path: PathBuf,
    _dir: TestDir,
}

impl TestFile {
    /// `text` written to `file` in a fresh directory named `dir_name`.
    pub fn new(dir_name: &str, file: &str, text: &str) -> Self {
        Self::in_dir(TestDir::new(dir_name), file, text)
    }

    /// `text` written to `file` in `dir`, which goes with it.
    pub fn in_dir(dir: TestDir, file: &str, text: &str) -> Self {
        let path = dir.join(file);
        std::fs::write(&path, text).expect("a temporary file");
        TestFile { path, _dir: dir }
    }
}

impl Deref for TestFile {
    type Target = PathBuf;
    fn deref(&self) -> &PathBuf {
        &self.path
    }
}

impl AsRef<std::ffi::OsStr> for TestFile {
    fn as_ref(&self) -> &std::ffi::OsStr {
        self.path.as_os_str()
    }
}
