//! The particle half of the stability check (the fluid half is the engines'
//! `check_stability`): a particle whose state is not finite, that has left the
//! box other than through the x wrap (periodic x or recycling), or that
//! overlaps another disk or a wall by more than half the smaller radius (the
//! contact model has failed: too soft a spring, too large a step, or a force
//! that runs away) stops the run.

use super::dem::{Domain, Particles};

/// Largest overlap, as a fraction of the smaller radius, a contact may reach.
/// Linear springs resolved as the case validation asks stay below a few percent;
/// at one half two disks' centres are within 1.5 radii.
pub const MAX_OVERLAP: f64 = 0.5;

/// What is wrong with a particle, lattice units.
#[derive(Debug, Clone, PartialEq)]
pub enum Bad {
    /// x, v or omega not finite.
    NotFinite { id: usize },
    /// Centre outside the box.
    Outside { id: usize },
    /// Two disks overlap by `overlap` (fraction of the smaller radius).
    Overlap { i: usize, j: usize, overlap: f64 },
    /// A disk overlaps a wall (0: y = 0, 1: y = ny) by `overlap` of its radius.
    WallOverlap {
        id: usize,
        wall: usize,
        overlap: f64,
    },
}

/// The first problem found, particle by particle (then pairs). `walls`: the
/// channel has walls at y = 0 and y = ny; `contacts`: disks collide (four-way)
/// and so must not interpenetrate; `wall_contacts`: disks collide with the walls.
pub fn first_bad(
    p: &Particles,
    d: &Domain,
    walls: bool,
    contacts: bool,
    wall_contacts: bool,
) -> Option<Bad> {
    for id in 0..p.len() {
        let finite =
            p.x[id].iter().chain(&p.v[id]).all(|v| v.is_finite()) && p.omega[id].is_finite();
        if !finite {
            return Some(Bad::NotFinite { id });
        }
    }
    for id in 0..p.len() {
        let [x, y] = p.x[id];
        let r = p.radius[id];
        // the DEM wraps x at the start of each step: one step's travel is allowed
        let x_ok = if d.periodic_x {
            x >= -d.nx && x <= 2.0 * d.nx
        } else {
            x >= -r && x <= d.nx + r
        };
        let y_ok = !walls || (0.0..=d.ny).contains(&y);
        if !(x_ok && y_ok) {
            return Some(Bad::Outside { id });
        }
        if walls && wall_contacts {
            for (wall, delta) in [(0, r - y), (1, r - (d.ny - y))] {
                if delta > MAX_OVERLAP * r {
                    return Some(Bad::WallOverlap {
                        id,
                        wall,
                        overlap: delta / r,
                    });
                }
            }
        }
    }
    if contacts {
        return worst_pair(p, d)
            .filter(|b| matches!(b, Bad::Overlap { overlap, .. } if *overlap > MAX_OVERLAP));
    }
    None
}

