//! Solid fraction of a sphere in each cell of the 3D lattice, for the partially
//! saturated cells method (the 3D twin of `geometry`; docs/DESIGN.md, "3D").
//!
//! Cell `(x, y, z)` is the unit cube `[x, x + 1] x [y, y + 1] x [z, z + 1]`,
//! linear index `(z ny + y) nx + x`. Two methods:
//!
//! * [`SphereFractionMethod::Plane`] (the default): the cell cut by the plane
//!   tangent to the sphere nearest to the cell centre, its volume exact
//!   ([`plane_cut_volume`]): with `d` the distance of the cell centre from
//!   the sphere's centre and `n = d / |d|`, the fraction of the cube
//!   `n . (x - x_cell) < r - |d|`. A plane overestimates a convex body: summed
//!   over a sphere, the cut of every cube (the cube's projection on `n` has
//!   the variance 1/12 whatever `n`) gives the volume of a sphere of radius
//!   `r + 1/(12 r)` to first order, so the plane is placed at `r - 1/(12 r)`.
//!   No loop, one square root and one division; its error against fine
//!   supersampling is measured in tests/spheres3d.rs and docs/VALIDATION.md
//!   ("3D spheres").
//! * [`SphereFractionMethod::Supersample`]: `n^3` sample points at the
//!   sub-cell centres. A cell whose nearest point lies at or beyond `r` is 0 and
//!   one whose farthest corner lies within `r` is 1 without sampling.

/// How the covered fraction of a cell is computed for a sphere.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SphereFractionMethod {
    /// The cube cut by the tangent plane, curvature-corrected (module doc).
    Plane,
    /// `n^3` sample points at the sub-cell centres (`n = 0` is treated as 1).
    Supersample { n: u32 },
}

impl Default for SphereFractionMethod {
    /// The plane: closer to 32^3-point supersampling than 4^3-point
    /// supersampling is, per cell (tests/spheres3d.rs), at the cost of one
    /// square root per cell instead of 64 samples per surface cell.
    fn default() -> Self {
        SphereFractionMethod::Plane
    }
}

/// `T(t)`, the second antiderivative of `clamp(t / m, 0, 1)` (0 for t <= 0),
/// of which [`plane_cut_volume`] takes differences.
#[inline]
fn t2(t: f64, m: f64) -> f64 {
    if t <= 0.0 {
        0.0
    } else if t < m {
        t * t * t / (6.0 * m)
    } else {
        0.5 * t * t - 0.5 * m * t + m * m / 6.0
    }
}

/// `R(t)`, the first antiderivative of `clamp(t / m, 0, 1)` (0 for t <= 0).
#[inline]
fn t1(t: f64, m: f64) -> f64 {
    if t <= 0.0 {
        0.0
    } else if t < m {
        t * t / (2.0 * m)
    } else {
        t - 0.5 * m
    }
}

/// Volume of the unit cube `[0, 1]^3` where `m . u < alpha`, for `m >= 0`
/// componentwise with `|m| = 1`: the integral over the cube's two smaller
/// directions (a, b) of `clamp((alpha - a u_a - b u_b) / c, 0, 1)`, c the
/// largest component (at least 1/sqrt 3, so nothing is divided by a small
/// number but the differences below, which fall back to a midpoint form when
/// a or b is under 1e-5: an error below 1e-10).
pub fn plane_cut_volume(m: [f64; 3], alpha: f64) -> f64 {
    let mut m = m;
    m.sort_by(|x, y| x.total_cmp(y));
    let [a, b, c] = m;
    if alpha <= 0.0 {
        return 0.0;
    }
    if alpha >= a + b + c {
        return 1.0;
    }
    const SMALL: f64 = 1e-5;
    let v = if a >= SMALL {
        (t2(alpha, c) - t2(alpha - b, c) - t2(alpha - a, c) + t2(alpha - a - b, c)) / (a * b)
    } else if b >= SMALL {
        let beta = alpha - 0.5 * a;
        (t1(beta, c) - t1(beta - b, c)) / b
    } else {
        ((alpha - 0.5 * (a + b)) / c).clamp(0.0, 1.0)
    };
    v.clamp(0.0, 1.0)
}

/// Fractions below this are not listed (as in 2D, `geometry::MIN_FRACTION`).
pub use super::geometry::MIN_FRACTION;

