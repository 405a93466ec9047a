//! CPU reference of the D3Q19 fused pull stream-collide step (`stream_collide3`,
//! the twin of kernels/fluid3.cu): the 3D lattice of docs/DESIGN.md ("3D").
//!
//! Layout: `f[i n + c]`, c = (z ny + y) nx + x, n = nx ny nz; `f` holds
//! post-collision values, one call pulls `f_i(x) = f*_i(x - c_i)`, applies the
//! boundaries, collides and writes `f_next`. Boundaries per axis: x periodic;
//! y periodic or half-way bounce-back walls (moving in x at `u_wall_bottom`,
//! `u_wall_top`, as in 2D); z periodic or walls at rest. A population whose
//! source lies beyond a wall, in y or in z or both (the edges of a duct), is
//! the node's own opposite one, plus 6 w_i c_i.u_w when the wall it crosses in
//! y moves. Collision: BGK or TRT with the Guo source (the 2D operator of
//! cpu::fluid with a third component). Rows (y, z) run in parallel (rayon).
use crate::lattice3::{CX3, CY3, CZ3, OPP3, Q3, W3};
use crate::params::{LbmParams, BOUNDARY_Y_WALLS, BOUNDARY_Z_WALLS};
use rayon::prelude::*;

/// Cells along z (1 for a 2D lattice).
pub fn nz(p: &LbmParams) -> usize {
    p.nz.max(1) as usize
}

/// Cells of the lattice.
pub fn cells3(p: &LbmParams) -> usize {
    p.nx as usize * p.ny as usize * nz(p)
}

/// Macroscopic output of one step, written when `LbmParams::write_macro` is 1.
pub struct Macro3<'a> {
    /// Density per cell.
    pub rho: &'a mut [f64],
    /// Velocity per cell, interleaved (ux, uy, uz), with the Guo half-force shift.
    pub u: &'a mut [f64],
}

/// Density and Guo-shifted velocity u = (sum c f + F/2) / rho.
#[inline(always)]
pub fn macroscopic3(p: &LbmParams, f: &[f64; Q3]) -> (f64, [f64; 3]) {
    let rho: f64 = f.iter().sum();
    let mut j = [0.5 * p.force_x, 0.5 * p.force_y, 0.5 * p.force_z];
    for i in 1..Q3 {
        j[0] += CX3[i] as f64 * f[i];
        j[1] += CY3[i] as f64 * f[i];
        j[2] += CZ3[i] as f64 * f[i];
    }
    let inv = 1.0 / rho;
    (rho, j.map(|v| v * inv))
}

/// Post-collision populations of one node: the symmetric and antisymmetric
/// parts of f - f_eq relax with omega+ and omega- (TRT; BGK when they are
/// equal), the Guo source split likewise and scaled by (1 - omega/2)
/// (Guo, Zheng & Shi 2002; Ginzburg, Verhaeghe & d'Humieres 2008).
#[inline(always)]
pub fn collide3(p: &LbmParams, f: &[f64; Q3], rho: f64, u: [f64; 3]) -> [f64; Q3] {
    let force = [p.force_x, p.force_y, p.force_z];
    let (wp, wm) = (p.omega_plus, p.omega_minus);
    let (sp, sm) = (1.0 - 0.5 * wp, 1.0 - 0.5 * wm);
    let usq = 1.5 * (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]);
    let uf = 3.0 * (u[0] * force[0] + u[1] * force[1] + u[2] * force[2]);
    let mut out = [0.0; Q3];
    let feq0 = W3[0] * rho * (1.0 - usq);
    out[0] = f[0] - wp * (f[0] - feq0) + sp * W3[0] * (-uf);
    for i in (1..Q3).step_by(2) {
        let j = OPP3[i];
        let c = [CX3[i] as f64, CY3[i] as f64, CZ3[i] as f64];
        let cu = c[0] * u[0] + c[1] * u[1] + c[2] * u[2];
        let cf = c[0] * force[0] + c[1] * force[1] + c[2] * force[2];
        let w = W3[i];
        let wr = w * rho;
        let eqp = wr * (1.0 + 4.5 * cu * cu - usq);
        let eqm = wr * 3.0 * cu;
        let fp = 0.5 * (f[i] + f[j]);
        let fm = 0.5 * (f[i] - f[j]);
        let sym = -wp * (fp - eqp) + sp * w * (9.0 * cu * cf - uf);
        let asym = -wm * (fm - eqm) + sm * w * 3.0 * cf;
        out[i] = f[i] + sym + asym;
        out[j] = f[j] + sym - asym;
    }
    out
}

