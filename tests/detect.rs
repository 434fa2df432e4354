//! Cascade loading (both layouts, bad files), integral images, ROI detection.

mod common;

use std::fmt::Write as _;
use std::path::Path;

use facemirror::detect::{
    detect, detect_roi, prepare, Cascade, CascadeError, DetectParams, IntegralImage, Rect,
};
use proptest::prelude::*;

fn cascade_text(name: &str) -> String {
    std::fs::read_to_string(Cascade::locate(name).unwrap()).unwrap()
}

#[test]
fn shipped_cascades_load_with_their_shapes() {
    let alt = Cascade::load("alt").unwrap();
    assert_eq!(alt.window, (20, 20));
    assert_eq!(alt.stages.len(), 22);
    assert_eq!(alt.max_tree_nodes(), 1);
    let alt2 = Cascade::load("alt2").unwrap();
    assert_eq!(alt2.stages.len(), 20);
    assert_eq!(
        alt2.max_tree_nodes(),
        2,
        "alt2 has tree-shaped weak classifiers"
    );
    let tree = Cascade::load("alt_tree").unwrap();
    assert_eq!(tree.stages.len(), 47);
    let default = Cascade::load("default").unwrap();
    assert_eq!((default.window, default.stages.len()), ((24, 24), 25));
    let lbp = Cascade::load("lbp").unwrap();
    assert_eq!(lbp.window, (45, 45));
    assert_eq!(lbp.subsets.len(), lbp.nodes.len() * 8);
    // A cascade with rotated features.
    let eyes = Cascade::load("/usr/share/opencv4/haarcascades/haarcascade_eye_tree_eyeglasses.xml")
        .unwrap();
    assert!(eyes.has_tilted_features());
}

/// Writes a cascade in OpenCV 1.x's `opencv-haar-classifier` layout.
fn to_old_format(c: &Cascade) -> String {
    let mut s = String::from(
        "<?xml version=\"1.0\"?>\n<opencv_storage>\n<old type_id=\"opencv-haar-classifier\">\n",
    );
    let _ = writeln!(s, "<size>{} {}</size>\n<stages>", c.window.0, c.window.1);
    for st in &c.stages {
        s.push_str("<_><trees>\n");
        for t in &c.trees[st.first_tree as usize..(st.first_tree + st.tree_count) as usize] {
            s.push_str("<_>\n");
            for k in 0..t.node_count {
                let n = &c.nodes[(t.first_node + k) as usize];
                let f = &c.haar_features[n.feature as usize];
                s.push_str("<_><feature><rects>");
                for (r, w) in f.rects.iter().filter(|(_, w)| *w != 0.0) {
                    let _ = write!(s, "<_>{} {} {} {} {}</_>", r.x, r.y, r.w, r.h, w);
                }
                let _ = write!(
                    s,
                    "</rects><tilted>{}</tilted></feature><threshold>{:e}</threshold>",
                    f.tilted as i32, n.threshold
                );
                for (child, val, node) in [
                    (n.left, "left_val", "left_node"),
                    (n.right, "right_val", "right_node"),
                ] {
                    if child <= 0 {
                        let _ = write!(
                            s,
                            "<{val}>{:e}</{val}>",
                            c.leaves[(t.first_leaf as i32 - child) as usize]
                        );
                    } else {
                        let _ = write!(s, "<{node}>{child}</{node}>");
                    }
                }
                s.push_str("</_>\n");
            }
            s.push_str("</_>\n");
        }
        // The loader lowers thresholds by 1e-5; write them back as they were read.
        let _ = writeln!(
            s,
            "</trees><stage_threshold>{:e}</stage_threshold><parent>-1</parent><next>-1</next></_>",
            st.threshold + 1e-5
        );
    }
    s.push_str("</stages></old></opencv_storage>\n");
    s
}

#[test]
fn old_layout_reads_as_the_new_one() {
    for name in ["alt", "alt2"] {
        let new = Cascade::load(name).unwrap();
        let old = Cascade::parse(&to_old_format(&new), Path::new("old.xml")).unwrap();
        assert_eq!(old.stages.len(), new.stages.len());
        assert_eq!(old.trees, new.trees);
        assert_eq!(old.leaves, new.leaves);
        for (a, b) in old.stages.iter().zip(&new.stages) {
            assert!((a.threshold - b.threshold).abs() < 1e-6);
        }
        // Both find the same faces.
        let img = facemirror::imageio::load_rgb(
            &common::data()
                .find("photos/codait_luciano.jpg", "")
                .unwrap(),
        )
        .unwrap();
        let gray = prepare(&img);
        let p = DetectParams::default();
        assert_eq!(detect(&old, &gray, &p), detect(&new, &gray, &p), "{name}");
    }
}

