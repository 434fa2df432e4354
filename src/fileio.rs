//! Files in and out: only regular files are read, within a size cap; files are written
//! whole or not at all (to a temporary name, renamed into place); standard output whose
//! failures are errors.
//!
//! A FIFO given where a file is expected would block the reader forever, and `/dev/zero`
//! would be read until memory runs out, so readers check the file's kind and bound what
//! they read. A write that fails half-way leaves the old file (or none), never a
//! truncated one.

use std::fs::File;
use std::io::{self, Read, Write};
use std::path::{Path, PathBuf};

/// The most a text input (cascade XML, params JSON, OBJ, .pts, .wfm, CSV) may hold.
pub const MAX_TEXT_BYTES: u64 = 256 << 20;
/// The most an image or model file may hold.
pub const MAX_BINARY_BYTES: u64 = 512 << 20;

/// Checks that `path` is a regular file of at most `limit` bytes (following links).
pub fn check_regular(path: &Path, limit: u64) -> io::Result<u64> {
    let meta = std::fs::metadata(path)?;
    if meta.is_dir() {
        return Err(io::Error::other("it is a folder, not a file"));
    }
    if !meta.is_file() {
        return Err(io::Error::other(
            "it is not a regular file (a device, FIFO or socket)",
        ));
    }
    if meta.len() > limit {
        return Err(io::Error::other(format!(
            "it is {} MB, more than the {} MB this reader takes",
            meta.len() >> 20,
            limit >> 20
        )));
    }
    Ok(meta.len())
}

/// Reads a regular file of at most `limit` bytes.
pub fn read_bytes(path: &Path, limit: u64) -> io::Result<Vec<u8>> {
    let len = check_regular(path, limit)?;
    let mut bytes = Vec::with_capacity(len as usize);
    // `take` keeps the bound even if the file grows after the check.
    File::open(path)?.take(limit + 1).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > limit {
        return Err(io::Error::other("it grew past the size limit while read"));
    }
    Ok(bytes)
}

/// Reads a regular UTF-8 text file of at most `limit` bytes.
pub fn read_text(path: &Path, limit: u64) -> io::Result<String> {
    String::from_utf8(read_bytes(path, limit)?)
        .map_err(|_| io::Error::new(io::ErrorKind::InvalidData, "it is not UTF-8 text"))
}

/// A file written under a temporary name beside its destination and renamed into place
/// by [`AtomicFile::commit`]; dropped uncommitted, the temporary is removed.
pub struct AtomicFile {
    path: PathBuf,
    temp: PathBuf,
    file: Option<io::BufWriter<File>>,
}

impl AtomicFile {
    /// Starts the file; a `path` that is a device or FIFO is refused (see [`write_atomic`]
    /// for writing one).
    pub fn create(path: &Path) -> io::Result<AtomicFile> {
        if is_special(path) {
            return Err(io::Error::other(
                "it is a device or FIFO, not a file that can be replaced",
            ));
        }
        let path = resolve_link(path);
        let temp = temporary_beside(&path)?;
        let file = File::create_new(&temp)?;
        Ok(AtomicFile {
            path,
            temp,
            file: Some(io::BufWriter::new(file)),
        })
    }

    /// Flushes, syncs and renames the file into place; on failure the temporary is
    /// removed and the target left as it was.
    pub fn commit(mut self) -> io::Result<()> {
        let file = self.file.take().expect("not yet committed");
        let done = file
            .into_inner()
            .map_err(|e| e.into_error())
            .and_then(|f| f.sync_all())
            .and_then(|_| replace_regular(&self.temp, &self.path));
        if done.is_err() {
            let _ = std::fs::remove_file(&self.temp);
        }
        done
    }
}

/// An output file written as the outputs' rules say (`src/outputs.rs`): a regular file (or
/// none) through an [`AtomicFile`], a device or FIFO written through in place.
pub enum OutputFile {
    Replace(AtomicFile),
    Through(io::BufWriter<File>),
}

