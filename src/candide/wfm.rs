//! Parser for Ahlberg's `.wfm` wireframe format (CANDIDE-3 report, appendix D).
//!
//! The format is line based: `#` lines are comments that open sections (`# VERTEX LIST:`)
//! or name units (`# Jaw drop`), every other line holds numbers. Two dialects exist for
//! the parameter and texture sections, and both are accepted:
//!
//! * the report's: a count, then `index value` (parameters) or `vertex u v` (texture)
//!   lines, then an optional texture file name;
//! * the distributed `candide3.wfm`'s: one value line per unit, and one `u v` line per
//!   vertex with no count.

use std::path::{Path, PathBuf};

use glam::{Vec2, Vec3};

use super::{CandideModel, Unit};

/// Why a `.wfm` file could not be read. Every variant that concerns content carries the
/// 1-based line number where the problem was seen.
#[derive(Debug, thiserror::Error)]
pub enum WfmError {
    #[error("{path}: cannot read: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}:{line}: {message}")]
    Syntax {
        path: PathBuf,
        line: usize,
        message: String,
    },
}

/// One non-empty line of the file with its 1-based number.
struct Line<'a> {
    number: usize,
    text: &'a str,
}

impl Line<'_> {
    fn is_comment(&self) -> bool {
        self.text.starts_with('#')
    }

    fn comment_text(&self) -> &str {
        self.text.trim_start_matches('#').trim()
    }

    fn tokens(&self) -> Vec<&str> {
        self.text.split_whitespace().collect()
    }
}

struct Cursor<'a> {
    path: &'a Path,
    lines: Vec<Line<'a>>,
    pos: usize,
    last_line: usize,
}

impl<'a> Cursor<'a> {
    fn new(path: &'a Path, text: &'a str) -> Self {
        let lines: Vec<Line> = text
            .lines()
            .enumerate()
            .map(|(i, l)| Line {
                number: i + 1,
                text: l.trim(),
            })
            .filter(|l| !l.text.is_empty())
            .collect();
        let last_line = text.lines().count().max(1);
        Cursor {
            path,
            lines,
            pos: 0,
            last_line,
        }
    }

    fn error(&self, line: usize, message: impl Into<String>) -> WfmError {
        WfmError::Syntax {
            path: self.path.to_path_buf(),
            line,
            message: message.into(),
        }
    }

    /// The line number to blame when the file ends early.
    fn eof_line(&self) -> usize {
        self.lines.last().map_or(self.last_line, |l| l.number)
    }

    fn peek(&self) -> Option<&Line<'a>> {
        self.lines.get(self.pos)
    }

    fn next_line(&mut self, what: &str) -> Result<&Line<'a>, WfmError> {
        match self.lines.get(self.pos) {
            Some(_) => {
                self.pos += 1;
                Ok(&self.lines[self.pos - 1])
            }
            None => Err(self.error(
                self.eof_line(),
                format!("file ends where {what} was expected"),
            )),
        }
    }

    /// Skips comment lines and returns the text of the first one skipped, if any.
    fn skip_comments(&mut self) -> Option<String> {
        let mut first = None;
        while let Some(l) = self.peek() {
            if !l.is_comment() {
                break;
            }
            if first.is_none() {
                first = Some(l.comment_text().to_string());
            }
            self.pos += 1;
        }
        first
    }

    /// Skips comments until the section header containing `name`; the header must come
    /// before any number line.
    fn expect_section(&mut self, name: &str) -> Result<(), WfmError> {
        while let Some(l) = self.peek() {
            if !l.is_comment() {
                return Err(self.error(
                    l.number,
                    format!(
                        "expected the section header `# {name}:`, found `{}`",
                        l.text
                    ),
                ));
            }
            let found = l.comment_text().to_ascii_uppercase().starts_with(name);
            self.pos += 1;
            if found {
                return Ok(());
            }
        }
        Err(self.error(
            self.eof_line(),
            format!("file ends before the section `# {name}:`"),
        ))
    }

    fn numbers<T: std::str::FromStr>(
        &mut self,
        n: usize,
        what: &str,
    ) -> Result<(usize, Vec<T>), WfmError> {
        let line = self.next_line(what)?;
        let number = line.number;
        if line.is_comment() {
            let text = line.text.to_string();
            return Err(self.error(
                number,
                format!("expected {what}, found the comment `{text}`"),
            ));
        }
        let tokens: Vec<String> = line.tokens().into_iter().map(str::to_owned).collect();
        if tokens.len() != n {
            let count = tokens.len();
            return Err(self.error(
                number,
                format!("expected {what} ({n} numbers), found {count}"),
            ));
        }
        let mut values = Vec::with_capacity(n);
        for t in &tokens {
            match t.parse::<T>() {
                Ok(v) => values.push(v),
                Err(_) => {
                    return Err(self.error(number, format!("`{t}` is not a valid number in {what}")))
                }
            }
        }
        Ok((number, values))
    }

    fn count(&mut self, what: &str) -> Result<(usize, usize), WfmError> {
        let (line, v) = self.numbers::<usize>(1, what)?;
        // Guards the allocations below against absurd counts in a mangled file.
        if v[0] > self.lines.len() {
            return Err(self.error(
                line,
                format!("{what} is {}, more than the file has lines", v[0]),
            ));
        }
        Ok((line, v[0]))
    }

    fn float3(&mut self, what: &str) -> Result<(usize, Vec3), WfmError> {
        let (line, v) = self.numbers::<f32>(3, what)?;
        if v.iter().any(|x| !x.is_finite()) {
            return Err(self.error(line, format!("{what} is not finite")));
        }
        Ok((line, Vec3::new(v[0], v[1], v[2])))
    }

    /// The number lines up to the next comment, as token lists.
    fn block(&mut self) -> Vec<(usize, Vec<&'a str>)> {
        let mut out = Vec::new();
        while let Some(l) = self.lines.get(self.pos) {
            if l.is_comment() {
                break;
            }
            out.push((l.number, l.text.split_whitespace().collect()));
            self.pos += 1;
        }
        out
    }
}

