//! The .wfm parser on the real CANDIDE-3 file and on mangled copies of it.

mod common;

use std::path::Path;

use facemirror::candide::{parse_wfm, DeformBasis, WfmError};
use proptest::prelude::*;

#[test]
fn real_file_has_the_documented_counts_and_names() {
    let m = common::model();
    assert_eq!(m.vertices.len(), 113);
    assert_eq!(m.faces.len(), 184);
    // 14 in the file, a left and a right unit for each of the six split ones, and the
    // four gaze units.
    assert_eq!(
        m.aus.len(),
        14 + 2 * facemirror::candide::SIDED_AUS.len() + facemirror::candide::GAZE_UNITS.len()
    );
    assert_eq!(m.sus.len(), 38);
    assert_eq!(m.uvs.len(), 113);
    assert!(m
        .uvs
        .iter()
        .all(|uv| (0.0..=1.0).contains(&uv.x) && (0.0..=1.0).contains(&uv.y)));
    assert!(
        m.textured.iter().any(|t| !t),
        "vertex 4 is listed as `0 0`, untextured"
    );
    assert_eq!(m.aus[0].name, "Nose wrinkler");
    assert_eq!(m.au_index("jaw drop"), Some(3));
    assert_eq!(m.aus[13].name, "Upper lid raiser");
    assert_eq!(m.sus[0].name, "Head height");
    assert_eq!(m.sus[37].name, "Jaw z-position");
    assert_eq!(m.default_au, vec![0.0; m.aus.len()]);
    assert_eq!(m.default_su, vec![0.0; 38]);
    assert_eq!(
        m.vertices[5],
        glam::Vec3::new(0.0, -0.222, 0.21),
        "vertex 5 is the nose tip"
    );
}

#[test]
fn a_vertex_listed_twice_in_a_unit_adds_up() {
    let m = common::model();
    let brow = m.au_index("Outer brow raiser").unwrap();
    let entries: Vec<_> = m.aus[brow].deltas.iter().filter(|(v, _)| *v == 3).collect();
    assert_eq!(
        entries.len(),
        2,
        "the file lists vertex 3 twice in this unit"
    );
    let sum = entries[0].1 + entries[1].1;
    let basis = DeformBasis::from_model(&m);
    assert!((basis.delta(brow, 3) - sum).length() < 1e-7);
}

fn syntax_line(e: &WfmError) -> usize {
    match e {
        WfmError::Syntax { line, .. } => *line,
        other => panic!("expected a syntax error, got {other}"),
    }
}

#[test]
fn each_section_truncated_reports_a_line_in_it() {
    let path = common::wfm_path();
    let text = std::fs::read_to_string(&path).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    // Cut the file a few lines into each required section.
    for header in [
        "# VERTEX LIST:",
        "# FACE LIST:",
        "# ANIMATION UNITS LIST:",
        "# SHAPE UNITS LIST:",
    ] {
        let at = lines.iter().position(|l| l.starts_with(header)).unwrap();
        let cut = lines[..at + 5].join("\n");
        let err = parse_wfm(&cut, Path::new("cut.wfm")).expect_err(header);
        let line = syntax_line(&err);
        assert!(
            line > at && line <= at + 5,
            "{header}: error at line {line}, section starts at {}",
            at + 1
        );
        assert!(err.to_string().starts_with("cut.wfm:"), "{err}");
    }
}

#[test]
fn corrupt_values_name_their_line() {
    let text = std::fs::read_to_string(common::wfm_path()).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let face = lines
        .iter()
        .position(|l| l.starts_with("# FACE LIST"))
        .unwrap()
        + 2;
    lines[face] = "0 11 999".into();
    let err = parse_wfm(&lines.join("\n"), Path::new("bad.wfm")).unwrap_err();
    assert_eq!(syntax_line(&err), face + 1);
    assert!(err.to_string().contains("out of range"), "{err}");

    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    lines[2] = "0 abc -0.371".into();
    let err = parse_wfm(&lines.join("\n"), Path::new("bad.wfm")).unwrap_err();
    assert_eq!(syntax_line(&err), 3);
    assert!(err.to_string().contains("`abc`"), "{err}");

    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let tex = lines
        .iter()
        .position(|l| l.starts_with("# TEXTURE"))
        .unwrap();
    lines.truncate(tex + 50);
    let err = parse_wfm(&lines.join("\n"), Path::new("bad.wfm")).unwrap_err();
    assert!(
        err.to_string()
            .contains("texture has 49 coordinates for 113 vertices"),
        "{err}"
    );
}

