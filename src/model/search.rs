//! The crate's derivative-free searches, for likelihoods of a few parameters whose
//! gradients are not worth deriving: Nelder–Mead with restarts (the star-camera
//! headline's fit, [`crate::eval::six_state`], and the filter's noise fit,
//! [`crate::calib::noise_fit`]) and a grid, pattern search and Newton
//! polish in a 2-D box (the two-state model's per-axis fit, [`crate::eval::smoother`]).
//! Deterministic: the same start gives the same point. Levenberg–Marquardt, for
//! least squares with Jacobians, is [`crate::calib::lm`].

/// Nelder–Mead on `f` from `start` with initial steps `step` (standard coefficients),
/// until the simplex's values agree to `tolerance` or `max_evaluations`. Returns the best
/// point, its value and the evaluations used.
pub fn nelder_mead<const D: usize>(
    f: &mut dyn FnMut(&[f64; D]) -> f64,
    start: [f64; D],
    step: f64,
    max_evaluations: usize,
    tolerance: f64,
) -> ([f64; D], f64, usize) {
    let mut evaluations = 0;
    let mut eval = |x: &[f64; D], evaluations: &mut usize| {
        *evaluations += 1;
        let v = f(x);
        if v.is_finite() { v } else { f64::INFINITY }
    };
    let mut simplex: Vec<([f64; D], f64)> = Vec::with_capacity(D + 1);
    simplex.push((start, eval(&start, &mut evaluations)));
    for i in 0..D {
        let mut x = start;
        x[i] += step;
        simplex.push((x, eval(&x, &mut evaluations)));
    }
    while evaluations < max_evaluations {
        simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
        let (best, worst) = (simplex[0].1, simplex[D].1);
        if (worst - best).abs() < tolerance {
            break;
        }
        let mut centroid = [0.0; D];
        for (x, _) in &simplex[..D] {
            for (c, v) in centroid.iter_mut().zip(x) {
                *c += v / D as f64;
            }
        }
        let towards = |t: f64| {
            let mut y = [0.0; D];
            for ((y, c), w) in y.iter_mut().zip(&centroid).zip(&simplex[D].0) {
                *y = c + t * (w - c);
            }
            y
        };
        let reflected = towards(-1.0);
        let fr = eval(&reflected, &mut evaluations);
        if fr < simplex[0].1 {
            let expanded = towards(-2.0);
            let fe = eval(&expanded, &mut evaluations);
            simplex[D] = if fe < fr {
                (expanded, fe)
            } else {
                (reflected, fr)
            };
        } else if fr < simplex[D - 1].1 {
            simplex[D] = (reflected, fr);
        } else {
            let contracted = if fr < simplex[D].1 {
                towards(-0.5)
            } else {
                towards(0.5)
            };
            let fc = eval(&contracted, &mut evaluations);
            if fc < fr.min(simplex[D].1) {
                simplex[D] = (contracted, fc);
            } else {
                let x0 = simplex[0].0;
                for point in simplex.iter_mut().skip(1) {
                    for (v, &best) in point.0.iter_mut().zip(&x0) {
                        *v = best + 0.5 * (*v - best);
                    }
                    point.1 = eval(&point.0, &mut evaluations);
                }
            }
        }
    }
    simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
    (simplex[0].0, simplex[0].1, evaluations)
}

/// Where [`nelder_mead_restarts`] stops: NLL differences well below what moves an
/// estimate (a change of 1e-3 in NLL moves the star-camera headline by far less than
/// 0.01″).
pub const TOLERANCE: f64 = 1e-6;

/// Cycles of Nelder–Mead restarts (initial steps 1 and 0.3) on `nll` from `start`, at
/// most four, until a cycle improves it by less than [`TOLERANCE`]; the best point, its
/// value and the evaluations used.
pub fn nelder_mead_restarts<const D: usize>(
    nll: &mut dyn FnMut(&[f64; D]) -> f64,
    start: [f64; D],
) -> ([f64; D], f64, usize) {
    let (mut best, mut best_value, mut evaluations) = (start, nll(&start), 1);
    for _ in 0..4 {
        let before = best_value;
        for step in [1.0, 0.3] {
            let (x, value, used) = nelder_mead(nll, best, step, 1500, TOLERANCE);
            evaluations += used;
            if value < best_value {
                (best, best_value) = (x, value);
            }
        }
        if before - best_value < TOLERANCE {
            break;
        }
    }
    (best, best_value, evaluations)
}

