//! CPU reference of the fused pull stream-collide step (`stream_collide`, the twin
//! of kernels/fluid.cu) and the per-node operators it is built from: BGK and TRT
//! collision with Guo forcing, half-way bounce-back walls, Zou-He inlet and outlet.
//!
//! Layout and conventions: docs/DESIGN.md. `f` holds post-collision values; one
//! call pulls `f_i(x) = f*_i(x - c_i)`, applies the boundaries, collides and writes
//! `f_next`. Rows run in parallel (rayon); inside a row the bulk (1 <= x < nx-1)
//! is a branch-free loop over nine shifted slices that the compiler vectorises,
//! and the two end columns take the scalar path with the x boundary.

use crate::lattice::{CX, CY, MIRROR_Y, OPP, Q, W};
use crate::params::{LbmParams, BOUNDARY_X_INLET_OUTLET, BOUNDARY_Y_WALLS, INLET_PARABOLIC};
use rayon::prelude::*;

/// Macroscopic output of one step, written when `LbmParams::write_macro` is 1.
pub struct Macro<'a> {
    /// Density per cell.
    pub rho: &'a mut [f64],
    /// Velocity per cell, interleaved (ux, uy), including the Guo half-force shift.
    pub u: &'a mut [f64],
}

/// Result of colliding one node: post-collision populations and the moments.
pub struct Node {
    pub f: [f64; Q],
    pub rho: f64,
    pub ux: f64,
    pub uy: f64,
}

/// Density and Guo-shifted velocity u = (sum c f + F/2) / rho (Guo, Zheng & Shi 2002, eq. 15).
#[inline(always)]
pub fn macroscopic(p: &LbmParams, f: &[f64; Q]) -> (f64, f64, f64) {
    let rho = ((f[0] + f[1]) + (f[2] + f[3])) + ((f[4] + f[5]) + (f[6] + f[7])) + f[8];
    let jx = (f[1] - f[3]) + (f[5] - f[6]) + (f[8] - f[7]);
    let jy = (f[2] - f[4]) + (f[5] + f[6]) - (f[7] + f[8]);
    let inv = 1.0 / rho;
    (
        rho,
        (jx + 0.5 * p.force_x) * inv,
        (jy + 0.5 * p.force_y) * inv,
    )
}

/// Fluid collision increment Delta_i = f*_i - f_i with the Guo source (Guo, Zheng
/// & Shi 2002), written in the two-relaxation-time form (Ginzburg, Verhaeghe &
/// d'Humieres 2008): the symmetric and antisymmetric parts of f - f_eq relax with
/// omega+ and omega-, the Guo source split likewise and scaled by (1 - omega/2).
/// BGK is the case omega- = omega+ (the engines set it so), which makes the
/// expression algebraically the paper's eq. (1). `FORCE = false` drops the source
/// terms when the body force is zero.
#[inline(always)]
pub fn collision_delta_with<const FORCE: bool>(
    p: &LbmParams,
    f: &[f64; Q],
    rho: f64,
    ux: f64,
    uy: f64,
) -> [f64; Q] {
    let (fx, fy) = (p.force_x, p.force_y);
    let (wp, wm) = (p.omega_plus, p.omega_minus);
    let (sp, sm) = (1.0 - 0.5 * wp, 1.0 - 0.5 * wm);
    let usq = 1.5 * (ux * ux + uy * uy);
    let uf = 3.0 * (ux * fx + uy * fy);
    let mut d = [0.0; Q];
    // rest population: purely symmetric
    let feq0 = W[0] * rho * (1.0 - usq);
    d[0] = -wp * (f[0] - feq0);
    if FORCE {
        d[0] += sp * W[0] * (-uf);
    }
    for i in [1, 2, 5, 6] {
        let j = OPP[i];
        let cu = CX[i] as f64 * ux + CY[i] as f64 * uy;
        let w = W[i];
        let wr = w * rho;
        let eqp = wr * (1.0 + 4.5 * cu * cu - usq);
        let eqm = wr * 3.0 * cu;
        let fp = 0.5 * (f[i] + f[j]);
        let fm = 0.5 * (f[i] - f[j]);
        let mut sym = -wp * (fp - eqp);
        let mut asym = -wm * (fm - eqm);
        if FORCE {
            let cf = CX[i] as f64 * fx + CY[i] as f64 * fy;
            sym += sp * w * (9.0 * cu * cf - uf);
            asym += sm * w * 3.0 * cf;
        }
        d[i] = sym + asym;
        d[j] = sym - asym;
    }
    d
}

