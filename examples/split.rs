use facemirror::eval_track_cmd::*;
use facemirror::track::sequence::MovingSequence;
fn med(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}
fn main() {
    let data = facemirror::data::DataDirs::new(None);
    let model = facemirror::candide::CandideModel::load(&data.candide().unwrap()).unwrap();
    let lm = facemirror::track::FaceLandmarker::new(None).unwrap();
    let fitter =
        facemirror::fit::CandideFitter::new(&model, facemirror::fit::FitSettings::tracking(&model));
    let photos = val_photos(&data, 6).unwrap();
    let (p, t) = &photos[2];
    let g = facemirror::detect::to_gray(&facemirror::imageio::load_rgb(p).unwrap());
    let seq = MovingSequence::new(&g, t, 100.0, 2);
    for cal in [0usize, 10] {
        let mut s = settings(true);
        s.calibrate_frames = cal;
        let mut tr = facemirror::track::Tracker::new(&lm, &fitter, model.neutral_params(), s);
        let frames: Vec<_> = (0..120).map(|i| seq.frame(i)).collect();
        let r: Vec<_> = frames
            .iter()
            .enumerate()
            .map(|(i, f)| tr.process(f, i as u64, i as f64 / 30.0))
            .collect();
        let r = &r[20..];
        println!(
            "cal {cal}: total {:.2} det {:.2} lm {:.2} fit {:.2}",
            med(r.iter().map(|x| x.ms.total).collect()),
            med(r.iter().map(|x| x.ms.detect).collect()),
            med(r.iter().map(|x| x.ms.landmarks).collect()),
            med(r.iter().map(|x| x.ms.fit).collect())
        );
    }
}
