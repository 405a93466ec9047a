//! The D2Q9 velocity set, its weights and the equilibrium (Qian, d'Humieres &
//! Lallemand 1992), in the numbering of docs/DESIGN.md. Lattice units: dx = dt = 1,
//! c_s^2 = 1/3.

/// Number of discrete velocities.
pub const Q: usize = 9;
/// x components of the lattice velocities c_i.
pub const CX: [i32; Q] = [0, 1, 0, -1, 0, 1, -1, -1, 1];
/// y components of the lattice velocities c_i.
pub const CY: [i32; Q] = [0, 0, 1, 0, -1, 1, 1, -1, -1];
/// Lattice weights w_i.
pub const W: [f64; Q] = [
    4.0 / 9.0,
    1.0 / 9.0,
    1.0 / 9.0,
    1.0 / 9.0,
    1.0 / 9.0,
    1.0 / 36.0,
    1.0 / 36.0,
    1.0 / 36.0,
    1.0 / 36.0,
];
/// Index of the opposite velocity, c_opp(i) = -c_i.
pub const OPP: [usize; Q] = [0, 3, 4, 1, 2, 7, 8, 5, 6];
/// The direction mirrored in y, (c_x, -c_y): specular reflection at a free-slip wall.
pub const MIRROR_Y: [usize; Q] = [0, 1, 4, 3, 2, 8, 7, 6, 5];
/// Squared lattice speed of sound.
pub const CS2: f64 = 1.0 / 3.0;

/// Second-order equilibrium f_eq,i(rho, u) = w_i rho (1 + 3 c.u + 9/2 (c.u)^2 - 3/2 u.u)
/// (the paper's eq. 3 with c = 1).
#[inline(always)]
pub fn feq(i: usize, rho: f64, ux: f64, uy: f64) -> f64 {
    let cu = CX[i] as f64 * ux + CY[i] as f64 * uy;
    W[i] * rho * (1.0 + 3.0 * cu + 4.5 * cu * cu - 1.5 * (ux * ux + uy * uy))
}

/// All nine equilibria.
#[inline(always)]
pub fn feq_all(rho: f64, ux: f64, uy: f64) -> [f64; Q] {
    std::array::from_fn(|i| feq(i, rho, ux, uy))
}

/// Density and momentum sum_i f_i, sum_i c_i f_i.
#[inline(always)]
pub fn moments(f: &[f64; Q]) -> (f64, f64, f64) {
    let rho = f.iter().sum::<f64>();
    let jx = f[1] - f[3] + f[5] - f[6] - f[7] + f[8];
    let jy = f[2] - f[4] + f[5] + f[6] - f[7] - f[8];
    (rho, jx, jy)
}

/// TRT antisymmetric rate from the symmetric one and the magic parameter
/// Lambda = (tau+ - 1/2)(tau- - 1/2) (Ginzburg, Verhaeghe & d'Humieres 2008).
pub fn trt_omega_minus(tau: f64, magic: f64) -> f64 {
    1.0 / (0.5 + magic / (tau - 0.5))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn velocity_set_is_consistent() {
        for i in 0..Q {
            assert_eq!(CX[OPP[i]], -CX[i]);
            assert_eq!(CY[OPP[i]], -CY[i]);
            assert_eq!(W[OPP[i]], W[i]);
        }
        // Isotropy to second order: sum w = 1, sum w c c = cs2 delta.
        let s: f64 = W.iter().sum();
        assert!((s - 1.0).abs() < 1e-15);
        let sxx: f64 = (0..Q).map(|i| W[i] * (CX[i] * CX[i]) as f64).sum();
        let sxy: f64 = (0..Q).map(|i| W[i] * (CX[i] * CY[i]) as f64).sum();
        assert!((sxx - CS2).abs() < 1e-15 && sxy.abs() < 1e-15);
    }

    #[test]
    fn equilibrium_moments_are_rho_and_rho_u() {
        let (rho, ux, uy) = (1.03, 0.07, -0.04);
        let f = feq_all(rho, ux, uy);
        let (r, jx, jy) = moments(&f);
        assert!((r - rho).abs() < 1e-14);
        assert!((jx - rho * ux).abs() < 1e-14 && (jy - rho * uy).abs() < 1e-14);
    }
}