/// [`collision_delta_with`], choosing the force-free form when the force is zero.
#[inline(always)]
pub fn collision_delta(p: &LbmParams, f: &[f64; Q], rho: f64, ux: f64, uy: f64) -> [f64; Q] {
    if p.force_x == 0.0 && p.force_y == 0.0 {
        collision_delta_with::<false>(p, f, rho, ux, uy)
    } else {
        collision_delta_with::<true>(p, f, rho, ux, uy)
    }
}

/// Post-collision populations of one node. BGK (omega- = omega+) takes the
/// direct form f* = f + omega (feq - f) + (1 - omega/2) S, which needs fewer
/// operations than the TRT form of [`collision_delta_with`]; both are the same
/// operator. `FORCE = false` drops the Guo source.
#[inline(always)]
pub fn collide_with<const FORCE: bool, const BGK: bool>(
    p: &LbmParams,
    f: &[f64; Q],
    rho: f64,
    ux: f64,
    uy: f64,
) -> [f64; Q] {
    if !BGK {
        let d = collision_delta_with::<FORCE>(p, f, rho, ux, uy);
        return std::array::from_fn(|i| f[i] + d[i]);
    }
    let (fx, fy) = (p.force_x, p.force_y);
    let w = p.omega_plus;
    let s = 1.0 - 0.5 * w;
    let usq = 1.5 * (ux * ux + uy * uy);
    let uf = 3.0 * (ux * fx + uy * fy);
    let mut out = [0.0; Q];
    // fused multiply-adds (exactly rounded, so the same bits in every code path)
    let base = 1.0 - usq;
    out[0] = w.mul_add(W[0] * rho * base - f[0], f[0]);
    if FORCE {
        out[0] += s * W[0] * (-uf);
    }
    for i in [1, 2, 5, 6] {
        let j = OPP[i];
        let cu = CX[i] as f64 * ux + CY[i] as f64 * uy;
        let wr = W[i] * rho;
        let t = wr * (4.5 * cu).mul_add(cu, base);
        let a = wr * 3.0 * cu;
        out[i] = w.mul_add((t + a) - f[i], f[i]);
        out[j] = w.mul_add((t - a) - f[j], f[j]);
        if FORCE {
            let cf = CX[i] as f64 * fx + CY[i] as f64 * fy;
            let sym = W[i] * (9.0 * cu * cf - uf);
            let asym = W[i] * 3.0 * cf;
            out[i] += s * (sym + asym);
            out[j] += s * (sym - asym);
        }
    }
    out
}

/// Collides one node with the operator the parameters select.
#[inline(always)]
pub fn collide(p: &LbmParams, f: &[f64; Q], rho: f64, ux: f64, uy: f64) -> [f64; Q] {
    let force = p.force_x != 0.0 || p.force_y != 0.0;
    let bgk = p.omega_minus == p.omega_plus;
    match (force, bgk) {
        (false, true) => collide_with::<false, true>(p, f, rho, ux, uy),
        (false, false) => collide_with::<false, false>(p, f, rho, ux, uy),
        (true, true) => collide_with::<true, true>(p, f, rho, ux, uy),
        (true, false) => collide_with::<true, false>(p, f, rho, ux, uy),
    }
}

/// Collides one node: moments, then the collision.
#[inline(always)]
pub fn collide_node(p: &LbmParams, f: &[f64; Q]) -> Node {
    let (rho, ux, uy) = macroscopic(p, f);
    Node {
        f: collide(p, f, rho, ux, uy),
        rho,
        ux,
        uy,
    }
}

/// Inlet velocity at row y: uniform, or the parabola with its maximum u_inlet on the
/// centre line and zero on the walls y = 0 and y = ny (cell centre at y + 1/2).
#[inline]
pub fn inlet_velocity(p: &LbmParams, y: usize) -> f64 {
    if p.inlet_profile == INLET_PARABOLIC {
        let h = p.ny as f64;
        let yc = y as f64 + 0.5;
        p.u_inlet * 4.0 * yc * (h - yc) / (h * h)
    } else {
        p.u_inlet
    }
}

/// Zou-He velocity inlet on the west side (Zou & He 1997, eqs. 19-21) with u = (ux, 0):
/// the unknown east-going populations f1, f5, f8 from the known ones.
#[inline]
pub fn zou_he_inlet(f: &mut [f64; Q], ux: f64) {
    let rho = (f[0] + f[2] + f[4] + 2.0 * (f[3] + f[6] + f[7])) / (1.0 - ux);
    let ru = rho * ux;
    f[1] = f[3] + 2.0 / 3.0 * ru;
    f[5] = f[7] - 0.5 * (f[2] - f[4]) + ru / 6.0;
    f[8] = f[6] + 0.5 * (f[2] - f[4]) + ru / 6.0;
}