/// Covered fraction of cell `(x, y, z)` (its lower corner) for the sphere of
/// centre `c` and radius `r`, in the cell's own coordinates (no wrapping).
pub fn sphere_cell_fraction(
    method: SphereFractionMethod,
    c: [f64; 3],
    r: f64,
    cell: [i64; 3],
) -> f64 {
    let lo: [f64; 3] = std::array::from_fn(|a| cell[a] as f64 - c[a]);
    let n = match method {
        SphereFractionMethod::Plane => {
            let d: [f64; 3] = std::array::from_fn(|a| lo[a] + 0.5);
            let dist = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            let s0 = r - 1.0 / (12.0 * r) - dist;
            if dist == 0.0 {
                return if s0 > 0.0 { 1.0 } else { 0.0 };
            }
            let m = d.map(|v| v.abs() / dist);
            return plane_cut_volume(m, s0 + 0.5 * (m[0] + m[1] + m[2]));
        }
        SphereFractionMethod::Supersample { n } => n.max(1),
    };
    // nearest and farthest points of the cube from the centre
    let (mut near, mut far) = (0.0, 0.0);
    for &l in &lo {
        let h = l + 1.0;
        let nearest = if l > 0.0 {
            l
        } else if h < 0.0 {
            h
        } else {
            0.0
        };
        let f = l.abs().max(h.abs());
        near += nearest * nearest;
        far += f * f;
    }
    if near >= r * r {
        return 0.0;
    }
    if far <= r * r {
        return 1.0;
    }
    let h = 1.0 / n as f64;
    let mut inside = 0u64;
    for k in 0..n {
        let dz = lo[2] + (k as f64 + 0.5) * h;
        for j in 0..n {
            let dy = lo[1] + (j as f64 + 0.5) * h;
            let ryz = dz * dz + dy * dy;
            for i in 0..n {
                let dx = lo[0] + (i as f64 + 0.5) * h;
                if ryz + dx * dx < r * r {
                    inside += 1;
                }
            }
        }
    }
    inside as f64 / (n as f64).powi(3)
}

