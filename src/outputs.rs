//! A run's output paths checked together before any work: each one's extension, its
//! folder, what is already there, and that no two outputs — nor an output and an input —
//! are one file.
//!
//! The rules, the same for every output of every command:
//!
//! - a file output names a file whose extension is one its format takes; a folder there
//!   is refused, and so is a folder above it that does not exist or cannot be written;
//! - a device or FIFO is written through, in place and never renamed over, where the
//!   format can be written in one pass (in the output's first format: a device has no
//!   extension); where it cannot (an `.mp4` is finished by seeking back into it, a
//!   `.gltf` is two files) it is refused with that reason;
//! - a FIFO that no program reads is refused (the run would wait for a reader forever);
//! - `-` is standard output where an output offers it, and refused elsewhere;
//! - no output is an input of the run or another output of it (the same file by any
//!   name: links, `./`, `..`);
//! - what is written goes to a temporary beside the target that is renamed into place
//!   only when complete (see [`crate::fileio::AtomicFile`]).

use std::path::{Path, PathBuf};

/// An output of the run that cannot be written as asked.
#[derive(Debug, thiserror::Error)]
#[error("{option} {}: {why}", .path.display())]
pub struct OutputError {
    /// The option that named it (`--out`).
    pub option: String,
    pub path: PathBuf,
    pub why: String,
}

/// How an output takes a device or FIFO.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Special {
    /// Written through in place (the format is written in one pass).
    WriteThrough,
    /// Refused, for this reason.
    Refuse(&'static str),
}

#[derive(Debug, Clone)]
enum Kind {
    File {
        extensions: &'static [&'static str],
        special: Special,
        stdout: bool,
    },
    Folder,
}

#[derive(Debug, Clone)]
struct Planned {
    option: String,
    path: PathBuf,
    kind: Kind,
}

/// The outputs (and inputs) of one run, checked by [`OutputPlan::check`].
///
/// ```
/// use facemirror::outputs::{OutputPlan, Special};
/// let dir = std::env::temp_dir();
/// let mut plan = OutputPlan::default();
/// plan.file("--out", &dir.join("rows.csv"), &[], Special::WriteThrough);
/// plan.file("--gltf", &dir.join("rows.csv"), &["glb", "gltf"], Special::WriteThrough);
/// let e = plan.check().unwrap_err();
/// assert!(e.to_string().contains("use .glb or .gltf"), "{e}");
/// ```
#[derive(Debug, Clone, Default)]
pub struct OutputPlan {
    inputs: Vec<PathBuf>,
    outputs: Vec<Planned>,
}

impl OutputPlan {
    /// A file the run reads: no output may be it.
    pub fn input(&mut self, path: &Path) -> &mut Self {
        self.inputs.push(path.to_path_buf());
        self
    }

