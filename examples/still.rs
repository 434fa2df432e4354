use facemirror::eval_track_cmd::*;
use facemirror::track::sequence::*;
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
    let pl = vec![placements(k as u64)[0]; 150];
    let seq = MovingSequence::with_placements(&g, t, 100.0, k as u64, pl);
    let mut tr =
        facemirror::track::Tracker::new(&lm, &fitter, model.neutral_params(), settings(false));
    let e: Vec<f64> = (0..150)
        .map(|i| {
            let r = tr.process(&seq.frame(i), i as u64, i as f64 / 30.0);
            facemirror::asm::nme(&r.points, &seq.truth(i))
        })
        .collect();
    // fresh searches from detection
    let fresh: Vec<f64> = (0..150)
        .step_by(5)
        .map(|i| {
            let r = lm.run_gray(&seq.frame(i));
            facemirror::asm::nme(&r.faces[0].fit.points, &seq.truth(i))
        })
        .collect();
    for w in e.chunks(15) {
        print!("{:.4} ", w.iter().sum::<f64>() / 15.0);
    }
    println!();
    for w in fresh.chunks(3) {
        print!("{:.4} ", w.iter().sum::<f64>() / 3.0);
    }
    println!();
}