#[test]
fn report_dialect_of_parameters_and_texture_is_read() {
    let text = std::fs::read_to_string(common::wfm_path()).unwrap();
    let head = &text[..text.find("# ANIMATION PARAMETERS").unwrap()];
    let tail = "# ANIMATION PARAMETERS:\n1\n3 0.5\n# SHAPE PARAMETERS:\n0\n# TEXTURE:\n2\n0 0.5 0.1\n5 0.5 0.5\nface.bmp\n# GLOBAL MOTION:\n0 0 0\n1 1 1\n0 0 0\n# END OF FILE\n";
    let m = parse_wfm(&format!("{head}{tail}"), Path::new("report.wfm")).unwrap();
    assert_eq!(m.default_au[3], 0.5);
    assert_eq!(m.uvs[5], glam::Vec2::new(0.5, 0.5));
    assert!(m.textured[0] && m.textured[5] && !m.textured[1]);
    assert_eq!(m.texture_file.as_deref(), Some("face.bmp"));
}

#[test]
fn missing_file_is_an_io_error_naming_it() {
    let err = facemirror::candide::read_wfm(Path::new("/nonexistent/x.wfm")).unwrap_err();
    assert!(matches!(err, WfmError::Io { .. }));
    assert!(err.to_string().contains("/nonexistent/x.wfm"));
}

/// One way of mangling a file.
#[derive(Debug, Clone)]
enum Mangle {
    DeleteLine(usize),
    DuplicateLine(usize),
    ReplaceToken(usize, usize, String),
    Truncate(usize),
}

fn mangle() -> impl Strategy<Value = Mangle> {
    let token = prop_oneof![
        Just("".to_string()),
        Just("-1".to_string()),
        Just("1e40".to_string()),
        Just("NaN".to_string()),
        Just("#".to_string()),
        Just("999999999999".to_string()),
        Just("0.5 0.5".to_string()),
        "[a-z#0-9 .-]{1,6}",
    ];
    prop_oneof![
        (0..1200usize).prop_map(Mangle::DeleteLine),
        (0..1200usize).prop_map(Mangle::DuplicateLine),
        (0..1200usize, 0..4usize, token).prop_map(|(l, t, s)| Mangle::ReplaceToken(l, t, s)),
        (0..40000usize).prop_map(Mangle::Truncate),
    ]
}

fn apply(text: &str, m: &Mangle) -> String {
    // An earlier mangle of the same case may have cut the text to nothing.
    if text.is_empty() {
        return String::new();
    }
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let n = lines.len();
    match m {
        Mangle::DeleteLine(i) => {
            lines.remove(i % n);
        }
        Mangle::DuplicateLine(i) => {
            let l = lines[i % n].clone();
            lines.insert(i % n, l);
        }
        Mangle::ReplaceToken(i, t, s) => {
            let mut toks: Vec<String> = lines[i % n].split_whitespace().map(String::from).collect();
            if toks.is_empty() {
                lines[i % n] = s.clone();
            } else {
                let k = t % toks.len();
                toks[k] = s.clone();
                lines[i % n] = toks.join(" ");
            }
        }
        Mangle::Truncate(c) => {
            let mut cut = c % text.len();
            while !text.is_char_boundary(cut) {
                cut -= 1;
            }
            return text[..cut].to_string();
        }
    }
    lines.join("\n")
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, ..ProptestConfig::default() })]

    /// Mangled copies never panic; an error always names a line inside the file, and a
    /// file that still parses keeps indices in range.
    #[test]
    fn mangled_files_never_panic(m in proptest::collection::vec(mangle(), 1..4)) {
        let original = std::fs::read_to_string(common::wfm_path()).unwrap();
        let text = m.iter().fold(original, |t, m| apply(&t, m));
        let n_lines = text.lines().count().max(1);
        match parse_wfm(&text, Path::new("mangled.wfm")) {
            Ok(model) => {
                let nv = model.vertices.len() as u32;
                prop_assert!(model.faces.iter().flatten().all(|&v| v < nv));
                prop_assert!(model.aus.iter().chain(&model.sus).flat_map(|u| &u.deltas).all(|(v, d)| *v < nv && d.is_finite()));
                prop_assert_eq!(model.uvs.len(), model.vertices.len());
            }
            Err(WfmError::Syntax { line, message, .. }) => {
                prop_assert!(line >= 1 && line <= n_lines, "line {} of {}: {}", line, n_lines, message);
                prop_assert!(!message.is_empty());
            }
            Err(e) => prop_assert!(false, "unexpected error kind: {}", e),
        }
    }
}
