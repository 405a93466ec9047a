//! Seeded initial placement, never overlapping and clear of the walls, from a
//! SplitMix64 generator so that the same seed gives the same particles on every
//! machine and version: a jittered lattice (a regular grid of sites with a set
//! randomness, as the paper places its particles "with some randomness"), or
//! random sequential addition (uniform random centres, each kept if it clears
//! every disk placed before it; Widom 1966, Feder 1980).

/// SplitMix64 (Steele, Lea & Flood 2014): tiny, fast, fully reproducible.
#[derive(Debug, Clone)]
pub struct SplitMix64(pub u64);

impl SplitMix64 {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Where disks are drawn, lattice units: centres in [x0, x1] x [y0, y1] less
/// the radius (each disk inside the box), and at least `gap` between the
/// surfaces of two disks. `wrap`: the box spans a periodic x of that length
/// (centres anywhere in [x0, x1), distances across the wrap).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Region {
    pub x0: f64,
    pub x1: f64,
    pub y0: f64,
    pub y1: f64,
    pub gap: f64,
    pub wrap: Option<f64>,
}

/// The area fraction random sequential addition of equal disks reaches when
/// no further disk fits (the jamming limit; Hinrichsen, Feder & Jossang 1986,
/// J. Stat. Phys. 44, 793: 0.547).
pub const RSA_JAMMING: f64 = 0.547;

/// Attempts random sequential addition makes per disk before it gives up.
pub const RSA_ATTEMPTS_PER_DISK: usize = 2000;

/// Centres of disks of radii `radii` in `reg` by random sequential addition, in
/// the order given: uniform random centres, each kept if it keeps `reg.gap`
/// from every disk kept before. A grid of cells of side >= 2 r_max + gap finds
/// the disks near a candidate, so an attempt costs a look at 9 cells. Gives up
/// after `RSA_ATTEMPTS_PER_DISK` attempts a disk with (placed so far, attempts).
pub fn random_sequential(
    radii: &[f64],
    reg: Region,
    seed: u64,
) -> Result<Vec<[f64; 2]>, (usize, usize)> {
    let count = radii.len();
    let r = radii.iter().copied().fold(0.0, f64::max);
    let (cx0, cx1) = match reg.wrap {
        Some(_) => (reg.x0, reg.x1),
        None => (reg.x0 + r, reg.x1 - r),
    };
    let (cy0, cy1) = (reg.y0 + r, reg.y1 - r);
    if count == 0 {
        return Ok(vec![]);
    }
    if !(cx1 > cx0 && cy1 > cy0) {
        return Err((0, 0));
    }
    let reach = 2.0 * r + reg.gap;
    let side = reach.max(1e-9);
    let bx = (((cx1 - cx0) / side).floor() as usize).clamp(1, 1 << 16);
    let by = (((cy1 - cy0) / side).floor() as usize).clamp(1, 1 << 16);
    let (sx, sy) = ((cx1 - cx0) / bx as f64, (cy1 - cy0) / by as f64);
    let mut bins: Vec<Vec<u32>> = vec![Vec::new(); bx * by];
    let bin = |x: f64, y: f64| {
        let i = (((x - cx0) / sx) as usize).min(bx - 1);
        let j = (((y - cy0) / sy) as usize).min(by - 1);
        (i, j)
    };
    let mut rng = SplitMix64(seed);
    let mut out: Vec<[f64; 2]> = Vec::with_capacity(count);
    let budget = RSA_ATTEMPTS_PER_DISK.saturating_mul(count);
    let mut attempts = 0;
    while out.len() < count {
        if attempts == budget {
            return Err((out.len(), attempts));
        }
        attempts += 1;
        // the box of this disk's centre (the bins' box less the margin it leaves)
        let ri = radii[out.len()];
        let (m, mx) = (r - ri, if reg.wrap.is_some() { 0.0 } else { r - ri });
        let c = [
            cx0 - mx + rng.uniform() * (cx1 - cx0 + 2.0 * mx),
            cy0 - m + rng.uniform() * (cy1 - cy0 + 2.0 * m),
        ];
        let (i, j) = bin(c[0], c[1]);
        let clear = (j.saturating_sub(1)..=(j + 1).min(by - 1)).all(|jj| {
            (-1i64..=1).all(|di| {
                let ii = i as i64 + di;
                let ii = match reg.wrap {
                    Some(_) => ii.rem_euclid(bx as i64) as usize,
                    None if ii < 0 || ii >= bx as i64 => return true,
                    None => ii as usize,
                };
                bins[jj * bx + ii].iter().all(|&k| {
                    let q = out[k as usize];
                    let mut dx = c[0] - q[0];
                    if let Some(len) = reg.wrap {
                        dx -= len * (dx / len).round();
                    }
                    let dy = c[1] - q[1];
                    let lim = ri + radii[k as usize] + reg.gap;
                    dx * dx + dy * dy >= lim * lim
                })
            })
        });
        if clear {
            bins[j * bx + i].push(out.len() as u32);
            out.push(c);
        }
    }
    Ok(out)
}