    /// A file output of one of `extensions` (any when empty, compared without case).
    pub fn file(
        &mut self,
        option: &str,
        path: &Path,
        extensions: &'static [&'static str],
        special: Special,
    ) -> &mut Self {
        self.push(option, path, extensions, special, false)
    }

    /// A file output that takes `-` for standard output.
    pub fn file_or_stdout(
        &mut self,
        option: &str,
        path: &Path,
        extensions: &'static [&'static str],
    ) -> &mut Self {
        self.push(option, path, extensions, Special::WriteThrough, true)
    }

    fn push(
        &mut self,
        option: &str,
        path: &Path,
        extensions: &'static [&'static str],
        special: Special,
        stdout: bool,
    ) -> &mut Self {
        self.outputs.push(Planned {
            option: option.to_string(),
            path: path.to_path_buf(),
            kind: Kind::File {
                extensions,
                special,
                stdout,
            },
        });
        self
    }

    /// A folder the run writes files into (made if missing).
    pub fn folder(&mut self, option: &str, path: &Path) -> &mut Self {
        self.outputs.push(Planned {
            option: option.to_string(),
            path: path.to_path_buf(),
            kind: Kind::Folder,
        });
        self
    }

    /// Checks every output against the rules of the module docs; the first one broken
    /// is the error. Nothing is created or changed. Keep what it returns until the run
    /// ends: it holds the FIFOs open (see [`CheckedOutputs`]).
    pub fn check(&self) -> Result<CheckedOutputs, OutputError> {
        let mut held = Vec::new();
        let mut seen: Vec<(usize, Identity)> = Vec::new();
        for (i, o) in self.outputs.iter().enumerate() {
            let fail = |why: String| OutputError {
                option: o.option.clone(),
                path: o.path.clone(),
                why,
            };
            if o.path.as_os_str() == "-" {
                match o.kind {
                    Kind::File { stdout: true, .. } => continue,
                    _ => {
                        return Err(fail(
                            "standard output (-) does not take this output; name a file".into(),
                        ))
                    }
                }
            }
            match &o.kind {
                Kind::File {
                    extensions,
                    special,
                    ..
                } => held.extend(check_file(&o.path, extensions, *special).map_err(fail)?),
                Kind::Folder => check_folder(&o.path).map_err(fail)?,
            }
            let mut names = vec![o.path.clone()];
            names.extend(companion(&o.path));
            for name in names {
                let id = Identity::of(&name);
                for input in &self.inputs {
                    if id.same(&Identity::of(input)) {
                        return Err(fail(format!(
                            "it is the input {}; name another file",
                            input.display()
                        )));
                    }
                }
                if let Some((j, _)) = seen.iter().find(|(_, s)| s.same(&id) && !s.shareable()) {
                    let other = &self.outputs[*j];
                    let what = if name == o.path {
                        "it is".to_string()
                    } else {
                        format!("the {} written beside it is", name.display())
                    };
                    return Err(fail(format!(
                        "{what} also the output of {} {}; each output needs its own file",
                        other.option,
                        other.path.display()
                    )));
                }
                seen.push((i, id));
            }
        }
        Ok(CheckedOutputs { _held: held })
    }
}

/// Outputs that passed [`OutputPlan::check`]. A FIFO found to have a reader is held
/// open for writing until this is dropped: closing it would tell the reader the stream
/// has ended before the output is written.
#[derive(Debug)]
#[must_use = "dropping it at once closes the FIFOs the check opened, ending their readers"]
pub struct CheckedOutputs {
    _held: Vec<std::fs::File>,
}

/// The file written beside `path` by its format: a `.gltf`'s buffer (`.bin`), an
/// `.obj`'s materials (`.mtl`).
pub fn companion(path: &Path) -> Option<PathBuf> {
    if has_extension(path, "gltf") {
        Some(path.with_extension("bin"))
    } else if has_extension(path, "obj") {
        Some(path.with_extension("mtl"))
    } else {
        None
    }
}

/// Whether `path` ends in `.ext`, without regard to case.
pub fn has_extension(path: &Path, ext: &str) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case(ext))
}

/// Checks one file output; a FIFO is opened, and the open file returned to be held.
fn check_file(
    path: &Path,
    extensions: &[&str],
    special: Special,
) -> Result<Option<std::fs::File>, String> {
    if path.file_name().is_none() {
        return Err("it names a folder; name a file".into());
    }
    match std::fs::metadata(path) {
        Ok(m) if m.is_dir() => return Err("it is a folder; name a file in it".into()),
        // A device has no extension to choose a format by: the output's first is written.
        Ok(m) if !m.is_file() => {
            return match special {
                Special::Refuse(why) => Err(format!("it is a device or FIFO, and {why}")),
                Special::WriteThrough => check_special_writable(path, &m),
            }
        }
        Ok(_) => {}
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => return Err(format!("it cannot be looked at: {e}")),
    }
    if !extensions.is_empty() && !extensions.iter().any(|e| has_extension(path, e)) {
        let list: Vec<String> = extensions.iter().map(|e| format!(".{e}")).collect();
        let choices = match list.split_last() {
            Some((last, rest)) if !rest.is_empty() => format!("{} or {last}", rest.join(", ")),
            _ => list.join(""),
        };
        return Err(format!(
            "the format is chosen by the extension: use {choices}"
        ));
    }
    // The temporary goes beside the file the path resolves to (a link is kept).
    let target = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf());
    let parent = match target.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    match std::fs::metadata(&parent) {
        Ok(m) if m.is_dir() => probe_writable(&parent).map(|_| None),
        Ok(_) => Err(format!("{} is not a folder", parent.display())),
        Err(_) => Err(format!(
            "its folder {} does not exist (make it first)",
            parent.display()
        )),
    }
}