impl OutputFile {
    pub fn create(path: &Path) -> io::Result<OutputFile> {
        if is_special(path) {
            Ok(OutputFile::Through(io::BufWriter::new(open_special(path)?)))
        } else {
            Ok(OutputFile::Replace(AtomicFile::create(path)?))
        }
    }

    /// Finishes the file: renamed into place, or flushed through.
    pub fn commit(self) -> io::Result<()> {
        match self {
            OutputFile::Replace(f) => f.commit(),
            OutputFile::Through(mut f) => f.flush(),
        }
    }
}

impl Write for OutputFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        match self {
            OutputFile::Replace(f) => f.write(buf),
            OutputFile::Through(f) => f.write(buf),
        }
    }
    fn flush(&mut self) -> io::Result<()> {
        match self {
            OutputFile::Replace(f) => f.flush(),
            OutputFile::Through(f) => f.flush(),
        }
    }
}

/// A name no other run or file shares: `PREFIX.<pid>-<random>SUFFIX`.
pub fn unique_name(prefix: &str, suffix: &str) -> String {
    use std::hash::BuildHasher;
    // Each RandomState is seeded afresh, so this differs between calls and processes.
    let random = std::collections::hash_map::RandomState::new()
        .hash_one(std::time::SystemTime::now()) as u32;
    format!("{prefix}.{}-{random:08x}{suffix}", std::process::id())
}

/// Where a file for `path` is written before it is complete: a hidden name beside it,
/// with the process id and a random part (two runs writing one target do not share it),
/// ending in `.partial`.
pub fn temporary_beside(path: &Path) -> io::Result<PathBuf> {
    let name = path
        .file_name()
        .ok_or_else(|| io::Error::other("the path names no file"))?;
    Ok(path.with_file_name(unique_name(
        &format!(".{}", name.to_string_lossy()),
        ".partial",
    )))
}

/// The file a link points to (written through, so the link stays a link); other paths
/// as they are.
pub fn resolve_link(path: &Path) -> PathBuf {
    match std::fs::symlink_metadata(path) {
        Ok(m) if m.file_type().is_symlink() => {
            std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf())
        }
        _ => path.to_path_buf(),
    }
}

/// Renames the complete `temp` onto `target`, which must be absent or a regular file (a
/// folder or a device that appeared since the run began is not replaced).
pub fn replace_regular(temp: &Path, target: &Path) -> io::Result<()> {
    if let Ok(m) = std::fs::symlink_metadata(target) {
        if m.is_dir() {
            return Err(io::Error::other("it is a folder now; nothing was replaced"));
        }
        if !m.is_file() && !m.file_type().is_symlink() {
            return Err(io::Error::other(
                "it is a device or FIFO now; nothing was replaced",
            ));
        }
    }
    std::fs::rename(temp, target)
}

/// Opens a device or FIFO for writing in place; a FIFO that nobody reads is an error,
/// not a wait without end.
pub fn open_special(path: &Path) -> io::Result<File> {
    use std::os::unix::fs::OpenOptionsExt;
    use std::os::unix::io::AsRawFd;
    let f = File::options()
        .write(true)
        .custom_flags(libc::O_NONBLOCK)
        .open(path)
        .map_err(|e| match e.raw_os_error() {
            Some(libc::ENXIO) => io::Error::other("it is a FIFO that no program is reading"),
            _ => e,
        })?;
    // Blocking again: a reader that is slow is waited for.
    // SAFETY: fcntl on a descriptor this function owns, with flags it read from it.
    unsafe {
        let flags = libc::fcntl(f.as_raw_fd(), libc::F_GETFL);
        if flags >= 0 {
            libc::fcntl(f.as_raw_fd(), libc::F_SETFL, flags & !libc::O_NONBLOCK);
        }
    }
    Ok(f)
}