/// Centres of disks of radii `radii` in [x0, x1] x [y0, y1] (lattice units):
/// the region is cut into a grid of sites whose aspect matches the region, one
/// disk per site, displaced from the site centre by `randomness` times the free
/// room of the site (what a site holds beyond the largest disk and `gap`).
/// Errors when the sites are too small for the disks.
pub fn jittered_lattice(
    radii: &[f64],
    [x0, x1, y0, y1]: [f64; 4],
    gap: f64,
    randomness: f64,
    seed: u64,
) -> Result<Vec<[f64; 2]>, String> {
    let count = radii.len();
    let r = radii.iter().copied().fold(0.0, f64::max);
    if count == 0 {
        return Ok(vec![]);
    }
    let (w, h) = (x1 - x0, y1 - y0);
    // columns x rows >= count with sites as square as possible
    let cols = ((count as f64 * w / h).sqrt().ceil() as usize).max(1);
    let rows = count.div_ceil(cols);
    let (sw, sh) = (w / cols as f64, h / rows as f64);
    let room_x = sw - 2.0 * r - gap;
    let room_y = sh - 2.0 * r - gap;
    if room_x < 0.0 || room_y < 0.0 {
        return Err(format!(
            "{count} disks of diameter {:.2} cells do not fit apart in a {cols} x {rows} grid of {sw:.2} x {sh:.2} cell sites",
            2.0 * r
        ));
    }
    let mut rng = SplitMix64(seed);
    // choose which sites are used when rows*cols > count: spread them evenly
    let sites = rows * cols;
    let mut out = Vec::with_capacity(count);
    for k in 0..count {
        let site = k * sites / count;
        let (c, row) = (site % cols, site / cols);
        let cx = x0 + (c as f64 + 0.5) * sw + randomness * (rng.uniform() - 0.5) * room_x;
        let cy = y0 + (row as f64 + 0.5) * sh + randomness * (rng.uniform() - 0.5) * room_y;
        out.push([cx, cy]);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Same seed, same particles; no overlaps, nothing through a wall.
    #[test]
    fn placement_is_reproducible_and_disjoint() {
        let reg = [100.0, 3900.0, 0.5, 999.5];
        let a = jittered_lattice(&[2.5; 64], reg, 1.0, 1.0, 7).unwrap();
        let b = jittered_lattice(&[2.5; 64], reg, 1.0, 1.0, 7).unwrap();
        assert_eq!(a, b);
        for (i, p) in a.iter().enumerate() {
            assert!(p[1] > 2.5 && p[1] < 997.5 && p[0] > 102.5 && p[0] < 3897.5);
            for q in &a[..i] {
                let d = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt();
                assert!(d > 5.0, "overlap {d}");
            }
        }
        assert!(jittered_lattice(&[20.0; 1000], [0.0, 100.0, 0.5, 99.5], 1.0, 0.5, 1).is_err());
    }

    /// Every pair at least 2 r + gap apart (brute force, across the wrap too),
    /// every disk inside its box, the same disks for the same seed.
    #[test]
    fn random_sequential_keeps_the_gap() {
        for wrap in [None, Some(300.0)] {
            let reg = Region {
                x0: 0.0,
                x1: 300.0,
                y0: 10.0,
                y1: 90.0,
                gap: 1.5,
                wrap,
            };
            let a = random_sequential(&[2.5; 200], reg, 3).unwrap();
            assert_eq!(a, random_sequential(&[2.5; 200], reg, 3).unwrap());
            assert_ne!(a, random_sequential(&[2.5; 200], reg, 4).unwrap());
            for (i, p) in a.iter().enumerate() {
                assert!(p[1] >= 12.5 && p[1] <= 87.5, "{p:?}");
                if wrap.is_none() {
                    assert!(p[0] >= 2.5 && p[0] <= 297.5, "{p:?}");
                }
                for q in &a[..i] {
                    let mut dx = p[0] - q[0];
                    if wrap.is_some() {
                        dx -= 300.0 * (dx / 300.0).round();
                    }
                    let d = (dx * dx + (p[1] - q[1]).powi(2)).sqrt();
                    assert!(d >= 6.5 - 1e-12, "{d} between {p:?} and {q:?}");
                }
            }
        }
    }

    /// Random sequential addition stops short of a fraction above its jamming
    /// limit (0.547) and reaches one well below it. A 200 x 200 box of 5-cell
    /// disks holds about 1600 disks of area fraction 0.50: RSA with 2000
    /// attempts a disk reaches 0.45 (about 0.98 of the limit's count needs
    /// attempts ~ (1 - theta / theta_inf)^-2 per disk, within budget at 0.45
    /// and not at 0.60, which no packing of this kind reaches).
    #[test]
    fn random_sequential_reaches_below_jamming_and_not_above() {
        let reg = Region {
            x0: 0.0,
            x1: 200.0,
            y0: 0.0,
            y1: 200.0,
            gap: 0.0,
            wrap: Some(200.0),
        };
        let area = 200.0 * 200.0;
        let disk = std::f64::consts::PI * 2.5 * 2.5;
        let n = |phi: f64| (phi * area / disk).round() as usize;
        assert_eq!(
            random_sequential(&vec![2.5; n(0.45)], reg, 1)
                .unwrap()
                .len(),
            n(0.45)
        );
        let (placed, attempts) = random_sequential(&vec![2.5; n(0.60)], reg, 1).unwrap_err();
        assert_eq!(attempts, RSA_ATTEMPTS_PER_DISK * n(0.60));
        let reached = placed as f64 * disk / area;
        assert!(reached > 0.45 && reached < RSA_JAMMING, "reached {reached}");
    }
}