fn format_error(text: &str) -> (u32, String) {
    match Cascade::parse(text, Path::new("bad.xml")) {
        Err(CascadeError::Format { line, message, .. }) => (line, message),
        Err(e) => panic!("unexpected error {e}"),
        Ok(_) => panic!("a malformed cascade was accepted"),
    }
}

#[test]
fn malformed_cascades_are_refused_with_a_reason() {
    let text = cascade_text("alt");
    // Truncated.
    let (_, m) = format_error(&text[..text.len() / 2]);
    assert!(m.contains("not well-formed XML"), "{m}");
    // A number that is not one.
    let bad = text.replacen("<stageThreshold>", "<stageThreshold>abc", 1);
    assert!(format_error(&bad).1.contains("not a valid number"));
    // A feature index past the features.
    let bad = text.replacen("0 -1 0 ", "0 -1 99999 ", 1);
    assert!(
        format_error(&bad).1.contains("uses feature 99999"),
        "{}",
        format_error(&bad).1
    );
    // A child index that points nowhere.
    let bad = text.replacen("0 -1 0 ", "0 5 0 ", 1);
    assert!(format_error(&bad).1.contains("child index"));
    // A rectangle outside the 20x20 window.
    let bad = text.replacen(" 3 7 14 4 -1.</_>", " 13 7 14 4 -1.</_>", 1);
    assert!(
        format_error(&bad).1.contains("outside the 20x20 window"),
        "{}",
        format_error(&bad).1
    );
    // A rectangle of weight 0 far outside the window (it once crashed the scan).
    let bad = text.replacen("3 9 14 2 2.</_>", "3 900000 14 2 0.</_>", 1);
    assert_ne!(bad, text);
    assert!(
        format_error(&bad).1.contains("outside the 20x20 window"),
        "{}",
        format_error(&bad).1
    );
    // Wrong structure.
    let (line, m) =
        format_error("<?xml version=\"1.0\"?>\n<opencv_storage>\n<something/>\n</opencv_storage>");
    assert_eq!(line, 3);
    assert!(m.contains("neither"));
    let missing = Cascade::load("/nonexistent/cascade.xml")
        .unwrap_err()
        .to_string();
    assert!(missing.contains("/nonexistent/cascade.xml"), "{missing}");
}