/// Zou-He pressure outlet on the east side (Zou & He 1997) with density rho and uy = 0:
/// the unknown west-going populations f3, f6, f7.
#[inline]
pub fn zou_he_outlet(f: &mut [f64; Q], rho: f64) {
    let ux = -1.0 + (f[0] + f[2] + f[4] + 2.0 * (f[1] + f[5] + f[8])) / rho;
    let ru = rho * ux;
    f[3] = f[1] - 2.0 / 3.0 * ru;
    f[7] = f[5] + 0.5 * (f[2] - f[4]) - ru / 6.0;
    f[6] = f[8] - 0.5 * (f[2] - f[4]) - ru / 6.0;
}

/// Damping rate of the absorbing layer in column x: `absorb_strength` times the
/// square of the depth into the layer, d = (x - (nx - 1 - w)) / w, so 0 just
/// before it and the full strength in the outlet column.
#[inline]
pub fn absorb_rate(p: &LbmParams, x: usize) -> f64 {
    let w = p.absorb_cells as f64;
    let d = (x as f64 - (p.nx as f64 - 1.0 - w)) / w;
    p.absorb_strength * (d * d)
}

/// Density of the absorbing layer's reference state in column x: the developed
/// channel's, rho_outlet + (d rho / dx)(x - (nx - 1)).
#[inline]
pub fn absorb_density(p: &LbmParams, x: usize) -> f64 {
    p.rho_outlet + p.absorb_drho_dx * (x as f64 - (p.nx as f64 - 1.0))
}

/// The absorbing layer in front of the outlet (twin of `absorb` in
/// kernels/fluid.cu), on the post-collision populations of the last
/// `absorb_cells` columns: f_i += sigma(x) (f_eq,i(rho_r, u_r) - f_eq,i(rho, j / rho)),
/// which relaxes density and momentum at the same rate sigma towards the
/// developed flow: rho_r = `absorb_density` and rho_r u_r = rho_in(y) u_in(y),
/// the momentum the velocity inlet delivers (rho_in(y): the density of row y's
/// inlet node, post-collision, so the same step's), so that the layer takes
/// out of the flow no more mass than it brings. Damping rho and j alike leaves the two acoustic
/// characteristics uncoupled, so a wave entering the layer decays without
/// being reflected by it (Kam, So & Leung 2007; docs/DESIGN.md).
pub fn absorb(p: &LbmParams, f: &mut [f64]) {
    let w = p.absorb_cells as usize;
    if w == 0 {
        return;
    }
    let (nx, ny) = (p.nx as usize, p.ny as usize);
    let n = nx * ny;
    let x0 = nx - w;
    let sigma: Vec<f64> = (x0..nx).map(|x| absorb_rate(p, x)).collect();
    let rr: Vec<f64> = (x0..nx).map(|x| absorb_density(p, x)).collect();
    let qr: Vec<f64> = rr.iter().map(|r| 1.0 / r).collect();
    // per row, the layer's cells as arrays (the loops over them vectorise):
    // the node's rho and j, 1 / rho, rho_r - rho and j_r^2 / rho_r - j^2 / rho
    let mut m = vec![[0.0; 5]; w];
    for y in 0..ny {
        let row = y * nx;
        // the momentum the inlet delivers, rho_in(y) u_in(y), rho_in(y) the
        // density of the inlet node this step
        let rho_in: f64 = (0..Q).map(|i| f[i * n + row]).sum();
        let jr = rho_in * inlet_velocity(p, y);
        let at = |i: usize| i * n + row + x0;
        {
            let pl: [&[f64]; Q] = std::array::from_fn(|i| &f[at(i)..at(i) + w]);
            for (k, mk) in m.iter_mut().enumerate() {
                let mut rho = pl[0][k];
                for pi in &pl[1..] {
                    rho += pi[k];
                }
                let jx = pl[1][k] - pl[3][k] + pl[5][k] - pl[6][k] - pl[7][k] + pl[8][k];
                let jy = pl[2][k] - pl[4][k] + pl[5][k] + pl[6][k] - pl[7][k] - pl[8][k];
                let q = 1.0 / rho;
                *mk = [
                    jx,
                    jy,
                    q,
                    rr[k] - rho,
                    jr * jr * qr[k] - (jx * jx + jy * jy) * q,
                ];
            }
        }
        // feq_i(rho, j) = w_i (rho + 3 c.j + 4.5 (c.j)^2 / rho - 1.5 j.j / rho):
        // the reference's minus the node's
        for i in 0..Q {
            let (cx, cy) = (CX[i] as f64, CY[i] as f64);
            let fi = &mut f[at(i)..at(i) + w];
            for k in 0..w {
                let [jx, jy, q, dr, de] = m[k];
                let (djx, djy) = (jr - jx, -jy);
                let (cr, cj) = (cx * jr, cx * jx + cy * jy);
                let dq = cr * cr * qr[k] - cj * cj * q;
                fi[k] += sigma[k] * W[i] * (dr + 3.0 * (cx * djx + cy * djy) + 4.5 * dq - 1.5 * de);
            }
        }
    }
}