impl Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.file.as_mut().expect("not yet committed").write(buf)
    }
    fn flush(&mut self) -> io::Result<()> {
        self.file.as_mut().expect("not yet committed").flush()
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if self.file.take().is_some() {
            let _ = std::fs::remove_file(&self.temp);
        }
    }
}

/// Writes `bytes` to `path` whole or not at all. A destination that exists and is not a
/// regular file (a device such as `/dev/stdout`, a FIFO) is written in place: renaming over
/// it would replace the device.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> io::Result<()> {
    let mut f = OutputFile::create(path)?;
    f.write_all(bytes)?;
    f.commit()
}

/// True when `path` exists and is not a regular file (nor a folder).
pub fn is_special(path: &Path) -> bool {
    std::fs::metadata(path).is_ok_and(|m| !m.is_file() && !m.is_dir())
}

/// The image format an output path asks for, by its extension (PNG or JPEG; PNG for a
/// device or FIFO, which has none).
pub fn image_format(path: &Path) -> io::Result<image::ImageFormat> {
    if is_special(path) {
        return Ok(image::ImageFormat::Png);
    }
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase());
    match ext.as_deref() {
        Some("png") => Ok(image::ImageFormat::Png),
        Some("jpg" | "jpeg") => Ok(image::ImageFormat::Jpeg),
        _ => Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            "the image format is chosen by the extension: use .png or .jpg",
        )),
    }
}

/// Encodes an image by its path's extension and writes it whole or not at all (JPEG
/// drops the alpha channel).
pub fn save_image(image: &image::DynamicImage, path: &Path) -> io::Result<()> {
    let format = image_format(path)?;
    let mut bytes = Vec::new();
    let cursor = &mut io::Cursor::new(&mut bytes);
    let encoded = match format {
        image::ImageFormat::Jpeg => {
            image::DynamicImage::ImageRgb8(image.to_rgb8()).write_to(cursor, format)
        }
        _ => image.write_to(cursor, format),
    };
    encoded.map_err(|e| io::Error::other(e.to_string()))?;
    write_atomic(path, &bytes)
}