/// Where a loaded cascade's features read, checked from the cascade's own numbers: every
/// corner of every rectangle an evaluation reads must lie in the training window's
/// `(W+1)×(H+1)` table, since the scan reads the integral images without bounds checks
/// on the strength of it. Upright rectangles read their four corners; a tilted one
/// (OpenCV's 45° rectangle, `w` along the down-right diagonal and `h` along the down-left)
/// reads `(x, y)`, `(x + w, y + w)`, `(x − h, y + h)` and `(x + w − h, y + w + h)`; an LBP
/// feature reads the 4 × 4 corners of its 3 × 3 blocks.
fn reads_outside_window(c: &Cascade) -> Option<String> {
    let (w, h) = (c.window.0 as i64, c.window.1 as i64);
    let outside = |x: i64, y: i64| !(0..=w).contains(&x) || !(0..=h).contains(&y);
    for (i, f) in c.haar_features.iter().enumerate() {
        for (r, _) in &f.rects {
            let (x, y, rw, rh) = (r.x as i64, r.y as i64, r.w as i64, r.h as i64);
            let corners = if f.tilted {
                [
                    (x, y),
                    (x + rw, y + rw),
                    (x - rh, y + rh),
                    (x + rw - rh, y + rw + rh),
                ]
            } else {
                [(x, y), (x + rw, y), (x, y + rh), (x + rw, y + rh)]
            };
            if rw < 0 || rh < 0 || corners.iter().any(|&(cx, cy)| outside(cx, cy)) {
                return Some(format!(
                    "Haar feature {i} reads {r:?} (tilted: {}) outside {w}x{h}",
                    f.tilted
                ));
            }
        }
    }
    for (i, r) in c.lbp_features.iter().enumerate() {
        let (x, y, bw, bh) = (r.x as i64, r.y as i64, r.w as i64, r.h as i64);
        for k in 0..4 {
            if bw < 0 || bh < 0 || outside(x + k * bw, y) || outside(x, y + k * bh) {
                return Some(format!("LBP feature {i} reads {r:?} outside {w}x{h}"));
            }
        }
    }
    None
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, ..ProptestConfig::default() })]

    /// Mangled cascades (bytes replaced, lines dropped, numbers changed) never panic the
    /// loader, whatever loads reads only inside its window, and it can be run.
    #[test]
    fn mangled_cascades_never_panic(edits in proptest::collection::vec((0usize..1_000_000, 0usize..6, "[-0-9a-z<>/ .]{0,4}"), 1..5)) {
        let mut text = cascade_text("lbp");
        for (at, kind, s) in edits {
            // An earlier edit may have emptied the text.
            let mut i = at % text.len().max(1);
            while !text.is_char_boundary(i) { i -= 1; }
            match kind {
                0 => text.truncate(i),
                1 => text.insert_str(i, &s),
                2 => { let end = (i + 8).min(text.len()); let mut e = end; while !text.is_char_boundary(e) { e -= 1; } text.replace_range(i..e, &s); }
                3 => { text = text.replacen("-1", &s, 1 + at % 3); }
                4 => { text = text.replacen("256", &s, 1); }
                _ => { if let Some(p) = text[i..].find('\n') { let j = i + p; if let Some(q) = text[j + 1..].find('\n') { text.replace_range(j..j + 1 + q, ""); } } }
            }
        }
        if let Ok(c) = Cascade::parse(&text, Path::new("mangled.xml")) {
            prop_assert_eq!(reads_outside_window(&c), None);
            let img = image::GrayImage::from_fn(64, 64, |x, y| image::Luma([((x * 7 + y * 13) % 256) as u8]));
            let _ = detect(&c, &img, &DetectParams { min_size: 10, ..DetectParams::default() });
        }
    }
}

/// Byte ranges of the numbers of every Haar rectangle (`x y w h weight</_>`) in a cascade.
fn rectangle_numbers(text: &str) -> Vec<std::ops::Range<usize>> {
    let mut out = Vec::new();
    let mut at = 0;
    for line in text.split_inclusive('\n') {
        let body = line.trim_end();
        if let Some(nums) = body
            .strip_suffix("</_>")
            .or(body.strip_suffix("</_></rects></_>"))
        {
            let start = at + (line.len() - line.trim_start().len());
            let tokens: Vec<&str> = nums.split_whitespace().collect();
            if tokens.len() == 5 && tokens.iter().all(|t| t.parse::<f64>().is_ok()) {
                let mut pos = start;
                for t in tokens {
                    let i = text[pos..].find(t).unwrap() + pos;
                    out.push(i..i + t.len());
                    pos = i + t.len();
                }
            }
        }
        at += line.len();
    }
    out
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 120, ..ProptestConfig::default() })]

    /// Haar cascades (stumps, two-split trees, trees, tilted features) whose rectangle
    /// numbers are changed to anything, weight 0 included, are refused or run safely:
    /// whatever loads reads only inside its window (asserted from its numbers, as the
    /// scan's unchecked reads assume), so detection reads only inside its integral images.
    #[test]
    fn mangled_haar_rectangles_load_safely_and_run(
        which in 0usize..4,
        edits in proptest::collection::vec((0usize..1_000_000, -2_000_000i64..2_000_000, 0usize..4), 1..6),
    ) {
        let name = ["alt", "alt2", "alt_tree", "/usr/share/opencv4/haarcascades/haarcascade_smile.xml"][which];
        let mut text = cascade_text(name);
        let spots = rectangle_numbers(&text);
        prop_assert!(spots.len() > 100, "{} rectangle numbers in {name}", spots.len());
        // Replace from the back so earlier ranges stay valid.
        // Each edit sets one number of one rectangle: to a small or any integer, and for
        // kind 0 also zeroes that rectangle's weight (the weight-0 rectangle far outside
        // the window that once crashed the scan).
        let mut chosen: Vec<(std::ops::Range<usize>, String)> = Vec::new();
        for &(at, v, kind) in &edits {
            // The weight-0 edits go to the first features, which every window evaluates.
            let spot = if kind == 0 { at % 60 } else { at % spots.len() };
            let value = match kind {
                1 => (v % 40).to_string(),
                2 => (v % 3).to_string(),
                _ => v.to_string(),
            };
            chosen.push((spots[spot].clone(), value));
            if kind == 0 {
                let weight = spot - spot % 5 + 4;
                chosen.push((spots[weight].clone(), "0.".to_string()));
            }
        }
        chosen.sort_by_key(|(r, _)| std::cmp::Reverse(r.start));
        chosen.dedup_by_key(|(r, _)| r.start);
        for (r, value) in chosen {
            text.replace_range(r, &value);
        }
        if let Ok(c) = Cascade::parse(&text, Path::new("mangled.xml")) {
            prop_assert_eq!(reads_outside_window(&c), None);
            let img = image::GrayImage::from_fn(96, 80, |x, y| image::Luma([((x * 7 + y * 13) % 256) as u8]));
            let _ = detect(&c, &img, &DetectParams { min_size: 10, ..DetectParams::default() });
        }
    }
}

