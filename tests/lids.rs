//! Each eye's openness read from its own patch (`assets/eyes68.bin`) on photos it never
//! saw: `faces68/val`'s eyes, against their annotated points.

mod common;

use facemirror::asm::read_pts;
use facemirror::detect::to_gray;
use facemirror::eval::annotated_images;
use facemirror::imageio::load_rgb;
use facemirror::track::{aspect_ratio, EyeOpenness};

#[test]
fn the_eye_model_reads_each_val_eyes_opening_from_its_patch() {
    let model = EyeOpenness::built_in().expect("assets/eyes68.bin is trained");
    let dir = facemirror::eval::faces68_dir(&common::data(), "val").unwrap();
    let (mut read, mut truth) = (Vec::new(), Vec::new());
    for f in annotated_images(&dir).unwrap() {
        let points = read_pts(&f.with_extension("pts")).unwrap();
        let gray = to_gray(&load_rgb(&f).unwrap());
        for (e, start) in [36usize, 42].into_iter().enumerate() {
            let eye: [[f64; 2]; 6] = std::array::from_fn(|k| points[start + k]);
            if let Some(v) = model.openness(&gray, &points, e) {
                read.push(v);
                truth.push(aspect_ratio(&eye));
            }
        }
    }
    let r = common::correlation(&read, &truth);
    eprintln!(
        "{} eyes: aspect ratio read r = {r:.3} against the annotation",
        read.len()
    );
    assert_eq!(read.len(), 400, "every eye read");
    // 0.838 when trained; the landmark model's own lids on these photos: 0.78.
    assert!(r > 0.8, "aspect ratio read r = {r:.3}");
}
