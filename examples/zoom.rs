use facemirror::eval_track_cmd::*;
use facemirror::track::sequence::*;
fn main() {
    let data = facemirror::data::DataDirs::new(None);
    let model = facemirror::candide::CandideModel::load(&data.candide().unwrap()).unwrap();
    let lm = facemirror::track::FaceLandmarker::new(None).unwrap();
    let fitter =
        facemirror::fit::CandideFitter::new(&model, facemirror::fit::FitSettings::tracking(&model));
    let photos = val_photos(&data, 6).unwrap();
    let jaw = model.au_index("Jaw drop").unwrap();
    for k in 0..6 {
        let (p, t) = &photos[k];
        let g = facemirror::detect::to_gray(&facemirror::imageio::load_rgb(p).unwrap());
        let base = placements(0)[0];
        let pl: Vec<Placement> = (0..120)
            .map(|i| Placement {
                scale: 1.0 + 0.14 * (i as f64 / 20.0).sin(),
                x: base.x + 30.0 * (i as f64 / 13.0).sin(),
                ..base
            })
            .collect();
        let seq = MovingSequence::with_placements(&g, t, 100.0, k as u64, pl.clone());
        for cal in [0usize, 20] {
            let mut s = settings(true);
            s.calibrate_frames = cal;
            let mut tr = facemirror::track::Tracker::new(&lm, &fitter, model.neutral_params(), s);
            let (mut a, mut b, mut m) = (vec![], vec![], vec![]);
            for i in 0..120 {
                let r = tr.process(&seq.frame(i), i as u64, i as f64 / 30.0);
                if i >= 25 {
                    a.push(r.params.au[jaw] as f64);
                    b.push(pl[i].scale);
                    m.push(facemirror::track::mouth_opening(&r.points));
                }
            }
            let mn = a.iter().cloned().fold(f64::MAX, f64::min);
            let mx = a.iter().cloned().fold(f64::MIN, f64::max);
            println!("photo {k} cal {cal}: r(jaw, scale) {:.2} r(mouth pts, scale) {:.2} jaw {:.3}..{:.3}", facemirror::track::pearson(&a, &b), facemirror::track::pearson(&m, &b), mn, mx);
        }
    }
}
