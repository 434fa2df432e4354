//! OpenCV's `groupRectangles`: raw detections are split into classes of similar boxes,
//! each class of more than `min_neighbors` members becomes its average box, and boxes that
//! lie inside a much better-supported one are dropped.
//!
//! Two boxes are similar when every edge moves by at most
//! `δ = eps · (min(w₁, w₂) + min(h₁, h₂)) / 2`; classes are the transitive closure of
//! that relation (`eps = 0.2` in `detectMultiScale`).

use super::Rect;

fn similar(a: &Rect, b: &Rect, eps: f64) -> bool {
    let delta = eps * (a.w.min(b.w) + a.h.min(b.h)) as f64 * 0.5;
    let close = |p: i32, q: i32| ((p - q).abs() as f64) <= delta;
    close(a.x, b.x) && close(a.y, b.y) && close(a.x + a.w, b.x + b.w) && close(a.y + a.h, b.y + b.h)
}

fn find(parent: &mut [usize], mut i: usize) -> usize {
    while parent[i] != i {
        parent[i] = parent[parent[i]];
        i = parent[i];
    }
    i
}

/// Groups raw windows; returns each kept box with its number of raw windows.
pub fn group_rectangles(rects: &[Rect], min_neighbors: u32, eps: f64) -> Vec<(Rect, u32)> {
    if min_neighbors == 0 || rects.is_empty() {
        return rects.iter().map(|r| (*r, 1)).collect();
    }
    let n = rects.len();
    let mut parent: Vec<usize> = (0..n).collect();
    for i in 0..n {
        for j in i + 1..n {
            if similar(&rects[i], &rects[j], eps) {
                let (a, b) = (find(&mut parent, i), find(&mut parent, j));
                if a != b {
                    parent[a.max(b)] = a.min(b);
                }
            }
        }
    }
    // Classes numbered in order of their first member.
    let mut label = vec![usize::MAX; n];
    let mut sums: Vec<([i64; 4], u32)> = Vec::new();
    for (i, r) in rects.iter().enumerate() {
        let root = find(&mut parent, i);
        if label[root] == usize::MAX {
            label[root] = sums.len();
            sums.push(([0; 4], 0));
        }
        let c = &mut sums[label[root]];
        c.0[0] += r.x as i64;
        c.0[1] += r.y as i64;
        c.0[2] += r.w as i64;
        c.0[3] += r.h as i64;
        c.1 += 1;
    }
    let avg: Vec<(Rect, u32)> = sums
        .iter()
        .map(|(s, k)| {
            // OpenCV multiplies by a single-precision reciprocal and rounds half to even.
            let inv = 1.0f32 / *k as f32;
            let r = |v: i64| (v as f32 * inv).round_ties_even() as i32;
            (
                Rect {
                    x: r(s[0]),
                    y: r(s[1]),
                    w: r(s[2]),
                    h: r(s[3]),
                },
                *k,
            )
        })
        .collect();
    let t = min_neighbors;
    let mut out = Vec::new();
    for (i, (r1, n1)) in avg.iter().enumerate() {
        if *n1 <= t {
            continue;
        }
        let swallowed = avg.iter().enumerate().any(|(j, (r2, n2))| {
            if j == i || *n2 <= t {
                return false;
            }
            let dx = (r2.w as f64 * eps).round_ties_even() as i32;
            let dy = (r2.h as f64 * eps).round_ties_even() as i32;
            r1.x >= r2.x - dx
                && r1.y >= r2.y - dy
                && r1.x + r1.w <= r2.x + r2.w + dx
                && r1.y + r1.h <= r2.y + r2.h + dy
                && (*n2 > (*n1).max(3) || *n1 < 3)
        });
        if !swallowed {
            out.push((*r1, *n1));
        }
    }
    out
}