fn check_folder(path: &Path) -> Result<(), String> {
    match std::fs::metadata(path) {
        Ok(m) if m.is_dir() => probe_writable(path),
        Ok(_) => Err("it is a file, not a folder".into()),
        Err(_) => {
            // It will be made: the nearest folder above that exists must be writable.
            let mut above = path.parent();
            while let Some(p) = above {
                let p = if p.as_os_str().is_empty() {
                    Path::new(".")
                } else {
                    p
                };
                match std::fs::metadata(p) {
                    Ok(m) if m.is_dir() => return probe_writable(p),
                    Ok(_) => return Err(format!("{} is a file, not a folder", p.display())),
                    Err(_) => above = p.parent(),
                }
            }
            Ok(())
        }
    }
}

/// A folder is writable when a file can be made in it (permissions alone do not say:
/// a read-only mount, root).
fn probe_writable(folder: &Path) -> Result<(), String> {
    let probe = folder.join(crate::fileio::unique_name(".facemirror-probe", ""));
    match std::fs::File::create_new(&probe) {
        Ok(_) => {
            let _ = std::fs::remove_file(&probe);
            Ok(())
        }
        // An existing folder that cannot take a file: a read-only mount, or a kernel
        // folder such as /proc (which answers "no such file").
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Err(format!(
            "its folder {} is not writable: no file can be made in it",
            folder.display()
        )),
        Err(e) => Err(format!(
            "its folder {} is not writable: {e}",
            folder.display()
        )),
    }
}

fn check_special_writable(
    path: &Path,
    meta: &std::fs::Metadata,
) -> Result<Option<std::fs::File>, String> {
    use std::os::unix::fs::FileTypeExt;
    if meta.file_type().is_socket() {
        return Err("it is a socket, not a file".into());
    }
    // Without a reader a plain open of a FIFO would wait forever.
    let f = crate::fileio::open_special(path).map_err(|e| match e.kind() {
        std::io::ErrorKind::Other => e.to_string(),
        _ => format!("it cannot be written: {e}"),
    })?;
    Ok(meta.file_type().is_fifo().then_some(f))
}

/// What makes two paths one file: the device and inode of one that exists, else the
/// absolute path with its folder resolved.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Identity {
    Existing {
        dev: u64,
        ino: u64,
        char_device: bool,
    },
    New(PathBuf),
}