/// The x momentum the absorbing layer added to the fluid in the step that left
/// the post-collision populations `f` (zero without a layer). The layer moves
/// each cell's momentum j by sigma (j_r - j), so j after it is
/// j + sigma (j_r - j), and the source, sigma (j_r - j_after) / (1 - sigma),
/// follows from `f` alone (sigma < 1: a strength of 1 leaves no trace of j in
/// the outlet column). j_r from the inlet node's density as `absorb` takes it,
/// which the layer does not touch. A diagnostic on the host (`budget.csv`).
pub fn layer_momentum(p: &LbmParams, f: &[f64]) -> f64 {
    let w = p.absorb_cells as usize;
    let (nx, ny) = (p.nx as usize, p.ny as usize);
    let n = nx * ny;
    assert_eq!(f.len(), Q * n);
    let mut total = 0.0;
    if w == 0 {
        return total;
    }
    for y in 0..ny {
        let row = y * nx;
        let rho_in: f64 = (0..Q).map(|i| f[i * n + row]).sum();
        let jr = rho_in * inlet_velocity(p, y);
        for x in nx - w..nx {
            let sigma = absorb_rate(p, x);
            let jx: f64 = (0..Q).map(|i| CX[i] as f64 * f[i * n + row + x]).sum();
            total += sigma * (jr - jx) / (1.0 - sigma);
        }
    }
    total
}

/// Where population i of row y comes from: the source row, whether it is a wall
/// bounce-back (then the source is the opposite population of the node itself),
/// and the momentum a moving wall adds, 6 w_i rho_w c_i.u_w with rho_w = 1.
#[derive(Clone, Copy)]
struct Source {
    plane: usize,
    row: usize,
    bounce: bool,
    add: f64,
}

fn row_sources(p: &LbmParams, y: usize) -> [Source; Q] {
    let ny = p.ny as usize;
    let walls = p.boundary_y == BOUNDARY_Y_WALLS;
    std::array::from_fn(|i| {
        let ys = y as i64 - CY[i] as i64;
        if ys < 0 || ys >= ny as i64 {
            let slip = if ys < 0 { p.slip_bottom } else { p.slip_top } != 0;
            if walls && slip {
                // free-slip: specular reflection, the mirrored population that
                // left (x - c_x, y) towards the wall
                Source {
                    plane: MIRROR_Y[i],
                    row: y,
                    bounce: false,
                    add: 0.0,
                }
            } else if walls {
                let uw = if ys < 0 {
                    p.u_wall_bottom
                } else {
                    p.u_wall_top
                };
                Source {
                    plane: OPP[i],
                    row: y,
                    bounce: true,
                    add: 6.0 * W[i] * CX[i] as f64 * uw,
                }
            } else {
                Source {
                    plane: i,
                    row: ys.rem_euclid(ny as i64) as usize,
                    bounce: false,
                    add: 0.0,
                }
            }
        } else {
            Source {
                plane: i,
                row: ys as usize,
                bounce: false,
                add: 0.0,
            }
        }
    })
}

/// Pulls the nine populations of node (x, y) with the y boundary applied and,
/// for the end columns, the x boundary (periodic wrap, or Zou-He).
#[inline]
pub fn pull_node(p: &LbmParams, f: &[f64], x: usize, y: usize) -> [f64; Q] {
    let src = row_sources(p, y);
    pull_with(p, f, &src, x, y)
}

#[inline(always)]
fn pull_with(p: &LbmParams, f: &[f64], src: &[Source; Q], x: usize, y: usize) -> [f64; Q] {
    let (mut fi, _) = pull_streamed(p, f, src, x, y);
    zou_he(p, &mut fi, x, y);
    fi
}

/// The pull of node (x, y) before the Zou-He step: streamed populations with
/// the y boundary, and with an inlet and outlet, for each population that would
/// come from beyond x, a placeholder (the node's own opposite population, the
/// one that leaves through that side) flagged in the returned bit mask.
#[inline(always)]
fn pull_streamed(
    p: &LbmParams,
    f: &[f64],
    src: &[Source; Q],
    x: usize,
    y: usize,
) -> ([f64; Q], u16) {
    let nx = p.nx as usize;
    let n = nx * p.ny as usize;
    let io = p.boundary_x == BOUNDARY_X_INLET_OUTLET;
    let mut fi = [0.0; Q];
    let mut placeholders = 0u16;
    for i in 0..Q {
        let s = src[i];
        let xs = if s.bounce {
            x as i64
        } else {
            x as i64 - CX[i] as i64
        };
        let xs = if xs < 0 || xs >= nx as i64 {
            if io {
                // placeholder: overwritten by Zou-He
                fi[i] = f[OPP[i] * n + y * nx + x];
                placeholders |= 1 << i;
                continue;
            }
            xs.rem_euclid(nx as i64) as usize
        } else {
            xs as usize
        };
        fi[i] = f[s.plane * n + s.row * nx + xs] + s.add;
    }
    (fi, placeholders)
}

