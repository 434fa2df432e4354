//! Criterion benchmarks of the CANDIDE-3 fit on one core, on a real face's true points
//! (the first faces68/val face): a cold fit, a warm-started one (the next frame, points
//! moved by a pixel), and the dissertation's scheme on the same points for comparison —
//! 17 parameters (pose, 3 SUs, then 8 AUs) in two rounds, a forward-difference Jacobian,
//! no eye points, jaw points as fixed pairs.

use criterion::{criterion_group, criterion_main, Criterion};
use facemirror::candide::{CandideModel, Params};
use facemirror::data::DataDirs;
use facemirror::fit::{solve, CandideFitter, FitSettings, LmSettings, Residuals};
use nalgebra::{DMatrix, DVector};

/// The dissertation's parameterisation: pose then the named units.
struct Dissertation<'a> {
    fitter: &'a CandideFitter,
    base: Params,
    units: Vec<(bool, usize)>,
    obs: &'a [[f64; 2]],
    round_one: bool,
}

impl Dissertation<'_> {
    fn params(&self, t: &DVector<f64>) -> Params {
        let mut p = self.base.clone();
        if self.round_one {
            p.pose.rotation = glam::Vec3::new(t[0] as f32, t[1] as f32, t[2] as f32);
            p.pose.scale = t[3] as f32;
            p.pose.translation = glam::Vec3::new(t[4] as f32, t[5] as f32, 0.0);
        }
        let first = if self.round_one { 6 } else { 0 };
        for (k, &(is_au, i)) in self.units.iter().enumerate() {
            let v = t[first + k] as f32;
            if is_au {
                p.au[i] = v;
            } else {
                p.su[i] = v;
            }
        }
        p
    }
    fn rows(&self) -> Vec<usize> {
        (0..68).filter(|i| !(36..48).contains(i)).collect()
    }
}

impl Residuals for Dissertation<'_> {
    fn residual_count(&self) -> usize {
        2 * self.rows().len()
    }
    fn evaluate(&self, t: &DVector<f64>, r: &mut DVector<f64>, jac: Option<&mut DMatrix<f64>>) {
        let rows = self.rows();
        let res = |t: &DVector<f64>, out: &mut DVector<f64>| {
            let q = self.fitter.synthetic_points(&self.params(t));
            for (k, &i) in rows.iter().enumerate() {
                out[2 * k] = q[i][0] - self.obs[i][0];
                out[2 * k + 1] = q[i][1] - self.obs[i][1];
            }
        };
        res(t, r);
        if let Some(j) = jac {
            let mut tp = t.clone();
            let mut rp = DVector::zeros(r.len());
            for c in 0..t.len() {
                let h = 1e-6 * t[c].abs().max(1e-2);
                tp[c] = t[c] + h;
                res(&tp, &mut rp);
                for k in 0..r.len() {
                    j[(k, c)] = (rp[k] - r[k]) / h;
                }
                tp[c] = t[c];
            }
        }
    }
    fn clamp(&self, _t: &mut DVector<f64>) {}
}

/// Both rounds; returns the iterations of each.
fn dissertation_fit(f: &CandideFitter, model: &CandideModel, obs: &[[f64; 2]]) -> (usize, usize) {
    let sus = [
        "Head height",
        "Eyes vertical position",
        "Mouth vertical position",
    ];
    let pose = f.initial_pose(obs);
    let lm = LmSettings {
        max_iterations: 100,
        ..LmSettings::default()
    };
    let mut one = Dissertation {
        fitter: f,
        base: model.neutral_params(),
        units: sus
            .iter()
            .map(|n| (false, model.su_index(n).unwrap()))
            .collect(),
        obs,
        round_one: true,
    };
    let mut t = DVector::from_iterator(9, pose.iter().copied().chain([0.0; 3]));
    let r1 = solve(&one, &mut t, &lm);
    one.base = one.params(&t);
    let two = Dissertation {
        fitter: f,
        base: one.base.clone(),
        units: f.settings.driven_aus.iter().map(|&i| (true, i)).collect(),
        obs,
        round_one: false,
    };
    let mut t2 = DVector::zeros(two.units.len());
    let r2 = solve(&two, &mut t2, &lm);
    (r1.iterations, r2.iterations)
}

fn benches(c: &mut Criterion) {
    let data = DataDirs::new(None);
    let model = CandideModel::load(&data.candide().expect("candide")).expect("model");
    let f = CandideFitter::new(&model, FitSettings::new(&model));
    let dir = data
        .find("faces68/val.manifest.txt", "")
        .expect("faces68")
        .with_file_name("val");
    let mut pts_files: Vec<_> = std::fs::read_dir(&dir)
        .expect("val")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "pts"))
        .collect();
    pts_files.sort();
    let obs = facemirror::asm::read_pts(&pts_files[0]).expect("pts");
    let su = vec![0.0f32; model.sus.len()];
    let cold = f
        .fit(&obs, &su, facemirror::fit::History::NONE)
        .expect("fit");
    let next: Vec<[f64; 2]> = obs.iter().map(|p| [p[0] + 1.0, p[1] - 0.5]).collect();
    let warm = f
        .fit(&next, &su, facemirror::fit::History::after(&cold.params))
        .expect("fit");
    let (d1, d2) = dissertation_fit(&f, &model, &obs);
    eprintln!(
        "iterations: cold {}, warm {}, dissertation {} + {}",
        cold.report.iterations, warm.report.iterations, d1, d2
    );
    let mut group = c.benchmark_group("fit");
    group.bench_function("cold (pose + 8 AUs)", |b| {
        b.iter(|| f.fit(&obs, &su, facemirror::fit::History::NONE))
    });
    group.bench_function("warm (next frame)", |b| {
        b.iter(|| f.fit(&next, &su, facemirror::fit::History::after(&cold.params)))
    });
    group.bench_function("dissertation scheme (17 params, numeric, 2 rounds)", |b| {
        b.iter(|| dissertation_fit(&f, &model, &obs))
    });
    group.finish();
}

criterion_group! {
    name = fit_benches;
    config = Criterion::default().sample_size(30);
    targets = benches
}
criterion_main!(fit_benches);