/// Reads a `.wfm` file from disk.
pub fn read_wfm(path: &Path) -> Result<CandideModel, WfmError> {
    let text = crate::fileio::read_text(path, crate::fileio::MAX_TEXT_BYTES).map_err(|source| {
        WfmError::Io {
            path: path.to_path_buf(),
            source,
        }
    })?;
    parse_wfm(&text, path)
}

/// Parses the text of a `.wfm` file; `path` is only used in error messages.
pub fn parse_wfm(text: &str, path: &Path) -> Result<CandideModel, WfmError> {
    let mut c = Cursor::new(path, text);

    c.expect_section("VERTEX LIST")?;
    let (_, nv) = c.count("the vertex count")?;
    let mut vertices = Vec::with_capacity(nv);
    for _ in 0..nv {
        vertices.push(c.float3("a vertex `x y z`")?.1);
    }

    c.expect_section("FACE LIST")?;
    let (_, nf) = c.count("the face count")?;
    let mut faces = Vec::with_capacity(nf);
    for _ in 0..nf {
        let (line, f) = c.numbers::<u32>(3, "a face `v0 v1 v2`")?;
        if let Some(bad) = f.iter().find(|&&i| i as usize >= nv) {
            return Err(c.error(
                line,
                format!("face vertex {bad} is out of range (the model has {nv} vertices)"),
            ));
        }
        if f[0] == f[1] || f[1] == f[2] || f[0] == f[2] {
            return Err(c.error(line, "face repeats a vertex"));
        }
        faces.push([f[0], f[1], f[2]]);
    }

    c.expect_section("ANIMATION UNITS LIST")?;
    let aus = parse_units(&mut c, nv, "animation unit")?;
    c.expect_section("SHAPE UNITS LIST")?;
    let sus = parse_units(&mut c, nv, "shape unit")?;

    let mut model = CandideModel {
        vertices,
        faces,
        aus,
        sus,
        uvs: Vec::new(),
        textured: Vec::new(),
        default_au: Vec::new(),
        default_su: Vec::new(),
        texture_file: None,
    };
    let n_aus = model.aus.len();
    let n_sus = model.sus.len();

    // The remaining sections are optional in the report; when present they follow in order.
    model.default_au = vec![0.0; n_aus];
    model.default_su = vec![0.0; n_sus];
    model.uvs = vec![Vec2::ZERO; nv];
    model.textured = vec![false; nv];
    while let Some(line) = c.peek() {
        if !line.is_comment() {
            let (n, t) = (line.number, line.text.to_string());
            return Err(c.error(n, format!("unexpected line `{t}` outside any section")));
        }
        let header = line.comment_text().to_ascii_uppercase();
        c.pos += 1;
        if header.starts_with("ANIMATION PARAMETERS") {
            model.default_au = parse_parameters(&mut c, n_aus, "animation")?;
        } else if header.starts_with("SHAPE PARAMETERS") {
            model.default_su = parse_parameters(&mut c, n_sus, "shape")?;
        } else if header.starts_with("TEXTURE") {
            parse_texture(&mut c, &mut model)?;
        } else if header.starts_with("GLOBAL MOTION") {
            for what in [
                "the global rotation",
                "the global scale",
                "the global translation",
            ] {
                c.float3(what)?;
            }
        } else if header.starts_with("END OF FILE") {
            break;
        }
        // Any other comment is free text, which the format allows anywhere.
    }
    Ok(model)
}

fn parse_units(c: &mut Cursor, nv: usize, kind: &str) -> Result<Vec<Unit>, WfmError> {
    let (_, n) = c.count(&format!("the {kind} count"))?;
    let mut units = Vec::with_capacity(n);
    for i in 0..n {
        let name = c.skip_comments().unwrap_or_else(|| format!("{kind} {i}"));
        let (_, m) = c.count(&format!("the vertex count of {kind} `{name}`"))?;
        let mut deltas = Vec::with_capacity(m);
        for _ in 0..m {
            let (line, v) =
                c.numbers::<f32>(4, &format!("a `vertex dx dy dz` line of `{name}`"))?;
            let idx = v[0];
            if idx.fract() != 0.0 || idx < 0.0 || idx as usize >= nv {
                return Err(c.error(line, format!("vertex index {idx} in `{name}` is out of range (the model has {nv} vertices)")));
            }
            if v[1..].iter().any(|x| !x.is_finite()) {
                return Err(c.error(line, format!("displacement in `{name}` is not finite")));
            }
            deltas.push((idx as u32, Vec3::new(v[1], v[2], v[3])));
        }
        units.push(Unit { name, deltas });
    }
    Ok(units)
}