/// The Zou-He step of an end column's node (nothing elsewhere, or with x periodic).
#[inline(always)]
fn zou_he(p: &LbmParams, fi: &mut [f64; Q], x: usize, y: usize) {
    let nx = p.nx as usize;
    if p.boundary_x == BOUNDARY_X_INLET_OUTLET {
        if x == 0 {
            zou_he_inlet(fi, inlet_velocity(p, y));
        } else if x == nx - 1 {
            zou_he_outlet(fi, p.rho_outlet);
        }
    }
}

/// The x momentum the inlet (`[0]`) and the outlet (`[1]`) put into the fluid in
/// the next pull of the post-collision populations `f` (zero with x periodic):
/// per end-column node, what Zou-He changes, plus 2 c_i,x f*_opp(i) for each
/// population that would come from beyond x (its placeholder is the node's
/// own population leaving through that side, which the pull takes as if
/// reflected). With `wall_force`, the exact momentum change of the pull:
/// every other population is streamed, which moves momentum without changing
/// its sum, or reflected by a wall, which `wall_force` counts (no-slip walls;
/// free-slip walls with an inlet and outlet are not accounted exactly at the
/// four corner nodes). A diagnostic on the host (`budget.csv`).
pub fn boundary_momentum(p: &LbmParams, f: &[f64]) -> [f64; 2] {
    let (nx, ny) = (p.nx as usize, p.ny as usize);
    assert_eq!(f.len(), Q * nx * ny);
    let mut gain = [0.0; 2];
    if p.boundary_x != BOUNDARY_X_INLET_OUTLET {
        return gain;
    }
    for y in 0..ny {
        let src = row_sources(p, y);
        for (g, x) in gain.iter_mut().zip([0, nx - 1]) {
            let (pulled, placeholders) = pull_streamed(p, f, &src, x, y);
            let mut fi = pulled;
            zou_he(p, &mut fi, x, y);
            for i in 0..Q {
                let cx = CX[i] as f64;
                *g += cx * (fi[i] - pulled[i]);
                if placeholders & (1 << i) != 0 {
                    *g += 2.0 * cx * pulled[i];
                }
            }
        }
    }
    gain
}

/// The x force on the walls `[y = 0, y = ny]` (`boundary_y = walls`; zero
/// otherwise) in the next streaming of the post-collision populations `f`:
/// the x momentum the fluid loses through each wall row in one step, summed
/// over the row (force per unit depth on the whole wall, lattice units).
/// Momentum exchange of the half-way rule (Ladd 1994, J. Fluid Mech. 271:285;
/// Krueger et al. 2017, sec. 5.4.3): a population pulled from beyond the wall
/// arrives as f*_src + add, so the fluid gains (c_i - c_src) f*_src + c_i add,
/// and the wall takes the opposite. No-slip walls bounce back (c_src = -c_i)
/// and add 6 w_i c_i . u_w; free-slip walls mirror (c_src,x = c_i,x) and take
/// no x momentum. Exact for what `stream_collide` does with x periodic; with
/// an inlet and outlet the two corner nodes of each wall row are Zou-He nodes
/// and are counted as bounce-back. A diagnostic on the host: the CUDA engine's
/// f (`Engine::f`) gives the same numbers.
pub fn wall_force(p: &LbmParams, f: &[f64]) -> [f64; 2] {
    let (nx, ny) = (p.nx as usize, p.ny as usize);
    let n = nx * ny;
    assert_eq!(f.len(), Q * n);
    let mut force = [0.0; 2];
    if p.boundary_y != BOUNDARY_Y_WALLS {
        return force;
    }
    for (w, y) in [(0, 0), (1, ny - 1)] {
        let src = row_sources(p, y);
        let mut gain = 0.0;
        for (i, s) in src.iter().enumerate() {
            let ys = y as i64 - CY[i] as i64;
            // populations from beyond this wall (with ny = 1 the row has both)
            if !(if w == 0 { ys < 0 } else { ys >= ny as i64 }) {
                continue;
            }
            let dc = (CX[i] - CX[s.plane]) as f64;
            for x in 0..nx {
                let xs = if s.bounce {
                    x
                } else {
                    (x as i64 - CX[i] as i64).rem_euclid(nx as i64) as usize
                };
                gain += dc * f[s.plane * n + s.row * nx + xs] + CX[i] as f64 * s.add;
            }
        }
        force[w] = -gain;
    }
    force
}

