use facemirror::track::sequence::MovingSequence;
fn main() {
    let data = facemirror::data::DataDirs::new(None);
    let photos = facemirror::eval_track_cmd::val_photos(&data, 6).unwrap();
    for (k, (p, t)) in photos.iter().enumerate() {
        let g = facemirror::detect::to_gray(&facemirror::imageio::load_rgb(p).unwrap());
        let s = MovingSequence::new(&g, t, 90.0, k as u64);
        for i in [0usize, 100, 160] {
            s.frame(i).save(format!("/tmp/ex/s{k}_{i}.png")).unwrap();
        }
    }
}