/// An error and its causes on one line, each said once: a message that already quotes its
/// cause (as many of the libraries' do) is not followed by it again.
///
/// ```
/// use facemirror::fileio::error_line;
/// #[derive(Debug, thiserror::Error)]
/// #[error("a.png: cannot read the image")]
/// struct Outer(#[source] std::io::Error);
/// let e = Outer(std::io::Error::other("it is a folder, not a file"));
/// assert_eq!(error_line(&e), "a.png: cannot read the image: it is a folder, not a file");
/// ```
pub fn error_line(err: &(dyn std::error::Error + 'static)) -> String {
    let mut line = String::new();
    let mut cur = Some(err);
    while let Some(e) = cur {
        let text = e.to_string();
        if !line.contains(&text) {
            if !line.is_empty() {
                line.push_str(": ");
            }
            line.push_str(&text);
        }
        cur = e.source();
    }
    line.replace('\n', " ")
}

/// A command's output file could not be written.
#[derive(Debug, thiserror::Error)]
#[error("{path}: cannot write")]
pub struct WriteError {
    pub path: PathBuf,
    #[source]
    pub source: io::Error,
}

/// A folder for a command's outputs could not be made.
#[derive(Debug, thiserror::Error)]
#[error("{path}: cannot create the folder")]
pub struct CreateFolderError {
    pub path: PathBuf,
    #[source]
    pub source: io::Error,
}

/// Creates `path` and the folders above it, naming `path` if that fails.
pub fn create_folder(path: &Path) -> Result<(), CreateFolderError> {
    std::fs::create_dir_all(path).map_err(|source| CreateFolderError {
        path: path.to_path_buf(),
        source,
    })
}

/// A drawing (an input image with what was found on it) could not be written.
#[derive(Debug, thiserror::Error)]
#[error("{path}: cannot write the drawing")]
pub struct DrawingError {
    pub path: PathBuf,
    #[source]
    pub source: io::Error,
}

/// Saves a drawing as [`save_image`] does, naming the file if that fails.
pub fn save_drawing(image: &image::DynamicImage, path: &Path) -> Result<(), DrawingError> {
    save_image(image, path).map_err(|source| DrawingError {
        path: path.to_path_buf(),
        source,
    })
}

/// A command over many inputs (images, faces, frames) that could not process some of
/// them: it still wrote everything it could, and ends with this error (exit status 1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("{failed} of {total} {what} could not be processed")]
pub struct SomeFailed {
    pub failed: usize,
    pub total: usize,
    /// What the inputs are, in the plural ("images", "faces", "frames").
    pub what: &'static str,
}

/// A write to standard output failed ([`is_closed_pipe`] tells a reader that went away).
#[derive(Debug, thiserror::Error)]
#[error("cannot write to standard output")]
pub struct StdoutError(#[source] pub io::Error);

/// `println!` that reports a failed write instead of panicking: expands to a
/// `Result<(), StdoutError>` (see [`print_line`]).
#[macro_export]
macro_rules! say {
    ($($arg:tt)*) => {
        $crate::fileio::print_line(&format!($($arg)*))
    };
}

/// Writes one line to standard output and flushes it (so a reader sees each result as
/// it comes, and a failure shows at the line that failed).
pub fn print_line(line: &str) -> Result<(), StdoutError> {
    let mut out = io::stdout().lock();
    out.write_all(line.as_bytes())
        .and_then(|_| out.write_all(b"\n"))
        .and_then(|_| out.flush())
        .map_err(StdoutError)
}

/// True when `err` or one of its causes is a closed pipe: the reader of our output went
/// away (`| head -1`), which ends a command quietly and successfully.
pub fn is_closed_pipe(err: &(dyn std::error::Error + 'static)) -> bool {
    let mut cur = Some(err);
    while let Some(e) = cur {
        if let Some(io) = e.downcast_ref::<io::Error>() {
            if io.kind() == io::ErrorKind::BrokenPipe {
                return true;
            }
        }
        cur = e.source();
    }
    false
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn readers_refuse_what_is_not_a_regular_file_or_too_large() {
        let dir = std::env::temp_dir().join(format!("fm-fileio-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let e = read_bytes(Path::new("/dev/zero"), 1 << 20).unwrap_err();
        assert!(e.to_string().contains("not a regular file"), "{e}");
        let e = read_bytes(&dir, 1 << 20).unwrap_err();
        assert!(e.to_string().contains("folder"), "{e}");
        let f = dir.join("big.txt");
        std::fs::write(&f, vec![b'a'; 3 << 20]).unwrap();
        let e = read_text(&f, 2 << 20).unwrap_err();
        assert!(e.to_string().contains("more than the 2 MB"), "{e}");
        assert_eq!(read_text(&f, 4 << 20).unwrap().len(), 3 << 20);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn an_uncommitted_file_leaves_nothing_and_a_committed_one_replaces_the_old() {
        let dir = std::env::temp_dir().join(format!("fm-atomic-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("out.csv");
        std::fs::write(&p, "old").unwrap();
        {
            let mut f = AtomicFile::create(&p).unwrap();
            f.write_all(b"half").unwrap();
        }
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "old");
        assert_eq!(
            std::fs::read_dir(&dir).unwrap().count(),
            1,
            "no temporary left"
        );
        write_atomic(&p, b"new").unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "new");
        let img = image::DynamicImage::ImageRgba8(image::RgbaImage::new(2, 2));
        let e = save_image(&img, &dir.join("x")).unwrap_err();
        assert!(e.to_string().contains(".png or .jpg"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_closed_pipe_is_told_from_other_write_errors() {
        let pipe = StdoutError(io::Error::from(io::ErrorKind::BrokenPipe));
        assert!(is_closed_pipe(&pipe));
        let full = StdoutError(io::Error::from_raw_os_error(28));
        assert!(!is_closed_pipe(&full));
    }
}