fn parse_parameters(c: &mut Cursor, n_units: usize, kind: &str) -> Result<Vec<f32>, WfmError> {
    let block = c.block();
    let mut values = vec![0.0; n_units];
    let Some((first_line, first)) = block.first() else {
        return Ok(values);
    };
    let parse = |c: &Cursor, line: usize, t: &str| -> Result<f32, WfmError> {
        t.parse::<f32>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| c.error(line, format!("`{t}` is not a valid {kind} parameter value")))
    };
    let one_per_unit = block.len() == n_units && block.iter().all(|(_, t)| t.len() == 1);
    if one_per_unit {
        for (i, (line, t)) in block.iter().enumerate() {
            values[i] = parse(c, *line, t[0])?;
        }
        return Ok(values);
    }
    if first.len() != 1 {
        return Err(c.error(*first_line, format!("expected the {kind} parameter count")));
    }
    let count: usize = first[0].parse().map_err(|_| {
        c.error(
            *first_line,
            format!("`{}` is not a valid {kind} parameter count", first[0]),
        )
    })?;
    if block.len() != count + 1 {
        let end = block.last().map_or(*first_line, |b| b.0);
        return Err(c.error(
            end,
            format!(
                "{kind} parameters: the count says {count}, found {}",
                block.len() - 1
            ),
        ));
    }
    for (line, t) in &block[1..] {
        if t.len() != 2 {
            return Err(c.error(
                *line,
                format!("expected `index value` for an {kind} parameter"),
            ));
        }
        let idx: usize = t[0].parse().ok().filter(|&i| i < n_units).ok_or_else(|| {
            c.error(
                *line,
                format!("{kind} parameter index `{}` is out of range", t[0]),
            )
        })?;
        values[idx] = parse(c, *line, t[1])?;
    }
    Ok(values)
}

fn parse_texture(c: &mut Cursor, model: &mut CandideModel) -> Result<(), WfmError> {
    let nv = model.vertices.len();
    let block = c.block();
    let Some((first_line, first)) = block.first() else {
        return Ok(());
    };
    let uv = |c: &Cursor, line: usize, u: &str, v: &str| -> Result<Vec2, WfmError> {
        match (u.parse::<f32>(), v.parse::<f32>()) {
            (Ok(a), Ok(b)) if a.is_finite() && b.is_finite() => Ok(Vec2::new(a, b)),
            _ => Err(c.error(line, format!("`{u} {v}` is not a valid texture coordinate"))),
        }
    };
    if first.len() == 2 {
        // One `u v` line per vertex; `0 0` marks a vertex that is not textured.
        if block.len() != nv {
            let end = block.last().map_or(*first_line, |b| b.0);
            return Err(c.error(
                end,
                format!("texture has {} coordinates for {nv} vertices", block.len()),
            ));
        }
        for (i, (line, t)) in block.iter().enumerate() {
            if t.len() != 2 {
                return Err(c.error(*line, "expected a texture coordinate `u v`"));
            }
            let p = uv(c, *line, t[0], t[1])?;
            model.uvs[i] = p;
            model.textured[i] = p != Vec2::ZERO;
        }
        return Ok(());
    }
    let count: usize = match first.as_slice() {
        [n] => n.parse().map_err(|_| {
            c.error(
                *first_line,
                format!("`{n}` is not a valid texture coordinate count"),
            )
        })?,
        _ => {
            return Err(c.error(
                *first_line,
                "expected the texture coordinate count or `u v`",
            ))
        }
    };
    let rows = &block[1..];
    if rows.len() < count {
        let end = block.last().map_or(*first_line, |b| b.0);
        return Err(c.error(
            end,
            format!("texture: the count says {count}, found {}", rows.len()),
        ));
    }
    for (line, t) in &rows[..count] {
        if t.len() != 3 {
            return Err(c.error(*line, "expected a texture coordinate `vertex u v`"));
        }
        let idx: usize = t[0].parse().ok().filter(|&i| i < nv).ok_or_else(|| {
            c.error(
                *line,
                format!("texture vertex index `{}` is out of range", t[0]),
            )
        })?;
        model.uvs[idx] = uv(c, *line, t[1], t[2])?;
        model.textured[idx] = true;
    }
    match &rows[count..] {
        [] => {}
        [(_, name)] => model.texture_file = Some(name.join(" ")),
        [_, (line, _), ..] => {
            return Err(c.error(*line, "unexpected line after the texture file name"))
        }
    }
    Ok(())
}
