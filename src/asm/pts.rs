//! iBUG `.pts` landmark files: `version: 1`, `n_points: N`, `{`, N lines `x y`, `}`.
//! Coordinates on disk are 1-based (the top-left pixel's centre is (1, 1)); in memory
//! they are 0-based pixel centres, so reading subtracts 1 and writing adds it back.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Why a `.pts` file could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum PtsError {
    #[error("{path}: cannot read: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}:{line}: {message}")]
    Format {
        path: PathBuf,
        line: usize,
        message: String,
    },
}

/// Parses the text of a `.pts` file into 0-based points; `path` names it in errors.
///
/// ```
/// let pts = facemirror::asm::parse_pts("version: 1\nn_points:  2\n{\n1 1\n10.5 20\n}\n", "a.pts".as_ref()).unwrap();
/// assert_eq!(pts, vec![[0.0, 0.0], [9.5, 19.0]]);
/// ```
pub fn parse_pts(text: &str, path: &Path) -> Result<Vec<[f64; 2]>, PtsError> {
    let err = |line: usize, message: String| PtsError::Format {
        path: path.to_path_buf(),
        line,
        message,
    };
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty());
    let mut expected: Option<usize> = None;
    let mut open_line = 0;
    // Header: `key: value` lines up to the opening brace.
    for (n, l) in lines.by_ref() {
        if l == "{" {
            open_line = n;
            break;
        }
        let mut words = l.split_whitespace();
        match (words.next(), words.next(), words.next()) {
            (Some("version:"), Some(_), None) => {}
            (Some("n_points:"), Some(v), None) => {
                let k: usize = v
                    .parse()
                    .map_err(|_| err(n, format!("`{v}` is not a point count")))?;
                if k == 0 || k > 100_000 {
                    return Err(err(n, format!("a point count of {k} is out of range")));
                }
                expected = Some(k);
            }
            _ => {
                return Err(err(
                    n,
                    format!("expected `version:`, `n_points:` or `{{`, found `{l}`"),
                ))
            }
        }
    }
    if open_line == 0 {
        return Err(err(
            text.lines().count().max(1),
            "the file ends before `{`".into(),
        ));
    }
    let expected =
        expected.ok_or_else(|| err(open_line, "`n_points:` is missing before `{`".into()))?;
    let mut points = Vec::with_capacity(expected);
    let mut closed = false;
    for (n, l) in lines.by_ref() {
        if l == "}" {
            closed = true;
            break;
        }
        let v: Vec<&str> = l.split_whitespace().collect();
        let [xs, ys] = v.as_slice() else {
            return Err(err(n, format!("expected `x y`, found `{l}`")));
        };
        let parse = |s: &str| s.parse::<f64>().ok().filter(|v| v.is_finite());
        match (parse(xs), parse(ys)) {
            (Some(x), Some(y)) => points.push([x - 1.0, y - 1.0]),
            _ => return Err(err(n, format!("`{l}` is not a pair of numbers"))),
        }
    }
    let last = text.lines().count().max(1);
    if !closed {
        return Err(err(last, "the file ends before `}`".into()));
    }
    if points.len() != expected {
        return Err(err(
            last,
            format!("`n_points:` says {expected}, the file has {}", points.len()),
        ));
    }
    if let Some((n, l)) = lines.next() {
        return Err(err(n, format!("unexpected `{l}` after `}}`")));
    }
    Ok(points)
}

/// Reads a `.pts` file.
pub fn read_pts(path: &Path) -> Result<Vec<[f64; 2]>, PtsError> {
    let text = crate::fileio::read_text(path, crate::fileio::MAX_TEXT_BYTES).map_err(|source| {
        PtsError::Io {
            path: path.to_path_buf(),
            source,
        }
    })?;
    parse_pts(&text, path)
}

/// The `.pts` text of 0-based points (written 1-based, three decimals).
pub fn format_pts(points: &[[f64; 2]]) -> String {
    let mut s = format!("version: 1\nn_points:  {}\n{{\n", points.len());
    for p in points {
        let _ = writeln!(s, "{:.3} {:.3}", p[0] + 1.0, p[1] + 1.0);
    }
    s.push_str("}\n");
    s
}

/// Writes a `.pts` file.
pub fn write_pts(path: &Path, points: &[[f64; 2]]) -> Result<(), PtsError> {
    crate::fileio::write_atomic(path, format_pts(points).as_bytes()).map_err(|source| {
        PtsError::Io {
            path: path.to_path_buf(),
            source,
        }
    })
}
