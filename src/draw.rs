//! Drawing results over images: face boxes, points, the projected mesh, and the file
//! names the drawings get.
//!
//! Everything draws into an `RgbImage` in place and clips at its border, so a box or
//! point partly outside the image is drawn where it is inside.
//!
//! ```
//! use facemirror::detect::Rect;
//! let mut img = image::RgbImage::new(40, 40);
//! facemirror::draw::boxes(&mut img, &[Rect { x: 10, y: 10, w: 20, h: 20 }]);
//! assert_eq!(img.get_pixel(10, 20).0, facemirror::draw::BOX_COLOUR);
//! assert_eq!(img.get_pixel(20, 20).0, [0, 0, 0]); // the inside is left alone
//! ```

use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};

use image::{Rgb, RgbImage};

use crate::detect::Rect;

/// Face boxes and found points: green.
pub const BOX_COLOUR: [u8; 3] = [40, 230, 60];
/// True (annotated) points and landmarks a fit was given: red.
pub const TRUTH_COLOUR: [u8; 3] = [235, 40, 40];
/// The fitted model's points: blue.
pub const MODEL_COLOUR: [u8; 3] = [60, 120, 255];
/// Mesh edges: a thinner green.
pub const MESH_COLOUR: [u8; 3] = [60, 220, 90];

fn put(img: &mut RgbImage, x: i64, y: i64, c: [u8; 3]) {
    if x >= 0 && y >= 0 && x < img.width() as i64 && y < img.height() as i64 {
        img.put_pixel(x as u32, y as u32, Rgb(c));
    }
}

/// Outlines each box with a band about 1/250 of the image's longer side thick (at least
/// 2 px) on each side of its edge.
pub fn boxes(img: &mut RgbImage, faces: &[Rect]) {
    let t = (img.width().max(img.height()) as i32 / 250).max(2);
    for r in faces {
        for y in r.y - t..r.y + r.h + t {
            for x in r.x - t..r.x + r.w + t {
                let inside = x >= r.x + t && x < r.x + r.w - t && y >= r.y + t && y < r.y + r.h - t;
                if !inside {
                    put(img, x as i64, y as i64, BOX_COLOUR);
                }
            }
        }
    }
}

/// A square dot of side `2r + 1` at each point, `r` about 1/300 of the image's longer
/// side (at least 1).
pub fn dots(img: &mut RgbImage, points: &[[f64; 2]], colour: [u8; 3]) {
    let r = (img.width().max(img.height()) / 300).max(1) as i64;
    for p in points {
        let (cx, cy) = (p[0].round() as i64, p[1].round() as i64);
        for y in cy - r..=cy + r {
            for x in cx - r..=cx + r {
                put(img, x, y, colour);
            }
        }
    }
}

/// The edges of `triangles` over `verts` (image points), one pixel wide.
pub fn mesh(img: &mut RgbImage, triangles: &[[u32; 3]], verts: &[[f64; 2]], colour: [u8; 3]) {
    for t in triangles {
        for k in 0..3 {
            let (a, b) = (verts[t[k] as usize], verts[t[(k + 1) % 3] as usize]);
            // One step per pixel of the longer axis; a far-off vertex is not walked forever.
            let n = ((b[0] - a[0]).abs().max((b[1] - a[1]).abs()).ceil() as usize).clamp(1, 4000);
            for i in 0..=n {
                let s = i as f64 / n as f64;
                let x = a[0] + s * (b[0] - a[0]);
                let y = a[1] + s * (b[1] - a[1]);
                put(img, x.round() as i64, y.round() as i64, colour);
            }
        }
    }
}

/// A fit over its image: the projected mesh, then the landmarks it was given (red) and
/// the model's own points (blue) on top.
pub fn fit_overlay(
    img: &mut RgbImage,
    triangles: &[[u32; 3]],
    verts: &[[f64; 2]],
    model_points: &[[f64; 2]],
    landmarks: &[[f64; 2]],
) {
    mesh(img, triangles, verts, MESH_COLOUR);
    dots(img, landmarks, TRUTH_COLOUR);
    dots(img, model_points, MODEL_COLOUR);
}

