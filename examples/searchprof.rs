fn main() {
    let data = facemirror::data::DataDirs::new(None);
    let path = data.find("photos/codait_luciano.jpg", "").unwrap();
    let rgb = facemirror::imageio::load_rgb(&path).unwrap();
    let mut canvas = image::RgbImage::from_pixel(640, 480, image::Rgb([90, 90, 90]));
    let face = image::imageops::resize(&rgb, 300, 300, image::imageops::FilterType::Triangle);
    image::imageops::overlay(&mut canvas, &face, 170, 90);
    let gray = facemirror::detect::to_gray(&canvas);
    let lm = facemirror::track::FaceLandmarker::new(None).unwrap();
    let r = lm.run_gray(&gray);
    let pts = r.faces[0].fit.points.clone();
    let m = &lm.model;
    let t = std::time::Instant::now();
    let n = 300;
    let mut c = 0.0;
    for _ in 0..n {
        let pyr = facemirror::asm::ImagePyramid::new(&gray);
        let f = m.search(&pyr, &m.start_from_shape(&pts), 0);
        c += f.confidence;
    }
    println!(
        "{:.3} ms per pyramid+search ({c})",
        t.elapsed().as_secs_f64() * 1e3 / n as f64
    );
}
