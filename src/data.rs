//! Where third-party data is found at run time.
//!
//! An explicit `--data DIR` is the only place searched. Otherwise the search order is
//! `$FACEMIRROR_DATA`, then `../shared/data` beside the current directory or beside this
//! checkout, then `shared/data` below the current directory.

use std::path::{Path, PathBuf};

/// A data file that was not found, with every place that was tried.
#[derive(Debug, thiserror::Error)]
#[error("{name} not found (looked in: {tried}); {hint}")]
pub struct DataNotFound {
    pub name: String,
    pub tried: String,
    pub hint: String,
}

/// The ordered list of data directories to search.
#[derive(Debug, Clone)]
pub struct DataDirs {
    dirs: Vec<PathBuf>,
}

impl DataDirs {
    /// The search path, starting with an explicit `--data` directory if given.
    pub fn new(explicit: Option<&Path>) -> Self {
        let mut dirs = Vec::new();
        if let Some(d) = explicit {
            return DataDirs {
                dirs: vec![d.to_path_buf()],
            };
        }
        if let Some(d) = std::env::var_os("FACEMIRROR_DATA") {
            dirs.push(PathBuf::from(d));
        }
        dirs.push(PathBuf::from("../shared/data"));
        // Beside the checkout the program runs from (target/release/facemirror sits two
        // folders below it): found from the executable, not baked in at build time.
        dirs.extend(beside_executable("shared/data"));
        dirs.push(PathBuf::from("shared/data"));
        DataDirs { dirs }
    }

    /// Finds `relative` (e.g. `candide3/candide3.wfm`) in the first directory holding it.
    pub fn find(&self, relative: &str, hint: &str) -> Result<PathBuf, DataNotFound> {
        for d in &self.dirs {
            let p = d.join(relative);
            if p.is_file() {
                return Ok(p);
            }
        }
        Err(DataNotFound {
            name: relative.to_string(),
            tried: self
                .dirs
                .iter()
                .map(|d| d.display().to_string())
                .collect::<Vec<_>>()
                .join(", "),
            hint: hint.to_string(),
        })
    }

    /// The CANDIDE-3 model file.
    pub fn candide(&self) -> Result<PathBuf, DataNotFound> {
        self.find(
            "candide3/candide3.wfm",
            "pass --data DIR or set FACEMIRROR_DATA to the folder holding candide3/candide3.wfm",
        )
    }
}

/// `rel` under each of the executable's first few ancestor folders (a checkout's
/// `target/release/` binary, its test binaries in `target/release/deps/`, an installed
/// `bin/`): where a file shipped or shared beside the program is found.
pub fn beside_executable(rel: &str) -> Vec<PathBuf> {
    let Ok(exe) = std::env::current_exe() else {
        return Vec::new();
    };
    exe.ancestors()
        .skip(1)
        .take(5)
        .map(|d| d.join(rel))
        .collect()
}
