//! The D3Q19 velocity set, its weights and the equilibrium (Qian, d'Humieres &
//! Lallemand 1992), for the 3D lattice (docs/DESIGN.md, "3D"). Numbering: the
//! rest velocity, then the six faces and the twelve edges in pairs (i, i + 1)
//! of opposite velocities, so that OPP(i) = i + 1 for odd i. Lattice units:
//! dx = dt = 1, c_s^2 = 1/3.

/// Number of discrete velocities.
pub const Q3: usize = 19;
/// x components of the lattice velocities c_i.
pub const CX3: [i32; Q3] = [0, 1, -1, 0, 0, 0, 0, 1, -1, 1, -1, 1, -1, 1, -1, 0, 0, 0, 0];
/// y components.
pub const CY3: [i32; Q3] = [0, 0, 0, 1, -1, 0, 0, 1, -1, -1, 1, 0, 0, 0, 0, 1, -1, 1, -1];
/// z components.
pub const CZ3: [i32; Q3] = [0, 0, 0, 0, 0, 1, -1, 0, 0, 0, 0, 1, -1, -1, 1, 1, -1, -1, 1];
/// Lattice weights w_i: 1/3 at rest, 1/18 on the faces, 1/36 on the edges.
pub const W3: [f64; Q3] = [
    1.0 / 3.0,
    1.0 / 18.0,
    1.0 / 18.0,
    1.0 / 18.0,
    1.0 / 18.0,
    1.0 / 18.0,
    1.0 / 18.0,
    1.0 / 36.0,
    1.0 / 36.0,
    1.0 / 36.0,
    1.0 / 36.0,
    1.0 / 36.0,
    1.0 / 36.0,
    1.0 / 36.0,
    1.0 / 36.0,
    1.0 / 36.0,
    1.0 / 36.0,
    1.0 / 36.0,
    1.0 / 36.0,
];
/// Index of the opposite velocity, c_opp(i) = -c_i.
pub const OPP3: [usize; Q3] = [
    0, 2, 1, 4, 3, 6, 5, 8, 7, 10, 9, 12, 11, 14, 13, 16, 15, 18, 17,
];

/// Second-order equilibrium w_i rho (1 + 3 c.u + 9/2 (c.u)^2 - 3/2 u.u).
#[inline(always)]
pub fn feq3(i: usize, rho: f64, u: [f64; 3]) -> f64 {
    let cu = CX3[i] as f64 * u[0] + CY3[i] as f64 * u[1] + CZ3[i] as f64 * u[2];
    let usq = u[0] * u[0] + u[1] * u[1] + u[2] * u[2];
    W3[i] * rho * (1.0 + 3.0 * cu + 4.5 * cu * cu - 1.5 * usq)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn velocity_set_is_consistent_and_isotropic() {
        let c = |i: usize| [CX3[i], CY3[i], CZ3[i]];
        for i in 0..Q3 {
            assert_eq!(c(OPP3[i]), c(i).map(|v| -v), "{i}");
            assert_eq!(W3[OPP3[i]], W3[i]);
            let len2: i32 = c(i).iter().map(|v| v * v).sum();
            let w = [1.0 / 3.0, 1.0 / 18.0, 1.0 / 36.0][len2 as usize];
            assert_eq!(W3[i], w, "{i}: |c|^2 = {len2}");
            for j in 0..i {
                assert_ne!(c(i), c(j), "{i} and {j}");
            }
        }
        // sum w = 1; sum w c_a c_b = cs2 delta_ab; sum w c_a c_b c_c c_d =
        // cs2^2 (delta_ab delta_cd + delta_ac delta_bd + delta_ad delta_bc)
        let s: f64 = W3.iter().sum();
        assert!((s - 1.0).abs() < 1e-15);
        for a in 0..3 {
            for b in 0..3 {
                let m: f64 = (0..Q3).map(|i| W3[i] * (c(i)[a] * c(i)[b]) as f64).sum();
                let want = if a == b { 1.0 / 3.0 } else { 0.0 };
                assert!((m - want).abs() < 1e-15, "{a}{b}: {m}");
                for cc in 0..3 {
                    for d in 0..3 {
                        let m4: f64 = (0..Q3)
                            .map(|i| W3[i] * (c(i)[a] * c(i)[b] * c(i)[cc] * c(i)[d]) as f64)
                            .sum();
                        let k = |p: usize, q: usize| (p == q) as i32 as f64;
                        let want4 =
                            (k(a, b) * k(cc, d) + k(a, cc) * k(b, d) + k(a, d) * k(b, cc)) / 9.0;
                        assert!((m4 - want4).abs() < 1e-15, "{a}{b}{cc}{d}: {m4}");
                    }
                }
            }
        }
    }

    #[test]
    fn equilibrium_moments_are_rho_and_rho_u() {
        let (rho, u) = (1.03, [0.07, -0.04, 0.02]);
        let f: Vec<f64> = (0..Q3).map(|i| feq3(i, rho, u)).collect();
        let r: f64 = f.iter().sum();
        assert!((r - rho).abs() < 1e-14);
        for (a, cs) in [CX3, CY3, CZ3].iter().enumerate() {
            let j: f64 = (0..Q3).map(|i| cs[i] as f64 * f[i]).sum();
            assert!((j - rho * u[a]).abs() < 1e-14, "{a}");
        }
    }
}