impl Identity {
    fn of(path: &Path) -> Identity {
        use std::os::unix::fs::{FileTypeExt, MetadataExt};
        if let Ok(m) = std::fs::metadata(path) {
            return Identity::Existing {
                dev: m.dev(),
                ino: m.ino(),
                char_device: m.file_type().is_char_device(),
            };
        }
        let name = path.file_name().map(PathBuf::from).unwrap_or_default();
        let parent = match path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p,
            _ => Path::new("."),
        };
        let parent = std::fs::canonicalize(parent).unwrap_or_else(|_| parent.to_path_buf());
        Identity::New(parent.join(name))
    }

    fn same(&self, other: &Identity) -> bool {
        match (self, other) {
            (
                Identity::Existing { dev, ino, .. },
                Identity::Existing {
                    dev: d2, ino: i2, ..
                },
            ) => dev == d2 && ino == i2,
            (Identity::New(a), Identity::New(b)) => a == b,
            _ => false,
        }
    }

    /// A character device (`/dev/null`, a terminal) may take more than one output.
    fn shareable(&self) -> bool {
        matches!(
            self,
            Identity::Existing {
                char_device: true,
                ..
            }
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("fm-outputs-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn why(plan: &OutputPlan) -> String {
        plan.check().unwrap_err().to_string()
    }

    #[test]
    fn the_same_file_by_two_names_is_one_output() {
        let d = scratch("same");
        let a = d.join("x.glb");
        let b = d.join("sub/../x.glb");
        std::fs::create_dir_all(d.join("sub")).unwrap();
        let mut plan = OutputPlan::default();
        plan.file("--out", &a, &[], Special::WriteThrough).file(
            "--gltf",
            &b,
            &["glb"],
            Special::WriteThrough,
        );
        assert!(
            why(&plan).contains("also the output of --out"),
            "{}",
            why(&plan)
        );
        // A hard link to an existing file is the same file too.
        std::fs::write(&a, "x").unwrap();
        std::fs::hard_link(&a, d.join("y.glb")).unwrap();
        let mut plan = OutputPlan::default();
        plan.file("--out", &a, &[], Special::WriteThrough).file(
            "--gltf",
            &d.join("y.glb"),
            &["glb"],
            Special::WriteThrough,
        );
        assert!(why(&plan).contains("also the output"));
        // A .gltf's buffer counts.
        let mut plan = OutputPlan::default();
        plan.file("--out", &d.join("h.bin"), &[], Special::WriteThrough)
            .file(
                "--gltf",
                &d.join("h.gltf"),
                &["gltf"],
                Special::WriteThrough,
            );
        assert!(why(&plan).contains("written beside it"), "{}", why(&plan));
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn outputs_apart_from_each_other_and_the_input_pass() {
        let d = scratch("apart");
        let input = d.join("in.mp4");
        std::fs::write(&input, "v").unwrap();
        let mut plan = OutputPlan::default();
        plan.input(&input)
            .file_or_stdout("--out", Path::new("-"), &[])
            .file(
                "--render-video",
                &d.join("out.mp4"),
                &["mp4"],
                Special::WriteThrough,
            )
            .file("--gltf", Path::new("/dev/null"), &[], Special::WriteThrough)
            .file("--obj", Path::new("/dev/null"), &[], Special::WriteThrough)
            .folder("--screenshots", &d.join("shots/a"));
        let _held = plan.check().unwrap();
        plan.file("--again", &input, &[], Special::WriteThrough);
        assert!(why(&plan).contains("it is the input"), "{}", why(&plan));
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn folders_devices_and_missing_folders_are_named() {
        let d = scratch("kinds");
        let mut plan = OutputPlan::default();
        plan.file("--out", &d, &[], Special::WriteThrough);
        assert!(why(&plan).contains("it is a folder"));
        let mut plan = OutputPlan::default();
        plan.file(
            "--render-video",
            &d.join("v.avi"),
            &["mp4"],
            Special::WriteThrough,
        );
        assert!(why(&plan).contains("use .mp4"));
        let mut plan = OutputPlan::default();
        plan.file(
            "--render-video",
            Path::new("/dev/null"),
            &[],
            Special::Refuse("an .mp4 needs a regular file"),
        );
        assert!(why(&plan).contains("device or FIFO, and an .mp4"));
        let mut plan = OutputPlan::default();
        plan.file(
            "--out",
            &d.join("no/such/x.csv"),
            &[],
            Special::WriteThrough,
        );
        assert!(why(&plan).contains("does not exist"), "{}", why(&plan));
        let mut plan = OutputPlan::default();
        plan.file("--gltf", Path::new("-"), &[], Special::WriteThrough);
        assert!(why(&plan).contains("standard output (-)"));
        std::fs::write(d.join("f"), "").unwrap();
        let mut plan = OutputPlan::default();
        plan.folder("--screenshots", &d.join("f"));
        assert!(why(&plan).contains("not a folder"));
        let fifo = d.join("fifo");
        let c = std::ffi::CString::new(fifo.as_os_str().as_encoded_bytes()).unwrap();
        assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
        let mut plan = OutputPlan::default();
        plan.file("--out", &fifo, &[], Special::WriteThrough);
        assert!(
            why(&plan).contains("no program is reading"),
            "{}",
            why(&plan)
        );
        assert_eq!(std::fs::read_dir(&d).unwrap().count(), 2, "no probe left");
        let _ = std::fs::remove_dir_all(&d);
    }
}
