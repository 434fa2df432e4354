//! "Wear my face": the texture made from a real photo carries the photo's colours at the
//! places the fitted mesh covers, and keeps the base texture where nothing is seen.

mod common;

use facemirror::candide::{paint_default_texture, DeformBasis};
use facemirror::fit::{CandideFitter, FitSettings};
use facemirror::track::{face_texture, texel_of};

#[test]
fn the_worn_texture_shows_the_photo_under_each_visible_vertex() {
    let model = common::model();
    let photo = common::data()
        .find("faces68/val/helen_train_1385689774_1.jpg", "")
        .unwrap();
    let frame = facemirror::imageio::load_rgb(&photo).unwrap();
    let truth = facemirror::asm::read_pts(&photo.with_extension("pts")).unwrap();
    let fitter = CandideFitter::new(&model, FitSettings::new(&model));
    let all: Vec<usize> = (0..model.sus.len()).collect();
    let params = fitter
        .fit_units(
            &truth,
            &model.neutral_params().su,
            &all,
            facemirror::fit::History::NONE,
        )
        .unwrap()
        .params;
    let base = paint_default_texture(&model, 512);
    let worn = face_texture(&model, &frame, &params, &base);
    assert_eq!(worn.dimensions(), base.dimensions());

    let projected = facemirror::fit::project_vertices(&DeformBasis::from_model(&model), &params);
    // Vertices inside the face (eye corners, nose, mouth, cheeks): each texel under a
    // vertex has the photo's colour at the projected vertex.
    let inner = [5usize, 7, 8, 26, 31, 53, 59, 64, 20, 23, 56];
    let mut matched = 0;
    for &v in &inner {
        let t = texel_of(&model, v, worn.dimensions());
        let (tx, ty) = (t.x.round() as u32, t.y.round() as u32);
        let texel = worn.get_pixel(tx, ty).0;
        let p = projected[v];
        let pixel = frame.get_pixel(p[0].round() as u32, p[1].round() as u32).0;
        let d = (0..3)
            .map(|c| (texel[c] as i32 - pixel[c] as i32).abs())
            .max()
            .unwrap();
        if d <= 40 {
            matched += 1;
        }
    }
    assert!(
        matched >= inner.len() - 1,
        "{matched} of {} vertices match the photo",
        inner.len()
    );
    // Most of the mask changed from the painted base.
    let changed = worn
        .pixels()
        .zip(base.pixels())
        .filter(|(a, b)| a != b)
        .count();
    let share = changed as f64 / (512.0 * 512.0);
    assert!(share > 0.2, "{:.1} % of the texture changed", 100.0 * share);
    worn.save(common::output_dir().join("worn_face.png"))
        .unwrap();
}