/// One fused pull stream + collide step over the whole lattice, `f` -> `f_next`
/// (CUDA twin: `stream_collide` in kernels/fluid.cu). Writes rho and u when
/// `p.write_macro` is set and `out` is given.
pub fn stream_collide(p: &LbmParams, f: &[f64], f_next: &mut [f64], out: Option<Macro>) {
    let nx = p.nx as usize;
    let ny = p.ny as usize;
    let n = nx * ny;
    assert!(nx >= 3 && ny >= 1, "lattice too small: {nx} x {ny}");
    assert_eq!(f.len(), Q * n);
    assert_eq!(f_next.len(), Q * n);
    // Bands of rows, each with its nine output planes, so that rows run in parallel
    // without sharing anything mutable.
    let rows_per_band = ny.div_ceil(4 * rayon::current_num_threads()).clamp(1, 16);
    let band = rows_per_band * nx;
    let mut bands: Vec<Vec<&mut [f64]>> = (0..ny.div_ceil(rows_per_band))
        .map(|_| Vec::with_capacity(Q))
        .collect();
    for plane in f_next.chunks_mut(n) {
        for (b, chunk) in plane.chunks_mut(band).enumerate() {
            bands[b].push(chunk);
        }
    }
    let write = p.write_macro != 0 && out.is_some();
    type Bands<'a> = Vec<Option<&'a mut [f64]>>;
    let (mut rho_bands, mut u_bands): (Bands, Bands) = match out {
        Some(m) if write => (
            m.rho.chunks_mut(band).map(Some).collect(),
            m.u.chunks_mut(2 * band).map(Some).collect(),
        ),
        _ => (
            (0..bands.len()).map(|_| None).collect(),
            (0..bands.len()).map(|_| None).collect(),
        ),
    };
    bands
        .par_iter_mut()
        .zip(rho_bands.par_iter_mut())
        .zip(u_bands.par_iter_mut())
        .enumerate()
        .for_each(|(b, ((outs, rho_b), u_b))| {
            let y0 = b * rows_per_band;
            let rows = outs[0].len() / nx;
            for r in 0..rows {
                let y = y0 + r;
                let mut row_out: [&mut [f64]; Q] = {
                    let mut it = outs.iter_mut();
                    std::array::from_fn(|_| {
                        let s = it.next().expect("nine planes");
                        &mut s[r * nx..(r + 1) * nx]
                    })
                };
                let rho_row = rho_b.as_deref_mut().map(|s| &mut s[r * nx..(r + 1) * nx]);
                let u_row = u_b
                    .as_deref_mut()
                    .map(|s| &mut s[2 * r * nx..2 * (r + 1) * nx]);
                row(p, f, y, &mut row_out, rho_row, u_row);
            }
        });
}

/// One row: scalar end columns, vectorisable bulk.
fn row(
    p: &LbmParams,
    f: &[f64],
    y: usize,
    out: &mut [&mut [f64]; Q],
    mut rho: Option<&mut [f64]>,
    mut u: Option<&mut [f64]>,
) {
    let nx = p.nx as usize;
    let n = nx * p.ny as usize;
    let src = row_sources(p, y);
    let mut store = |x: usize, node: &Node, out: &mut [&mut [f64]; Q]| {
        for (o, &v) in out.iter_mut().zip(&node.f) {
            o[x] = v;
        }
        if let (Some(r), Some(u)) = (rho.as_deref_mut(), u.as_deref_mut()) {
            r[x] = node.rho;
            u[2 * x] = node.ux;
            u[2 * x + 1] = node.uy;
        }
    };
    for x in [0, nx - 1] {
        let fi = pull_with(p, f, &src, x, y);
        let node = collide_node(p, &fi);
        store(x, &node, out);
    }
    // Bulk: nine input slices aligned so that element k is the population of x = k + 1.
    let m = nx - 2;
    let ins: [&[f64]; Q] = std::array::from_fn(|i| {
        let s = src[i];
        let shift = if s.bounce { 0 } else { CX[i] as isize };
        let start = (s.plane * n + s.row * nx) as isize + 1 - shift;
        &f[start as usize..start as usize + m]
    });
    let adds: [f64; Q] = std::array::from_fn(|i| src[i].add);
    let outs: &mut [&mut [f64]; Q] = out;
    let has_macro = rho.is_some() && u.is_some();
    let force = p.force_x != 0.0 || p.force_y != 0.0;
    let bgk = p.omega_minus == p.omega_plus;
    match (force, bgk) {
        (false, true) => bulk::<false, true>(p, &ins, &adds, outs, m),
        (false, false) => bulk::<false, false>(p, &ins, &adds, outs, m),
        (true, true) => bulk::<true, true>(p, &ins, &adds, outs, m),
        (true, false) => bulk::<true, false>(p, &ins, &adds, outs, m),
    }
    if has_macro {
        let (r, uu) = (rho.unwrap(), u.unwrap());
        for k in 0..m {
            let fi: [f64; Q] = std::array::from_fn(|i| ins[i][k] + adds[i]);
            let (rr, ux, uy) = macroscopic(p, &fi);
            r[k + 1] = rr;
            uu[2 * (k + 1)] = ux;
            uu[2 * (k + 1) + 1] = uy;
        }
    }
}

