use facemirror::detect::*;
fn main() {
    let data = facemirror::data::DataDirs::new(None);
    let photos = facemirror::eval_track_cmd::val_photos(&data, 40).unwrap();
    let chain = DetectorChain::standard().unwrap();
    let angles: Vec<i32> = (-8..=8).map(|k| k * 5).collect();
    let mut hits = vec![0; angles.len()];
    let mut t = std::time::Duration::ZERO;
    let mut nt = 0;
    for (p, pts) in &photos {
        let g = to_gray(&facemirror::imageio::load_rgb(p).unwrap());
        let c = facemirror::asm::centroid(pts);
        for (ai, &a) in angles.iter().enumerate() {
            let v = UprightView::new(&g, c, (a as f64).to_radians(), g.width(), g.height());
            let eq = equalize_hist(&v.image);
            let t0 = std::time::Instant::now();
            let f = detect(&chain.cascades[0].1, &eq, &chain.params);
            t += t0.elapsed();
            nt += 1;
            // face centre in the view = view centre
            let (mx, my) = (
                (g.width() as f64 - 1.0) / 2.0,
                (g.height() as f64 - 1.0) / 2.0,
            );
            if f.iter().any(|r| {
                ((r.x as f64 + r.w as f64 / 2.0) - mx).abs() < r.w as f64 * 0.3
                    && ((r.y as f64 + r.h as f64 / 2.0) - my).abs() < r.h as f64 * 0.4
            }) {
                hits[ai] += 1;
            }
        }
    }
    for (a, h) in angles.iter().zip(&hits) {
        println!("{a:4}: {h}/{}", photos.len());
    }
    println!("mean detect ms {:.1}", t.as_secs_f64() * 1e3 / nt as f64);
}