/// Appends `(cell index, fraction)` for every cell of the `dims` lattice that
/// the sphere covers by at least [`MIN_FRACTION`], visiting its bounding box in
/// z, then y, then x order (unwrapped coordinates increasing). Along a periodic
/// axis cells wrap; along the others, cells outside the lattice are skipped.
/// The sphere is assumed narrower than a periodic axis (`2 r + 3 <= n`),
/// otherwise a cell can be listed twice.
pub fn covered_cells3(
    method: SphereFractionMethod,
    c: [f64; 3],
    r: f64,
    dims: [usize; 3],
    periodic: [bool; 3],
    out: &mut Vec<(usize, f64)>,
) {
    if r.is_nan() || r <= 0.0 || dims.contains(&0) || c.iter().any(|v| !v.is_finite()) {
        return;
    }
    // the plane reaches beyond the sphere, to d = r + sqrt(3)/2 at most
    let reach = match method {
        SphereFractionMethod::Plane => r + 0.5 * 3f64.sqrt(),
        SphereFractionMethod::Supersample { .. } => r,
    };
    // along a closed axis clipped to the lattice (as the kernel's sphere_box):
    // a sphere far outside lists nothing and costs nothing
    let range = |a: usize| {
        let (lo, hi) = (
            (c[a] - reach).floor() as i64,
            ((c[a] + reach).ceil() as i64).saturating_sub(1),
        );
        if periodic[a] {
            (lo, hi)
        } else {
            (lo.max(0), hi.min(dims[a] as i64 - 1))
        }
    };
    let wrap = |v: i64, a: usize| -> Option<usize> {
        let n = dims[a] as i64;
        if periodic[a] {
            Some(v.rem_euclid(n) as usize)
        } else if (0..n).contains(&v) {
            Some(v as usize)
        } else {
            None
        }
    };
    let ((x0, x1), (y0, y1), (z0, z1)) = (range(0), range(1), range(2));
    for z in z0..=z1 {
        let Some(zw) = wrap(z, 2) else { continue };
        for y in y0..=y1 {
            let Some(yw) = wrap(y, 1) else { continue };
            for x in x0..=x1 {
                let Some(xw) = wrap(x, 0) else { continue };
                let f = sphere_cell_fraction(method, c, r, [x, y, z]);
                if f >= MIN_FRACTION {
                    out.push(((zw * dims[1] + yw) * dims[0] + xw, f));
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    /// A sphere's fractions sum to its volume: supersampling to the error of a
    /// midpoint rule on the surface cells (1e-3 relative at r = 6 with 16^3
    /// points, measured 2e-4), the plane within 1e-3 (its curvature term
    /// removed; measured in tests/spheres3d.rs against supersampling).
    #[test]
    fn fractions_sum_to_the_volume() {
        let (r, c) = (6.0, [16.3, 15.8, 16.55]);
        let v = 4.0 / 3.0 * PI * r * r * r;
        for (m, tol) in [
            (SphereFractionMethod::Supersample { n: 16 }, 1e-3),
            (SphereFractionMethod::Plane, 1e-3),
        ] {
            let mut out = Vec::new();
            covered_cells3(m, c, r, [32, 32, 32], [false; 3], &mut out);
            let s: f64 = out.iter().map(|c| c.1).sum();
            assert!((s / v - 1.0).abs() < tol, "{m:?}: {s} against {v}");
        }
    }

    /// The plane's cut of the cube against a midpoint rule over the cube's
    /// face across the largest component (256^2 columns, each column's height
    /// below the plane exact), for normals of every kind (along an axis, in a
    /// face plane, oblique, nearly along an axis) and planes across the cube,
    /// and the symmetry V(alpha) + V(|m|_1 - alpha) = 1. Tolerance 1e-4: the
    /// midpoint rule of a piecewise-linear function errs at its kinks, by
    /// about h^2 = 1.5e-5 here.
    #[test]
    fn plane_cut_volume_against_quadrature() {
        let normals: [[f64; 3]; 6] = [
            [0.0, 0.0, 1.0],
            [0.6, 0.8, 0.0],
            [1e-7, 0.6, 0.8],
            [1e-7, 2e-7, 1.0],
            [0.3, 0.5, 0.8124],
            [0.577, 0.577, 0.578],
        ];
        for m in normals {
            let len = (m[0] * m[0] + m[1] * m[1] + m[2] * m[2]).sqrt();
            let m = m.map(|v| v / len);
            let sum = m[0] + m[1] + m[2];
            for k in 0..=10 {
                let alpha = sum * k as f64 / 10.0;
                let n = 256;
                let mut sorted = m;
                sorted.sort_by(|x, y| x.total_cmp(y));
                let [ma, mb, mc] = sorted;
                let mut quad = 0.0;
                for i in 0..n {
                    for j in 0..n {
                        let (ua, ub) = ((i as f64 + 0.5) / n as f64, (j as f64 + 0.5) / n as f64);
                        quad += ((alpha - ma * ua - mb * ub) / mc).clamp(0.0, 1.0);
                    }
                }
                let counted = quad / (n * n) as f64;
                let v = plane_cut_volume(m, alpha);
                assert!(
                    (v - counted).abs() < 1e-4,
                    "{m:?} alpha {alpha}: {v} against {counted}"
                );
                let w = plane_cut_volume(m, sum - alpha);
                assert!((v + w - 1.0).abs() < 1e-9, "{m:?} alpha {alpha}: {v} + {w}");
            }
        }
    }

    /// Across a periodic face the cells wrap and the sum is unchanged; on a
    /// closed axis the part beyond the lattice is dropped.
    #[test]
    fn periodic_axes_wrap() {
        let m = SphereFractionMethod::Plane;
        let mut inside = Vec::new();
        covered_cells3(
            m,
            [10.2, 10.4, 10.1],
            3.2,
            [20, 20, 20],
            [true; 3],
            &mut inside,
        );
        let mut across = Vec::new();
        covered_cells3(
            m,
            [0.2, 19.4, 10.1],
            3.2,
            [20, 20, 20],
            [true; 3],
            &mut across,
        );
        let sum = |v: &[(usize, f64)]| v.iter().map(|c| c.1).sum::<f64>();
        // the same offsets from the lattice: the same fractions, in another order
        assert!(
            (sum(&inside) - sum(&across)).abs() < 1e-12,
            "{} {} {} {}",
            sum(&inside),
            sum(&across),
            inside.len(),
            across.len()
        );
        assert!(across.iter().all(|&(c, _)| c < 8000));
        let mut cut = Vec::new();
        covered_cells3(
            m,
            [0.2, 10.4, 10.1],
            3.2,
            [20, 20, 20],
            [false; 3],
            &mut cut,
        );
        assert!(sum(&cut) < 0.6 * sum(&inside));
    }
}