/// Where population i of row (y, z) comes from: the source row (y, z), or a
/// bounce-back at a wall (the node's own opposite population), and the
/// momentum a moving wall adds.
#[derive(Clone, Copy)]
struct Source {
    plane: usize,
    /// First cell of the source row.
    row: usize,
    bounce: bool,
    add: f64,
}

fn row_sources(p: &LbmParams, y: usize, z: usize) -> [Source; Q3] {
    let (nx, ny, nz) = (p.nx as usize, p.ny as usize, nz(p));
    let (walls_y, walls_z) = (
        p.boundary_y == BOUNDARY_Y_WALLS,
        p.boundary_z == BOUNDARY_Z_WALLS,
    );
    let own = (z * ny + y) * nx;
    std::array::from_fn(|i| {
        let ys = y as i64 - CY3[i] as i64;
        let zs = z as i64 - CZ3[i] as i64;
        let out_y = ys < 0 || ys >= ny as i64;
        let out_z = zs < 0 || zs >= nz as i64;
        if (out_y && walls_y) || (out_z && walls_z) {
            let uw = if !(out_y && walls_y) {
                0.0
            } else if ys < 0 {
                p.u_wall_bottom
            } else {
                p.u_wall_top
            };
            return Source {
                plane: OPP3[i],
                row: own,
                bounce: true,
                add: 6.0 * W3[i] * CX3[i] as f64 * uw,
            };
        }
        let ys = ys.rem_euclid(ny as i64) as usize;
        let zs = zs.rem_euclid(nz as i64) as usize;
        Source {
            plane: i,
            row: (zs * ny + ys) * nx,
            bounce: false,
            add: 0.0,
        }
    })
}

/// Pulls the 19 populations of node (x, y, z) with the boundaries applied.
pub fn pull3(p: &LbmParams, f: &[f64], x: usize, y: usize, z: usize) -> [f64; Q3] {
    pull_with(p, f, &row_sources(p, y, z), x)
}

#[inline(always)]
fn pull_with(p: &LbmParams, f: &[f64], src: &[Source; Q3], x: usize) -> [f64; Q3] {
    let nx = p.nx as usize;
    let n = cells3(p);
    std::array::from_fn(|i| {
        let s = src[i];
        let xs = if s.bounce {
            x
        } else {
            (x as i64 - CX3[i] as i64).rem_euclid(nx as i64) as usize
        };
        f[s.plane * n + s.row + xs] + s.add
    })
}