/// The file names drawings of `files` get: each one's stem as a PNG, and where two
/// stems meet (`a/x.jpg`, `b/x.jpg`) the folder names too (`a_x.png`, `b_x.png`), then a
/// number, so that no drawing overwrites another.
pub struct DrawnNames(HashMap<PathBuf, String>);

impl DrawnNames {
    pub fn new(files: &[PathBuf]) -> DrawnNames {
        let stem = |f: &Path, parents: usize| {
            let mut parts: Vec<String> = f
                .parent()
                .into_iter()
                .flat_map(|p| p.components().rev().take(parents))
                .map(|c| c.as_os_str().to_string_lossy().into_owned())
                .filter(|c| c != "/" && c != "." && c != "..")
                .collect();
            parts.reverse();
            parts.push(
                f.file_stem()
                    .map(|s| s.to_string_lossy().into_owned())
                    .unwrap_or_else(|| "image".into()),
            );
            parts.join("_")
        };
        let plain: Vec<String> = files.iter().map(|f| stem(f, 0)).collect();
        let mut taken = HashSet::new();
        let mut names = HashMap::new();
        for (i, f) in files.iter().enumerate() {
            // The fewest folder names that tell this file from the others of its stem.
            let rivals: Vec<&PathBuf> = (0..files.len())
                .filter(|&j| plain[j] == plain[i])
                .map(|j| &files[j])
                .collect();
            let base = (0..=8)
                .find(|&depth| {
                    let mine = stem(f, depth);
                    rivals.iter().filter(|g| stem(g, depth) == mine).count() == 1
                })
                .map_or_else(|| stem(f, 8), |depth| stem(f, depth));
            let mut name = format!("{base}.png");
            let mut k = 2;
            while !taken.insert(name.clone()) {
                name = format!("{base}-{k}.png");
                k += 1;
            }
            names.insert(f.clone(), name);
        }
        DrawnNames(names)
    }

    /// The drawing's file name for `f` (one of the files given to [`DrawnNames::new`]).
    pub fn get(&self, f: &Path) -> String {
        self.0.get(f).cloned().unwrap_or_else(|| "image.png".into())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_box_is_outlined_on_both_sides_of_its_edge_and_clipped_at_the_border() {
        let mut img = RgbImage::new(30, 30);
        boxes(
            &mut img,
            &[Rect {
                x: -5,
                y: 5,
                w: 20,
                h: 10,
            }],
        );
        let green = |x, y| img.get_pixel(x, y).0 == BOX_COLOUR;
        // Band t = 2: rows 3..7 and 13..17 are the top and bottom edges.
        assert!(green(4, 3) && green(4, 6) && green(4, 13) && green(4, 16));
        assert!(!green(4, 2) && !green(4, 10) && !green(4, 17));
        // The right edge at x = 15 ± 2; the left edge lies outside the image.
        assert!(green(13, 10) && green(16, 10) && !green(17, 10) && !green(0, 10));
    }

    #[test]
    fn dots_and_mesh_edges_land_on_their_points() {
        let mut img = RgbImage::new(20, 20);
        fit_overlay(
            &mut img,
            &[[0, 1, 2]],
            &[[2.0, 2.0], [17.0, 2.0], [2.0, 17.0]],
            &[[10.0, 15.0]],
            &[[15.0, 15.0]],
        );
        assert_eq!(img.get_pixel(9, 2).0, MESH_COLOUR);
        assert_eq!(img.get_pixel(2, 9).0, MESH_COLOUR);
        assert_eq!(img.get_pixel(10, 9).0, MESH_COLOUR, "on the hypotenuse");
        assert_eq!(img.get_pixel(16, 14).0, TRUTH_COLOUR);
        assert_eq!(img.get_pixel(10, 15).0, MODEL_COLOUR);
        assert_eq!(img.get_pixel(5, 5).0, [0, 0, 0]);
    }

    #[test]
    fn drawn_names_never_collide() {
        let files: Vec<PathBuf> = ["a/x.jpg", "b/x.jpg", "a/x.png", "y.jpg"]
            .iter()
            .map(PathBuf::from)
            .collect();
        let names = DrawnNames::new(&files);
        let got: HashSet<String> = files.iter().map(|f| names.get(f)).collect();
        assert_eq!(got.len(), files.len(), "{got:?}");
        assert_eq!(names.get(Path::new("y.jpg")), "y.png");
    }
}