#[inline(always)]
fn bulk<const FORCE: bool, const BGK: bool>(
    p: &LbmParams,
    ins: &[&[f64]; Q],
    adds: &[f64; Q],
    outs: &mut [&mut [f64]; Q],
    m: usize,
) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
            // SAFETY: the features were detected at run time.
            unsafe { bulk_avx2::<FORCE, BGK>(p, ins, adds, outs, m) };
            return;
        }
    }
    bulk_generic::<FORCE, BGK>(p, ins, adds, outs, m);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn bulk_avx2<const FORCE: bool, const BGK: bool>(
    p: &LbmParams,
    ins: &[&[f64]; Q],
    adds: &[f64; Q],
    outs: &mut [&mut [f64]; Q],
    m: usize,
) {
    bulk_generic::<FORCE, BGK>(p, ins, adds, outs, m);
}

#[inline(always)]
fn bulk_generic<const FORCE: bool, const BGK: bool>(
    p: &LbmParams,
    ins: &[&[f64]; Q],
    adds: &[f64; Q],
    outs: &mut [&mut [f64]; Q],
    m: usize,
) {
    let [i0, i1, i2, i3, i4, i5, i6, i7, i8] = *ins;
    let (i0, i1, i2, i3, i4, i5, i6, i7, i8) = (
        &i0[..m],
        &i1[..m],
        &i2[..m],
        &i3[..m],
        &i4[..m],
        &i5[..m],
        &i6[..m],
        &i7[..m],
        &i8[..m],
    );
    let [o0, o1, o2, o3, o4, o5, o6, o7, o8] = outs;
    let (o0, o1, o2, o3, o4, o5, o6, o7, o8) = (
        &mut o0[1..m + 1],
        &mut o1[1..m + 1],
        &mut o2[1..m + 1],
        &mut o3[1..m + 1],
        &mut o4[1..m + 1],
        &mut o5[1..m + 1],
        &mut o6[1..m + 1],
        &mut o7[1..m + 1],
        &mut o8[1..m + 1],
    );
    for k in 0..m {
        let fi = [
            i0[k] + adds[0],
            i1[k] + adds[1],
            i2[k] + adds[2],
            i3[k] + adds[3],
            i4[k] + adds[4],
            i5[k] + adds[5],
            i6[k] + adds[6],
            i7[k] + adds[7],
            i8[k] + adds[8],
        ];
        let (rho, ux, uy) = macroscopic(p, &fi);
        let d = collide_with::<FORCE, BGK>(p, &fi, rho, ux, uy);
        o0[k] = d[0];
        o1[k] = d[1];
        o2[k] = d[2];
        o3[k] = d[3];
        o4[k] = d[4];
        o5[k] = d[5];
        o6[k] = d[6];
        o7[k] = d[7];
        o8[k] = d[8];
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::COLLISION_TRT;

    fn params(nx: i32, ny: i32) -> LbmParams {
        LbmParams {
            nx,
            ny,
            collision: 0,
            boundary_x: 0,
            boundary_y: BOUNDARY_Y_WALLS,
            inlet_profile: INLET_PARABOLIC,
            psc_weight: 0,
            write_macro: 1,
            slip_bottom: 0,
            slip_top: 0,
            psc_operator: 0,
            absorb_cells: 0,
            omega_plus: 1.0 / 0.8,
            omega_minus: 1.0 / 0.8,
            tau: 0.8,
            force_x: 1e-5,
            force_y: -2e-6,
            u_inlet: 0.02,
            rho_outlet: 1.0,
            u_wall_bottom: 0.01,
            u_wall_top: -0.02,
            absorb_strength: 0.0,
            absorb_drho_dx: 0.0,
            nz: 1,
            boundary_z: crate::params::BOUNDARY_Z_PERIODIC,
            force_z: 0.0,
        }
    }

    /// The vectorised bulk and the scalar per-node path compute the same numbers
    /// (to the last bit: same operations in the same order), for every boundary kind
    /// and both collision operators.
    #[test]
    fn bulk_matches_scalar_path() {
        let (nx, ny) = (13, 7);
        let n = nx * ny;
        let mut seed = 12345u64;
        let mut rnd = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let f: Vec<f64> = (0..Q * n).map(|k| W[k / n] * (1.0 + 0.1 * rnd())).collect();
        for collision in [0, COLLISION_TRT] {
            for bx in [0, BOUNDARY_X_INLET_OUTLET] {
                for by in [0, BOUNDARY_Y_WALLS] {
                    let mut p = params(nx as i32, ny as i32);
                    p.collision = collision;
                    p.boundary_x = bx;
                    p.boundary_y = by;
                    p.omega_minus = crate::lattice::trt_omega_minus(0.8, 3.0 / 16.0);
                    let mut g = vec![0.0; Q * n];
                    let mut rho = vec![0.0; n];
                    let mut u = vec![0.0; 2 * n];
                    stream_collide(
                        &p,
                        &f,
                        &mut g,
                        Some(Macro {
                            rho: &mut rho,
                            u: &mut u,
                        }),
                    );
                    for y in 0..ny {
                        for x in 0..nx {
                            let node = collide_node(&p, &pull_node(&p, &f, x, y));
                            let c = y * nx + x;
                            for i in 0..Q {
                                assert_eq!(g[i * n + c], node.f[i], "i {i} x {x} y {y}");
                            }
                            assert_eq!(rho[c], node.rho);
                            assert_eq!(u[2 * c], node.ux);
                            assert_eq!(u[2 * c + 1], node.uy);
                        }
                    }
                }
            }
        }
    }

    /// Collision conserves mass exactly and changes momentum by exactly the force.
    #[test]
    fn collision_conserves_mass_and_adds_force() {
        let p = params(3, 3);
        for collision in [0, COLLISION_TRT] {
            let mut p = p;
            p.collision = collision;
            p.omega_minus = 1.3;
            let f: [f64; Q] = std::array::from_fn(|i| W[i] * (1.0 + 0.05 * i as f64));
            let node = collide_node(&p, &f);
            let (r0, jx0, jy0) = crate::lattice::moments(&f);
            let (r1, jx1, jy1) = crate::lattice::moments(&node.f);
            assert!((r1 - r0).abs() < 1e-15);
            assert!((jx1 - jx0 - p.force_x).abs() < 1e-15);
            assert!((jy1 - jy0 - p.force_y).abs() < 1e-15);
        }
    }

    /// The wall force of plane Couette flow is the viscous stress times the
    /// wall length: rho nu (u_top - u_bottom) / ny per cell of each wall row,
    /// opposite on the two walls, for BGK and TRT (the linear profile is exact
    /// with half-way bounce-back, so to round-off once steady); zero on a
    /// free-slip wall.
    #[test]
    fn wall_force_of_couette_flow_is_the_viscous_stress() {
        let (nx, ny) = (4usize, 10usize);
        let n = nx * ny;
        for collision in [0, COLLISION_TRT] {
            let mut p = params(nx as i32, ny as i32);
            p.collision = collision;
            if collision == COLLISION_TRT {
                p.omega_minus = crate::lattice::trt_omega_minus(0.8, 3.0 / 16.0);
            }
            (p.force_x, p.force_y, p.write_macro) = (0.0, 0.0, 0);
            let mut f: Vec<f64> = (0..Q * n).map(|k| W[k / n]).collect();
            let mut g = f.clone();
            for _ in 0..20_000 {
                stream_collide(&p, &f, &mut g, None);
                std::mem::swap(&mut f, &mut g);
            }
            let nu = (p.tau - 0.5) / 3.0;
            let want = nu * (p.u_wall_top - p.u_wall_bottom) / ny as f64 * nx as f64;
            let [bottom, top] = wall_force(&p, &f);
            assert!(
                (bottom - want).abs() < 1e-12 * want.abs(),
                "{bottom} {want}"
            );
            assert!((top + want).abs() < 1e-12 * want.abs(), "{top} {want}");
            p.slip_top = 1;
            assert_eq!(wall_force(&p, &f)[1], 0.0);
        }
    }

    /// Zou-He reproduces the prescribed velocity and density at the node.
    #[test]
    fn zou_he_sets_velocity_and_density() {
        let f0 = crate::lattice::feq_all(1.01, 0.03, 0.0);
        let mut f = f0;
        f[1] += 0.01;
        f[5] -= 0.003;
        zou_he_inlet(&mut f, 0.05);
        let (rho, jx, jy) = crate::lattice::moments(&f);
        assert!((jx / rho - 0.05).abs() < 1e-15 && jy.abs() < 1e-15);
        let mut f = f0;
        zou_he_outlet(&mut f, 0.99);
        let (rho, _, jy) = crate::lattice::moments(&f);
        assert!((rho - 0.99).abs() < 1e-15 && jy.abs() < 1e-15);
    }
}