/// One step of the 3D lattice: f (post-collision) -> f_next, and the macroscopic
/// fields into `out` when given.
pub fn stream_collide3(p: &LbmParams, f: &[f64], f_next: &mut [f64], out: Option<Macro3>) {
    let (nx, ny) = (p.nx as usize, p.ny as usize);
    let n = cells3(p);
    assert!(f.len() == Q3 * n && f_next.len() == Q3 * n);
    // rows of f_next: plane i of row r is f_next[i n + r nx ..][..nx]; each row's
    // 19 pieces are written by one task
    let rows = n / nx;
    let next = SharedMut(f_next.as_mut_ptr());
    let macro_out = out.map(|m| (SharedMut(m.rho.as_mut_ptr()), SharedMut(m.u.as_mut_ptr())));
    // Per row: the two end cells (x wraps) one by one; the cells between as
    // loops over x on 19 slices of f shifted by -c_x (no copy; a moving wall's
    // bounce-back plane, which adds a constant, is copied into a buffer with
    // it), collided straight into the 19 output rows.
    (0..rows).into_par_iter().for_each_init(
        || vec![0.0; (Q3 + 6) * nx],
        |buf, r| {
            let (y, z) = (r % ny, r / ny);
            let src = row_sources(p, y, z);
            // SAFETY: plane i of row r belongs to this task; f_next holds Q3 n values
            let mut outs: [&mut [f64]; Q3] = std::array::from_fn(|i| unsafe {
                std::slice::from_raw_parts_mut(next.at(i * n + r * nx), nx)
            });
            let put_macro = |x: usize, rho: f64, u: [f64; 3]| {
                if let Some((rp, up)) = macro_out {
                    let c = r * nx + x;
                    // SAFETY: cell c belongs to row r alone; rho holds n and u 3 n values
                    unsafe {
                        *rp.at(c) = rho;
                        for (a, v) in u.iter().enumerate() {
                            *up.at(3 * c + a) = *v;
                        }
                    }
                }
            };
            for x in [0, nx - 1] {
                let fi = pull_with(p, f, &src, x);
                let (rho, u) = macroscopic3(p, &fi);
                let post = collide3(p, &fi, rho, u);
                for (o, v) in outs.iter_mut().zip(post) {
                    o[x] = v;
                }
                put_macro(x, rho, u);
            }
            if nx <= 2 {
                return;
            }
            let m = nx - 2;
            let (copies, mom) = buf.split_at_mut(Q3 * nx);
            let mut copies = copies.chunks_mut(nx);
            let ins: [&[f64]; Q3] = std::array::from_fn(|i| {
                let s = src[i];
                let shift = if s.bounce { 0 } else { CX3[i] as isize };
                let start = ((s.plane * n + s.row) as isize + 1 - shift) as usize;
                let row = &f[start..start + m];
                if s.add == 0.0 {
                    row
                } else {
                    let c = copies.next().expect("a buffer a plane");
                    c[..m].iter_mut().zip(row).for_each(|(d, v)| *d = v + s.add);
                    &c[..m]
                }
            });
            let mut inner: [&mut [f64]; Q3] = outs.each_mut().map(|o| &mut o[1..nx - 1]);
            collide_row(p, &ins, &mut inner, &mut mom[..], m);
            if macro_out.is_some() {
                let (rho, j) = mom.split_at(m);
                for k in 0..m {
                    put_macro(k + 1, rho[k], [j[k], j[m + k], j[2 * m + k]]);
                }
            }
        },
    );
}

/// [`macroscopic3`] and [`collide3`] for a row of `nx` cells held plane by
/// plane (`inb[i nx + x]`), into `outb` likewise and `mom` (rho, then ux, uy,
/// uz, nx each): the same operations in the same order, written as loops over
/// x that the compiler vectorises.
fn collide_row(
    p: &LbmParams,
    inb: &[&[f64]; Q3],
    outb: &mut [&mut [f64]; Q3],
    mom: &mut [f64],
    nx: usize,
) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
            // SAFETY: the features were detected at run time.
            unsafe { collide_row_avx2(p, inb, outb, mom, nx) };
            return;
        }
    }
    collide_row_generic(p, inb, outb, mom, nx);
}

/// [`collide_row_generic`] compiled for AVX2 and FMA (no contraction: the same
/// roundings as the generic code).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn collide_row_avx2(
    p: &LbmParams,
    inb: &[&[f64]; Q3],
    outb: &mut [&mut [f64]; Q3],
    mom: &mut [f64],
    nx: usize,
) {
    collide_row_generic(p, inb, outb, mom, nx);
}

