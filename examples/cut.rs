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
    let seq = MovingSequence::new(&g, t, 100.0, k as u64);
    let mut tr =
        facemirror::track::Tracker::new(&lm, &fitter, model.neutral_params(), settings(true));
    let mut out = vec![];
    for i in 0..200 {
        let r = tr.process(&seq.frame(i), i as u64, i as f64 / 30.0);
        if i >= 155 {
            out.push(format!(
                "{i}:{}{}:{:.3}:{:.2}",
                r.state.name().chars().next().unwrap(),
                if r.success { "+" } else { "-" },
                facemirror::asm::nme(&r.points, &seq.truth(i)),
                r.confidence
            ));
        }
    }
    println!("{}", out.join(" "));
}
