use facemirror::eval_track_cmd::*;
use facemirror::track::sequence::MovingSequence;
fn main() {
    let data = facemirror::data::DataDirs::new(None);
    let model = facemirror::candide::CandideModel::load(&data.candide().unwrap()).unwrap();
    let lm = facemirror::track::FaceLandmarker::new(None).unwrap();
    let fitter =
        facemirror::fit::CandideFitter::new(&model, facemirror::fit::FitSettings::tracking(&model));
    let photos = val_photos(&data, 6).unwrap();
    let first: usize = std::env::args()
        .nth(1)
        .map(|s| s.parse().unwrap())
        .unwrap_or(0);
    let mut s = settings(true);
    s.track_first_stage = first;
    if let Some(c) = std::env::args().nth(2) {
        s.smoothing.min_cutoff = c.parse().unwrap();
    }
    if let Some(c) = std::env::args().nth(3) {
        s.smoothing.beta = c.parse().unwrap();
    }
    let (v, r) = (
        data.find("video/talking_cap12.mp4", "").unwrap(),
        data.find("video/reference/talking_cap12.dlib.jsonl", "")
            .unwrap(),
    );
    let (c, ms) = eval_clip(&v, &r, &lm, &fitter, &model, &s).unwrap();
    println!("first {first}: talking agree {:.3} err {:.4} mouth {:.2} eyes {:.2} brows {:.2} jit {:.2} ms {ms:.2}", c.agreement, c.mean_error, c.mouth_r, c.eyes_r, c.brows_r, c.jitter / c.reference_jitter);
    for (k, (p, t)) in photos.iter().enumerate() {
        let g = facemirror::detect::to_gray(&facemirror::imageio::load_rgb(p).unwrap());
        let seq = MovingSequence::new(&g, t, 100.0, k as u64);
        let (r, ms) = eval_sequence(&seq, &lm, &fitter, &model, &s);
        println!(
            "  seq {k}: tracked {:.3} err {:.4} drift {:+.4} jitter {:.4} reacq {} ms {ms:.2}",
            r.tracked, r.mean_error, r.drift, r.still_jitter, r.reacquire
        );
    }
}