/// The pair with the largest overlap, found through bins of the largest
/// diameter (O(n)).
fn worst_pair(p: &Particles, d: &Domain) -> Option<Bad> {
    let n = p.len();
    if n < 2 {
        return None;
    }
    let rmax = p.radius.iter().cloned().fold(0.0f64, f64::max);
    let size = (2.0 * rmax).max(1.0);
    let nbx = ((d.nx / size).floor() as usize).clamp(1, 1 << 16);
    let nby = ((d.ny / size).floor() as usize).clamp(1, 1 << 16);
    let (wx, wy) = (d.nx / nbx as f64, d.ny / nby as f64);
    let bin = |x: [f64; 2]| -> (usize, usize) {
        let xw = if d.periodic_x {
            x[0].rem_euclid(d.nx)
        } else {
            x[0]
        };
        (
            ((xw / wx).floor().max(0.0) as usize).min(nbx - 1),
            ((x[1] / wy).floor().max(0.0) as usize).min(nby - 1),
        )
    };
    let mut heads = vec![usize::MAX; nbx * nby];
    let mut next = vec![usize::MAX; n];
    for (i, nx) in next.iter_mut().enumerate() {
        let (bx, by) = bin(p.x[i]);
        *nx = heads[by * nbx + bx];
        heads[by * nbx + bx] = i;
    }
    let mut worst: Option<Bad> = None;
    let mut worst_overlap = 0.0;
    for i in 0..n {
        let (bx, by) = bin(p.x[i]);
        for dy in -1i64..=1 {
            let yb = by as i64 + dy;
            if yb < 0 || yb >= nby as i64 {
                continue;
            }
            let mut seen = [usize::MAX; 3];
            for (k, dx) in (-1i64..=1).enumerate() {
                let mut xb = bx as i64 + dx;
                if d.periodic_x {
                    xb = xb.rem_euclid(nbx as i64);
                } else if xb < 0 || xb >= nbx as i64 {
                    continue;
                }
                let cell = yb as usize * nbx + xb as usize;
                if seen[..k].contains(&cell) {
                    continue;
                }
                seen[k] = cell;
                let mut j = heads[cell];
                while j != usize::MAX {
                    if j > i {
                        let mut sx = p.x[j][0] - p.x[i][0];
                        if d.periodic_x {
                            sx -= d.nx * (sx / d.nx).round();
                        }
                        let sy = p.x[j][1] - p.x[i][1];
                        let dist = (sx * sx + sy * sy).sqrt();
                        let rs = p.radius[i] + p.radius[j];
                        let ov = (rs - dist) / p.radius[i].min(p.radius[j]);
                        if ov > worst_overlap {
                            worst_overlap = ov;
                            worst = Some(Bad::Overlap { i, j, overlap: ov });
                        }
                    }
                    j = next[j];
                }
            }
        }
    }
    worst
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::particles::dem::Motion;

    fn two(x0: [f64; 2], x1: [f64; 2]) -> Particles {
        let mut p = Particles::default();
        p.push(x0, [0.0; 2], 0.0, 4.0, 2.0, Motion::Free);
        p.push(x1, [0.0; 2], 0.0, 4.0, 2.0, Motion::Free);
        p
    }

    const D: Domain = Domain {
        nx: 100.0,
        ny: 40.0,
        periodic_x: true,
    };

    #[test]
    fn each_kind_of_bad_state_is_found() {
        assert_eq!(
            first_bad(&two([10.0, 20.0], [30.0, 20.0]), &D, true, true, true),
            None
        );
        let mut p = two([10.0, 20.0], [30.0, 20.0]);
        p.v[1][0] = f64::NAN;
        assert_eq!(
            first_bad(&p, &D, true, true, true),
            Some(Bad::NotFinite { id: 1 })
        );
        let p = two([10.0, 20.0], [30.0, -3.0]);
        assert_eq!(
            first_bad(&p, &D, true, true, true),
            Some(Bad::Outside { id: 1 })
        );
        // without walls (periodic y is not a particle box) y is not checked
        assert_eq!(first_bad(&p, &D, false, false, false), None);
        let p = two([10.0, 20.0], [30.0, 1.0]);
        assert_eq!(
            first_bad(&p, &D, true, true, true),
            Some(Bad::WallOverlap {
                id: 1,
                wall: 0,
                overlap: 0.75
            })
        );
        // centres 3 apart, radii 4 + 4: overlap 5 / 4; across the periodic edge too
        for (a, b) in [([10.0, 20.0], [13.0, 20.0]), ([1.0, 20.0], [98.0, 20.0])] {
            let p = two(a, b);
            assert_eq!(
                first_bad(&p, &D, true, true, true),
                Some(Bad::Overlap {
                    i: 0,
                    j: 1,
                    overlap: 1.25
                })
            );
            // two-way: disks pass through each other
            assert_eq!(first_bad(&p, &D, true, false, true), None);
        }
    }

    /// The binned search finds the worst pair that a brute-force search finds.
    #[test]
    fn worst_pair_matches_brute_force() {
        let mut p = Particles::default();
        let mut s = 12345u64;
        let mut rnd = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        for _ in 0..300 {
            let x = [rnd() * 100.0, rnd() * 40.0];
            let r = 0.5 + 2.0 * rnd();
            p.push(x, [0.0; 2], 0.0, r, 1.0, Motion::Free);
        }
        let mut want = 0.0f64;
        for i in 0..p.len() {
            for j in i + 1..p.len() {
                let mut sx = p.x[j][0] - p.x[i][0];
                sx -= D.nx * (sx / D.nx).round();
                let sy = p.x[j][1] - p.x[i][1];
                let ov = (p.radius[i] + p.radius[j] - (sx * sx + sy * sy).sqrt())
                    / p.radius[i].min(p.radius[j]);
                want = want.max(ov);
            }
        }
        let Some(Bad::Overlap { overlap, .. }) = worst_pair(&p, &D) else {
            panic!("no pair found")
        };
        assert_eq!(overlap, want);
    }
}