/// Minimises `f` over a box in (x, y): a 25 × 25 grid, then a pattern search (the
/// axes and the diagonals, for the ridge a and q trade along) that halves its step
/// until it is below 1e-6 of the box.
pub fn grid_pattern_newton(
    f: &dyn Fn(f64, f64) -> f64,
    x: (f64, f64),
    y: (f64, f64),
) -> (f64, f64, f64) {
    const N: usize = 25;
    let at = |r: (f64, f64), k: usize| r.0 + (r.1 - r.0) * k as f64 / (N - 1) as f64;
    let mut best = (f64::INFINITY, x.0, y.0);
    for i in 0..N {
        for j in 0..N {
            let (u, v) = (at(x, i), at(y, j));
            let value = f(u, v);
            if value < best.0 {
                best = (value, u, v);
            }
        }
    }
    let (mut hx, mut hy) = ((x.1 - x.0) / (N - 1) as f64, (y.1 - y.0) / (N - 1) as f64);
    let (min_x, min_y) = ((x.1 - x.0) * 1e-6, (y.1 - y.0) * 1e-6);
    while hx > min_x || hy > min_y {
        let mut moved = false;
        for (dx, dy) in [
            (hx, 0.0),
            (-hx, 0.0),
            (0.0, hy),
            (0.0, -hy),
            (hx, hy),
            (-hx, -hy),
            (hx, -hy),
            (-hx, hy),
        ] {
            let (u, v) = ((best.1 + dx).clamp(x.0, x.1), (best.2 + dy).clamp(y.0, y.1));
            let value = f(u, v);
            if value < best.0 {
                best = (value, u, v);
                moved = true;
            }
        }
        if !moved {
            hx *= 0.5;
            hy *= 0.5;
        }
    }
    newton(f, best, x, y)
}

/// Newton steps on `f` from `start` with central-difference derivatives (h = 1e-3),
/// backtracking, inside the box: the ridge along which a and q trade is narrow.
fn newton(
    f: &dyn Fn(f64, f64) -> f64,
    start: (f64, f64, f64),
    x: (f64, f64),
    y: (f64, f64),
) -> (f64, f64, f64) {
    const H: f64 = 1e-3;
    let mut best = start;
    for _ in 0..30 {
        let (v, u, w) = best;
        let (fx1, fx0) = (f(u + H, w), f(u - H, w));
        let (fy1, fy0) = (f(u, w + H), f(u, w - H));
        let g = [(fx1 - fx0) / (2.0 * H), (fy1 - fy0) / (2.0 * H)];
        let hxx = (fx1 - 2.0 * v + fx0) / (H * H);
        let hyy = (fy1 - 2.0 * v + fy0) / (H * H);
        let hxy =
            (f(u + H, w + H) - f(u + H, w - H) - f(u - H, w + H) + f(u - H, w - H)) / (4.0 * H * H);
        let det = hxx * hyy - hxy * hxy;
        let step = if hxx > 0.0 && det > 0.0 {
            [
                (hyy * g[0] - hxy * g[1]) / det,
                (hxx * g[1] - hxy * g[0]) / det,
            ]
        } else {
            [g[0] * 1e-3, g[1] * 1e-3]
        };
        let mut t = 1.0;
        let mut moved = false;
        for _ in 0..20 {
            let (nu, nw) = (
                (u - t * step[0]).clamp(x.0, x.1),
                (w - t * step[1]).clamp(y.0, y.1),
            );
            let value = f(nu, nw);
            if value < v {
                best = (value, nu, nw);
                moved = true;
                break;
            }
            t *= 0.5;
        }
        if !moved || (v - best.0) < 1e-10 {
            break;
        }
    }
    best
}