#[inline(always)]
fn collide_row_generic(
    p: &LbmParams,
    inb: &[&[f64]; Q3],
    outb: &mut [&mut [f64]; Q3],
    mom: &mut [f64],
    nx: usize,
) {
    let plane = |i: usize| &inb[i][..nx];
    let (rho, j) = mom.split_at_mut(nx);
    let (jx, j) = j.split_at_mut(nx);
    let (jy, j) = j.split_at_mut(nx);
    let (jz, j) = j.split_at_mut(nx);
    let (usq, uf) = j.split_at_mut(nx);
    rho.fill(0.0);
    for i in 0..Q3 {
        rho.iter_mut().zip(plane(i)).for_each(|(r, v)| *r += v);
    }
    let force = [p.force_x, p.force_y, p.force_z];
    for (a, (ja, cs)) in [(&mut *jx, &CX3), (&mut *jy, &CY3), (&mut *jz, &CZ3)]
        .into_iter()
        .enumerate()
    {
        ja.fill(0.5 * force[a]);
        // the ten velocities with a component along a (adding 0 c_i f_i for the
        // others changes nothing but the sign of an exact zero)
        for (i, &ci) in cs.iter().enumerate().skip(1) {
            match ci {
                1 => ja.iter_mut().zip(plane(i)).for_each(|(s, v)| *s += v),
                -1 => ja.iter_mut().zip(plane(i)).for_each(|(s, v)| *s -= v),
                _ => {}
            }
        }
        ja.iter_mut()
            .zip(rho.iter())
            .for_each(|(s, r)| *s *= 1.0 / r);
    }
    let (wp, wm) = (p.omega_plus, p.omega_minus);
    let (sp, sm) = (1.0 - 0.5 * wp, 1.0 - 0.5 * wm);
    let (ux, uy, uz, rho) = (&*jx, &*jy, &*jz, &*rho);
    for x in 0..nx {
        usq[x] = 1.5 * (ux[x] * ux[x] + uy[x] * uy[x] + uz[x] * uz[x]);
        uf[x] = 3.0 * (ux[x] * force[0] + uy[x] * force[1] + uz[x] * force[2]);
    }
    let (usq, uf) = (&*usq, &*uf);
    {
        let (f0, o0) = (plane(0), &mut *outb[0]);
        for x in 0..nx {
            let feq0 = W3[0] * rho[x] * (1.0 - usq[x]);
            o0[x] = f0[x] - wp * (f0[x] - feq0) + sp * W3[0] * (-uf[x]);
        }
    }
    for i in (1..Q3).step_by(2) {
        let j = OPP3[i];
        let c = [CX3[i] as f64, CY3[i] as f64, CZ3[i] as f64];
        let cf = c[0] * force[0] + c[1] * force[1] + c[2] * force[2];
        let w = W3[i];
        let (fi, fj) = (plane(i), plane(j));
        let (lo, hi) = outb.split_at_mut(j);
        let (oi, oj) = (&mut *lo[i], &mut *hi[0]);
        for x in 0..nx {
            let cu = c[0] * ux[x] + c[1] * uy[x] + c[2] * uz[x];
            let wr = w * rho[x];
            let eqp = wr * (1.0 + 4.5 * cu * cu - usq[x]);
            let eqm = wr * 3.0 * cu;
            let fp = 0.5 * (fi[x] + fj[x]);
            let fm = 0.5 * (fi[x] - fj[x]);
            let sym = -wp * (fp - eqp) + sp * w * (9.0 * cu * cf - uf[x]);
            let asym = -wm * (fm - eqm) + sm * w * 3.0 * cf;
            oi[x] = fi[x] + sym + asym;
            oj[x] = fj[x] + sym - asym;
        }
    }
}

/// A pointer the row tasks write through, each to its own cells.
#[derive(Clone, Copy)]
struct SharedMut(*mut f64);

impl SharedMut {
    /// Element k (the caller keeps it in bounds and owned by its task).
    unsafe fn at(self, k: usize) -> *mut f64 {
        // SAFETY: the caller's
        unsafe { self.0.add(k) }
    }
}
// SAFETY: the tasks write disjoint cells (stream_collide3)
unsafe impl Send for SharedMut {}
unsafe impl Sync for SharedMut {}

/// Total mass and momentum of the populations f (post-collision, before the
/// next pull): the conserved sums of the periodic and walled lattice.
pub fn totals3(f: &[f64]) -> (f64, [f64; 3]) {
    let n = f.len() / Q3;
    let mut m = 0.0;
    let mut j = [0.0; 3];
    for i in 0..Q3 {
        let s: f64 = f[i * n..(i + 1) * n].iter().sum();
        m += s;
        j[0] += CX3[i] as f64 * s;
        j[1] += CY3[i] as f64 * s;
        j[2] += CZ3[i] as f64 * s;
    }
    (m, j)
}