#[test]
fn integral_sums_match_direct_sums() {
    let mut rng = common::Rng::new(11);
    let (w, h) = (23u32, 17u32);
    let img = image::GrayImage::from_fn(w, h, |_, _| image::Luma([(rng.next_u64() % 256) as u8]));
    let ii = IntegralImage::new(&img, true);
    let px = |x: i64, y: i64| {
        if x >= 0 && y >= 0 && x < w as i64 && y < h as i64 {
            img.get_pixel(x as u32, y as u32)[0] as i64
        } else {
            0
        }
    };
    for _ in 0..200 {
        let x = (rng.next_u64() % w as u64) as usize;
        let y = (rng.next_u64() % h as u64) as usize;
        let rw = 1 + (rng.next_u64() % (w as u64 - x as u64)) as usize;
        let rh = 1 + (rng.next_u64() % (h as u64 - y as u64)) as usize;
        let direct: i64 = (y..y + rh)
            .flat_map(|yy| (x..x + rw).map(move |xx| (xx, yy)))
            .map(|(xx, yy)| px(xx as i64, yy as i64))
            .sum();
        assert_eq!(ii.rect_sum(x, y, rw, rh) as i64, direct);
        let sq: i64 = (y..y + rh)
            .flat_map(|yy| (x..x + rw).map(move |xx| (xx, yy)))
            .map(|(xx, yy)| px(xx as i64, yy as i64).pow(2))
            .sum();
        assert_eq!(ii.rect_sq_sum(x, y, rw, rh) as i64, sq);
    }
    // The tilted table against its definition.
    let stride = w as usize + 1;
    for yy in 0..=h as i64 {
        for xx in 0..=w as i64 {
            let mut t = 0;
            for y in 0..yy {
                for x in 0..w as i64 {
                    if (x - xx + 1).abs() < yy - y {
                        t += px(x, y);
                    }
                }
            }
            assert_eq!(
                ii.tilted[yy as usize * stride + xx as usize] as i64,
                t,
                "T({xx}, {yy})"
            );
        }
    }
}

#[test]
fn roi_detection_finds_the_face_of_the_previous_frame() {
    let cascade = Cascade::load("alt").unwrap();
    let p = DetectParams::default();
    for name in [
        "photos/codait_luciano.jpg",
        "photos/nasa_eileen_collins.jpg",
        "photos/usnavy_grace_hopper.jpg",
    ] {
        let img = facemirror::imageio::load_rgb(&common::data().find(name, "").unwrap()).unwrap();
        let gray = prepare(&img);
        let full = detect(&cascade, &gray, &p);
        assert!(!full.is_empty(), "{name}: no face");
        let face = *full.iter().max_by_key(|r| r.area()).unwrap();
        // The previous frame saw the face a little off.
        let prev = Rect {
            x: face.x + face.w / 12,
            y: face.y - face.h / 15,
            ..face
        };
        let roi = detect_roi(&cascade, &gray, prev, 0.35, 1.3, &p);
        assert!(
            roi.iter().any(|r| r.iou(&face) > 0.7),
            "{name}: ROI found {roi:?}, full scan {face:?}"
        );
    }
}
