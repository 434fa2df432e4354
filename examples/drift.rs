use facemirror::eval_track_cmd::*;
use facemirror::track::sequence::MovingSequence;
fn main() {
    let data = facemirror::data::DataDirs::new(None);
    let model = facemirror::candide::CandideModel::load(&data.candide().unwrap()).unwrap();
    let lm = facemirror::track::FaceLandmarker::new(None).unwrap();
    let fitter =
        facemirror::fit::CandideFitter::new(&model, facemirror::fit::FitSettings::tracking(&model));
    let photos = val_photos(&data, 6).unwrap();
    let k: usize = std::env::args().nth(1).unwrap().parse().unwrap();
    let (p, t) = &photos[k];
    let g = facemirror::detect::to_gray(&facemirror::imageio::load_rgb(p).unwrap());
    let seq = MovingSequence::new(&g, t, 100.0, k as u64);
    for smooth in [false, true] {
        let mut tr =
            facemirror::track::Tracker::new(&lm, &fitter, model.neutral_params(), settings(smooth));
        let e: Vec<String> = (0..40)
            .map(|i| {
                let r = tr.process(&seq.frame(i), i as u64, i as f64 / 30.0);
                format!("{:.4}", facemirror::asm::nme(&r.points, &seq.truth(i)))
            })
            .collect();
        println!("smooth {smooth}: {}", e.join(" "));
    }
}
