//! CPU reference of the D3Q19 fused pull stream-collide step (`stream_collide3`,
//! the twin of kernels/fluid3.cu): the 3D lattice of docs/DESIGN.md ("3D").
//!
//! Layout: `f[i n + c]`, c = (z ny + y) nx + x, n = nx ny nz; `f` holds
//! post-collision values, one call pulls `f_i(x) = f*_i(x - c_i)`, applies the
//! boundaries, collides and writes `f_next`. Boundaries per axis: x periodic,
//! or a Zou-He velocity inlet and pressure outlet (Hecht & Harting 2010);
//! y periodic or half-way bounce-back walls (moving in x at `u_wall_bottom`,
//! `u_wall_top`, as in 2D); z periodic or walls at rest. A population whose
//! source lies beyond a wall, in y or in z or both (the edges of a duct), is
//! the node's own opposite one, plus 6 w_i c_i.u_w when the wall it crosses in
//! y moves. Collision: BGK or TRT with the Guo source (the 2D operator of
//! cpu::fluid with a third component). Bands of rows (y, z) run in parallel
//! (rayon); `stream_collide3` describes the step's structure.
use crate::lattice3::{CX3, CY3, CZ3, OPP3, Q3, W3};
use crate::params::{LbmParams, BOUNDARY_X_INLET_OUTLET, BOUNDARY_Y_WALLS, BOUNDARY_Z_WALLS};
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
        // one step past an end at most: a compare, not a division
        let wrap = |v: i64, m: usize| {
            if v < 0 {
                v + m as i64
            } else if v >= m as i64 {
                v - m as i64
            } else {
                v
            }
        };
        let (ys, zs) = (wrap(ys, ny) as usize, wrap(zs, nz) as usize);
        Source {
            plane: i,
            row: (zs * ny + ys) * nx,
            bounce: false,
            add: 0.0,
        }
    })
}

/// The populations node (x, y, z) pulls in one step, boundaries included, as
/// [`stream_collide3`] does before it collides (the same values to the bit):
/// for the passes that redo single cells (`cpu::psc3`). `inlet` as there.
pub fn pull_node3(
    p: &LbmParams,
    f: &[f64],
    x: usize,
    y: usize,
    z: usize,
    inlet: &[f64],
) -> [f64; Q3] {
    let src = row_sources(p, y, z);
    let (mut fi, _) = pull_wrapped3(p, f, &src, x);
    zou_he3(p, &mut fi, x, y, z, inlet);
    fi
}

/// The pull of cell x of the row whose sources are `src`, before the Zou-He
/// step: the y and z boundaries applied and x wrapped, and the bit mask of
/// the populations that came across x (from the other end's cell, not
/// bounced back).
fn pull_wrapped3(p: &LbmParams, f: &[f64], src: &[Source; Q3], x: usize) -> ([f64; Q3], u32) {
    let (nx, n) = (p.nx as usize, cells3(p));
    let mut crossed = 0u32;
    let fi = std::array::from_fn(|i| {
        let s = &src[i];
        let xs = if s.bounce {
            x
        } else {
            let xs = x as isize - CX3[i] as isize;
            if xs < 0 || xs >= nx as isize {
                crossed |= 1 << i;
            }
            xs.rem_euclid(nx as isize) as usize
        };
        f[s.plane * n + s.row + xs] + s.add
    });
    (fi, crossed)
}

/// The Zou-He step of an end cell of row (y, z) (nothing elsewhere, or with x
/// periodic); `inlet` as for [`stream_collide3`].
fn zou_he3(p: &LbmParams, fi: &mut [f64; Q3], x: usize, y: usize, z: usize, inlet: &[f64]) {
    if p.boundary_x == BOUNDARY_X_INLET_OUTLET {
        if x == 0 {
            zou_he_inlet3(fi, inlet[z * p.ny as usize + y]);
        } else if x == p.nx as usize - 1 {
            zou_he_outlet3(fi, p.rho_outlet);
        }
    }
}

/// The x momentum the inlet (`[0]`) and the outlet (`[1]`) put into the fluid
/// in the next pull of the post-collision populations `f` (zero with x
/// periodic), the 3D twin of `cpu::fluid::boundary_momentum`: what crosses
/// each end's face, the populations Zou-He sets coming in, less the
/// populations leaving. The pull wraps x before Zou-He (as
/// `stream_collide3` does); so per end cell, what Zou-He changes,
/// c_i,x (f_i - f_i pulled), and for each population it replaces (the ones
/// from beyond x) the momentum of the one the pull had taken there: one
/// that came across x is the other end's population leaving through its
/// face, c_i,x f_i gained here and lost there; one a wall bounced back (on
/// the end's rim, next to a wall) comes from this cell's own population
/// leaving through the face, and the end takes what the bounce gave,
/// 2 c_i,x f*_opp(i) + c_i,x 6 w_i c_i.u_w, which `wall_force3` leaves out.
/// With `wall_force3`, the exact momentum change of the pull: every other
/// population is streamed, which moves momentum without changing its sum,
/// or bounced back by a wall, which `wall_force3` counts. `inlet` as for
/// [`stream_collide3`]. A diagnostic on the host (`budget.csv`).
pub fn boundary_momentum3(p: &LbmParams, f: &[f64], inlet: &[f64]) -> [f64; 2] {
    let (nx, ny, n) = (p.nx as usize, p.ny as usize, cells3(p));
    assert_eq!(f.len(), Q3 * n);
    let mut gain = [0.0; 2];
    if p.boundary_x != BOUNDARY_X_INLET_OUTLET {
        return gain;
    }
    for z in 0..nz(p) {
        for y in 0..ny {
            let src = row_sources(p, y, z);
            for (end, x) in [(0, 0), (1, nx - 1)] {
                let (pulled, crossed) = pull_wrapped3(p, f, &src, x);
                let mut fi = pulled;
                zou_he3(p, &mut fi, x, y, z, inlet);
                for (i, s) in src.iter().enumerate() {
                    let cx = CX3[i] as f64;
                    gain[end] += cx * (fi[i] - pulled[i]);
                    if crossed & (1 << i) != 0 {
                        gain[end] += cx * pulled[i];
                        gain[1 - end] -= cx * pulled[i];
                    } else if s.bounce && replaced(p, x, i) {
                        gain[end] += cx * (f[s.plane * n + s.row + x] + pulled[i]);
                    }
                }
            }
        }
    }
    gain
}

/// Whether Zou-He replaces population i of an end cell x (with an inlet and
/// outlet: the populations from beyond x).
fn replaced(p: &LbmParams, x: usize, i: usize) -> bool {
    p.boundary_x == BOUNDARY_X_INLET_OUTLET
        && ((x == 0 && CX3[i] > 0) || (x == p.nx as usize - 1 && CX3[i] < 0))
}

/// The x force on the walls `[y = 0, y = ny, z = 0, z = nz]` (zero where the
/// axis is periodic) in the next pull of the post-collision populations `f`:
/// the x momentum the fluid loses through each wall in one step, summed over
/// the wall (lattice units), the 3D twin of `cpu::fluid::wall_force`. A
/// population from beyond a wall is the node's own opposite one plus
/// 6 w_i c_i.u_w (half-way bounce-back; Ladd 1994, Krueger et al. 2017,
/// sec. 5.4.3), so the fluid gains 2 c_i,x f*_opp(i) + c_i,x 6 w_i c_i.u_w
/// per link and the wall takes the opposite. A link across a y and a z wall
/// (an edge of the duct) has c_x = 0 in D3Q19 and carries no x momentum; it
/// is counted on the y wall. With an inlet and outlet, the links of the end
/// cells whose bounce Zou-He replaces are the ends' (`boundary_momentum3`):
/// unlike the plane channel's two corner nodes (which `wall_force` counts as
/// bounce-back) they line the whole rim of each end (44 of the 144 cells of
/// a 12 x 12 section), and counted as bounce-back they would take more than
/// half of the inlet's term from it and turn the outlet's into a push along
/// x (the settled duct of tests/budget.rs). A diagnostic on the host: the
/// CUDA engine's f (`Engine::f`) gives the same numbers.
pub fn wall_force3(p: &LbmParams, f: &[f64]) -> [f64; 4] {
    let (nx, ny) = (p.nx as usize, p.ny as usize);
    let n = cells3(p);
    assert_eq!(f.len(), Q3 * n);
    let walls_y = p.boundary_y == BOUNDARY_Y_WALLS;
    let mut gain = [0.0; 4];
    for z in 0..nz(p) {
        for y in 0..ny {
            let src = row_sources(p, y, z);
            for (i, s) in src.iter().enumerate().filter(|(_, s)| s.bounce) {
                let ys = y as i64 - CY3[i] as i64;
                let wall = if walls_y && (ys < 0 || ys >= ny as i64) {
                    usize::from(ys >= 0)
                } else {
                    2 + usize::from(z as i64 - CZ3[i] as i64 >= 0)
                };
                let dc = (CX3[i] - CX3[s.plane]) as f64;
                for x in (0..nx).filter(|&x| !replaced(p, x, i)) {
                    gain[wall] += dc * f[s.plane * n + s.row + x] + CX3[i] as f64 * s.add;
                }
            }
        }
    }
    gain.map(|g| -g)
}

/// One step of the 3D lattice: f (post-collision) -> f_next, and the macroscopic
/// fields into `out` when given.
///
/// Structure: the rows (y, z) are cut into bands of consecutive rows (about
/// 8192 cells), one rayon task each, which owns its pieces of the 19 output
/// planes (and of rho and u). A band runs its rows in order ([`run_band`]:
/// the row's sources, without divisions), and each row in chunks of [`L`]
/// cells aligned with the row's start ([`run_row`]): a chunk clear of the
/// row's two end cells loads its 19 populations as 19 runs of L consecutive
/// values of the source rows (shifted by -c_x), a chunk holding an end cell
/// gathers them one by one with x wrapped (lanes past the row's end hold the
/// rest state and are not written). Either way the chunk is collided in one
/// pass ([`collide_chunk`], the same arithmetic for every cell, compiled for
/// AVX2 + FMA where the CPU has them) and written out as 19 runs of L values:
/// per cell 19 loads and 19 stores, no buffers in between.
///
/// With an inlet and outlet (`BOUNDARY_X_INLET_OUTLET`) the end cells of each
/// row take the Zou-He step after their pull ([`zou_he_inlet3`] with the row's
/// velocity `inlet[z ny + y]`, [`developed::inlet_profile`](crate::developed::inlet_profile),
/// and [`zou_he_outlet3`] with `rho_outlet`); the populations they replace are
/// the ones that would come from beyond x. `inlet` is unread otherwise.
pub fn stream_collide3(
    p: &LbmParams,
    f: &[f64],
    f_next: &mut [f64],
    out: Option<Macro3>,
    inlet: &[f64],
) {
    let nx = p.nx as usize;
    let n = cells3(p);
    assert!(f.len() == Q3 * n && f_next.len() == Q3 * n);
    let io = p.boundary_x == BOUNDARY_X_INLET_OUTLET;
    assert!(
        !io || inlet.len() == n / nx,
        "stream_collide3: the inlet needs ny nz = {} values, got {}",
        n / nx,
        inlet.len()
    );
    let rows = n / nx;
    // bands of about 8192 cells, and at least four per thread
    let threads = rayon::current_num_threads();
    let rows_per_band = (8192 / nx).clamp(1, rows.div_ceil(4 * threads).max(1));
    let band_cells = rows_per_band * nx;
    let mut bands: Vec<Vec<&mut [f64]>> = (0..rows.div_ceil(rows_per_band))
        .map(|_| Vec::with_capacity(Q3))
        .collect();
    for plane in f_next.chunks_mut(n) {
        for (b, piece) in plane.chunks_mut(band_cells).enumerate() {
            bands[b].push(piece);
        }
    }
    type Bands<'a> = Vec<Option<&'a mut [f64]>>;
    let (mut rho_bands, mut u_bands): (Bands, Bands) = match out {
        Some(m) => (
            m.rho.chunks_mut(band_cells).map(Some).collect(),
            m.u.chunks_mut(3 * band_cells).map(Some).collect(),
        ),
        None => (
            (0..bands.len()).map(|_| None).collect(),
            (0..bands.len()).map(|_| None).collect(),
        ),
    };
    let k = Coeffs::new(p);
    let force = p.force_x != 0.0 || p.force_y != 0.0 || p.force_z != 0.0;
    let bgk = p.omega_minus == p.omega_plus;
    bands
        .par_iter_mut()
        .zip(rho_bands.par_iter_mut())
        .zip(u_bands.par_iter_mut())
        .enumerate()
        .for_each(|(b, ((outs, rho), u))| {
            let mut it = outs.iter_mut();
            let mut outs: [&mut [f64]; Q3] =
                std::array::from_fn(|_| &mut **it.next().expect("19 planes"));
            let mut m = match (rho.as_deref_mut(), u.as_deref_mut()) {
                (Some(rho), Some(u)) => Some(Macro3 { rho, u }),
                _ => None,
            };
            let band = Band {
                r0: b * rows_per_band,
                outs: &mut outs,
                out: m.as_mut(),
                inlet,
            };
            match (force, bgk) {
                (false, true) => run_band::<false, true>(p, &k, f, band),
                (false, false) => run_band::<false, false>(p, &k, f, band),
                (true, true) => run_band::<true, true>(p, &k, f, band),
                (true, false) => run_band::<true, false>(p, &k, f, band),
            }
        });
}

/// Cells of one chunk of a row: one AVX2 register of f64.
const L: usize = 4;

/// One quantity of the L cells of a chunk. Each operation is a loop over the
/// lanes, which the compiler makes one vector instruction: the arithmetic of
/// [`collide_chunk`] reads as that of one cell.
#[derive(Clone, Copy)]
struct V([f64; L]);

impl V {
    #[inline(always)]
    fn splat(v: f64) -> V {
        V([v; L])
    }

    /// self a + b, rounded once (a fused multiply-add).
    #[inline(always)]
    fn mul_add(self, a: V, b: V) -> V {
        V(std::array::from_fn(|l| self.0[l].mul_add(a.0[l], b.0[l])))
    }
}

/// V op V, f64 op V and V op f64, lane by lane.
macro_rules! lanewise {
    ($($tr:ident $f:ident $op:tt),*) => {$(
        impl std::ops::$tr for V {
            type Output = V;
            #[inline(always)]
            fn $f(self, o: V) -> V {
                V(std::array::from_fn(|l| self.0[l] $op o.0[l]))
            }
        }
        impl std::ops::$tr<V> for f64 {
            type Output = V;
            #[inline(always)]
            fn $f(self, o: V) -> V {
                V(std::array::from_fn(|l| self $op o.0[l]))
            }
        }
        impl std::ops::$tr<f64> for V {
            type Output = V;
            #[inline(always)]
            fn $f(self, o: f64) -> V {
                V(std::array::from_fn(|l| self.0[l] $op o))
            }
        }
    )*};
}
lanewise!(Add add +, Sub sub -, Mul mul *, Div div /);

impl std::ops::Neg for V {
    type Output = V;
    #[inline(always)]
    fn neg(self) -> V {
        V(self.0.map(|v| -v))
    }
}

/// The constants of one step's collision.
struct Coeffs {
    force: [f64; 3],
    wp: f64,
    wm: f64,
    sp: f64,
    sm: f64,
    /// c_i.F per population.
    cf: [f64; Q3],
}

impl Coeffs {
    fn new(p: &LbmParams) -> Coeffs {
        let force = [p.force_x, p.force_y, p.force_z];
        let (wp, wm) = (p.omega_plus, p.omega_minus);
        Coeffs {
            force,
            wp,
            wm,
            sp: 1.0 - 0.5 * wp,
            sm: 1.0 - 0.5 * wm,
            cf: std::array::from_fn(|i| {
                CX3[i] as f64 * force[0] + CY3[i] as f64 * force[1] + CZ3[i] as f64 * force[2]
            }),
        }
    }
}

/// A band's share of the output: rows r0.. of the 19 planes, and of the
/// macroscopic fields when they are written.
struct Band<'a, 'b> {
    r0: usize,
    outs: &'a mut [&'b mut [f64]; Q3],
    out: Option<&'a mut Macro3<'b>>,
    /// The inlet's velocity of every row of the lattice (with an inlet).
    inlet: &'a [f64],
}

/// [`run_band_generic`], dispatched to its AVX2 + FMA build where the CPU has them.
#[inline(always)]
fn run_band<const FORCE: bool, const BGK: bool>(p: &LbmParams, k: &Coeffs, f: &[f64], band: Band) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
            // SAFETY: the features were detected at run time.
            unsafe { run_band_avx2::<FORCE, BGK>(p, k, f, band) };
            return;
        }
    }
    run_band_generic::<FORCE, BGK>(p, k, f, band);
}

/// [`run_band_generic`] compiled for AVX2 and FMA (no contraction: the
/// roundings of the generic code).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn run_band_avx2<const FORCE: bool, const BGK: bool>(
    p: &LbmParams,
    k: &Coeffs,
    f: &[f64],
    band: Band,
) {
    run_band_generic::<FORCE, BGK>(p, k, f, band);
}

/// The rows of one band, in order.
#[inline(always)]
fn run_band_generic<const FORCE: bool, const BGK: bool>(
    p: &LbmParams,
    k: &Coeffs,
    f: &[f64],
    band: Band,
) {
    let (nx, ny) = (p.nx as usize, p.ny as usize);
    let n = cells3(p);
    let Band {
        r0,
        outs,
        mut out,
        inlet,
    } = band;
    let io = p.boundary_x == BOUNDARY_X_INLET_OUTLET;
    for r in r0..r0 + outs[0].len() / nx {
        let (y, z) = (r % ny, r / ny);
        let src = row_sources(p, y, z);
        let base: [usize; Q3] = std::array::from_fn(|i| src[i].plane * n + src[i].row);
        let shift: [isize; Q3] =
            std::array::from_fn(|i| if src[i].bounce { 0 } else { CX3[i] as isize });
        let add: [f64; Q3] = std::array::from_fn(|i| src[i].add);
        let row = Row {
            nx,
            f,
            base: &base,
            shift: &shift,
            add: &add,
            at: (r - r0) * nx,
            ends: io.then(|| (inlet.get(r).copied().unwrap_or(0.0), p.rho_outlet)),
        };
        if add.iter().any(|&a| a != 0.0) {
            run_row::<FORCE, BGK, true>(k, &row, outs, out.as_deref_mut());
        } else {
            run_row::<FORCE, BGK, false>(k, &row, outs, out.as_deref_mut());
        }
    }
}

/// The pull of one row: population i of cell x comes from f[base_i + x - shift_i]
/// (shift_i = c_ix, or 0 for a bounce-back) with x - shift_i wrapped, plus add_i.
struct Row<'a> {
    nx: usize,
    f: &'a [f64],
    base: &'a [usize; Q3],
    shift: &'a [isize; Q3],
    add: &'a [f64; Q3],
    /// Offset of the row in the band's output.
    at: usize,
    /// With an inlet and outlet: the row's inlet velocity and the outlet
    /// density, for the Zou-He step of its end cells.
    ends: Option<(f64, f64)>,
}

/// `body` once for each constant `I` of the list (the compiler then knows c_I
/// and folds the branches on it).
macro_rules! unroll {
    ($i:ident in [$($n:literal),*] $body:block) => {
        $({
            const $i: usize = $n;
            $body
        })*
    };
}

/// One row, chunk by chunk (`ADD`: a moving wall adds to some populations).
/// Each chunk's collision is followed by the loads of the next chunk and then
/// by its own stores: a load placed after a store whose address matches it in
/// the low 12 bits waits for that store (4K aliasing), and the 19 planes of f
/// and f_next lie a multiple of 4 KiB apart whenever n is a multiple of 512,
/// so that the loads of a chunk would otherwise wait for the stores of the
/// one before.
#[inline(always)]
fn run_row<const FORCE: bool, const BGK: bool, const ADD: bool>(
    k: &Coeffs,
    row: &Row,
    outs: &mut [&mut [f64]; Q3],
    mut out: Option<&mut Macro3>,
) {
    let nx = row.nx;
    // filled by loops (array::from_fn may stay out of line), once per row
    let mut fin = [V::splat(0.0); Q3];
    load_chunk::<ADD>(row, 0, &mut fin);
    for x0 in (0..nx).step_by(L) {
        let (post, rho, u) = collide_chunk::<FORCE, BGK>(k, &fin);
        if x0 + L < nx {
            load_chunk::<ADD>(row, x0 + L, &mut fin);
        }
        let o = row.at + x0;
        let len = L.min(nx - x0);
        if len == L {
            unroll!(I in [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18] {
                outs[I][o..o + L].copy_from_slice(&post[I].0);
            });
        } else {
            for (d, v) in outs.iter_mut().zip(&post) {
                d[o..o + len].copy_from_slice(&v.0[..len]);
            }
        }
        if let Some(m) = out.as_deref_mut() {
            for l in 0..len {
                m.rho[o + l] = rho.0[l];
                for (a, ua) in u.iter().enumerate() {
                    m.u[3 * (o + l) + a] = ua.0[l];
                }
            }
        }
    }
}

/// The populations of the chunk at x0 of a row into `fin`: away from the
/// row's ends 19 runs of L consecutive values of the source rows, else one by
/// one with x wrapped (the rest state past the end).
#[inline(always)]
fn load_chunk<const ADD: bool>(row: &Row, x0: usize, fin: &mut [V; Q3]) {
    let nx = row.nx;
    if x0 >= 1 && x0 + L < nx {
        unroll!(I in [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18] {
            let s = (row.base[I] + x0).wrapping_add_signed(-row.shift[I]);
            fin[I] = V(row.f[s..s + L].try_into().expect("L values"));
            if ADD {
                fin[I] = fin[I] + row.add[I];
            }
        });
        return;
    }
    for (i, v) in fin.iter_mut().enumerate() {
        for (l, vl) in v.0.iter_mut().enumerate() {
            let x = x0 + l;
            if x >= nx {
                *vl = W3[i];
                continue;
            }
            let mut xs = x as isize - row.shift[i];
            if xs < 0 {
                xs += nx as isize;
            } else if xs >= nx as isize {
                xs -= nx as isize;
            }
            *vl = row.f[row.base[i] + xs as usize] + row.add[i];
        }
    }
    // the end cells of an inlet and outlet: the populations from beyond x
    // (wrapped above) are replaced
    if let Some((u_in, rho_out)) = row.ends {
        for l in 0..L {
            let x = x0 + l;
            if x != 0 && x != nx - 1 {
                continue;
            }
            let mut fi: [f64; Q3] = std::array::from_fn(|i| fin[i].0[l]);
            if x == 0 {
                zou_he_inlet3(&mut fi, u_in);
            } else {
                zou_he_outlet3(&mut fi, rho_out);
            }
            for (v, a) in fin.iter_mut().zip(fi) {
                v.0[l] = a;
            }
        }
    }
}

/// c_i.u for velocity I: the sum of the components of u along which c_i is
/// nonzero, with their signs (the value of c_x u_x + c_y u_y + c_z u_z
/// without its products with 0 and 1).
#[inline(always)]
fn c_dot<const I: usize>(u: &[V; 3]) -> V {
    let mut s: Option<V> = None;
    for (a, c) in [CX3[I], CY3[I], CZ3[I]].into_iter().enumerate() {
        s = match (c, s) {
            (1, None) => Some(u[a]),
            (-1, None) => Some(-u[a]),
            (1, Some(s)) => Some(s + u[a]),
            (-1, Some(s)) => Some(s - u[a]),
            (_, s) => s,
        };
    }
    s.expect("a moving population")
}

/// The moments of a chunk that the collision of every population uses.
struct Moments {
    rho: V,
    u: [V; 3],
    /// 3/2 u.u
    usq: V,
    /// 3 u.F (zero without a force)
    uf: V,
}

/// [`macroscopic3`] and [`collide3`] for the L cells of a chunk: the
/// populations after collision, rho and u. BGK (omega- = omega+) takes the
/// direct form f* = f + omega (feq - f) + (1 - omega/2) S with fused
/// multiply-adds (cpu::fluid's), TRT the form of [`collide3`]; `FORCE = false`
/// drops the Guo source, which is zero then.
#[inline(always)]
fn collide_chunk<const FORCE: bool, const BGK: bool>(
    k: &Coeffs,
    f: &[V; Q3],
) -> ([V; Q3], V, [V; 3]) {
    // moments, in macroscopic3's order
    let mut rho = f[0];
    let mut j = k.force.map(|g| V::splat(0.5 * g));
    unroll!(I in [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18] {
        rho = rho + f[I];
        for (a, c) in [CX3[I], CY3[I], CZ3[I]].into_iter().enumerate() {
            match c {
                1 => j[a] = j[a] + f[I],
                -1 => j[a] = j[a] - f[I],
                _ => {}
            }
        }
    });
    let inv = 1.0 / rho;
    let u = j.map(|v| v * inv);
    let [ux, uy, uz] = u;
    let m = Moments {
        rho,
        u,
        usq: 1.5 * (ux * ux + uy * uy + uz * uz),
        uf: if FORCE {
            3.0 * (ux * k.force[0] + uy * k.force[1] + uz * k.force[2])
        } else {
            V::splat(0.0)
        },
    };
    let mut out = [V::splat(0.0); Q3];
    if BGK {
        let base = 1.0 - m.usq;
        out[0] = V::splat(k.wp).mul_add(W3[0] * rho * base - f[0], f[0]);
        if FORCE {
            out[0] = out[0] + k.sp * W3[0] * (-m.uf);
        }
    } else {
        let feq0 = W3[0] * rho * (1.0 - m.usq);
        out[0] = f[0] - k.wp * (f[0] - feq0);
        if FORCE {
            out[0] = out[0] + k.sp * W3[0] * (-m.uf);
        }
    }
    unroll!(I in [1, 3, 5, 7, 9, 11, 13, 15, 17] {
        pair::<I, FORCE, BGK>(k, f, &m, &mut out);
    });
    (out, rho, u)
}

/// The collision of the opposite populations I and I + 1 of a chunk (the
/// terms they share computed once).
#[inline(always)]
fn pair<const I: usize, const FORCE: bool, const BGK: bool>(
    k: &Coeffs,
    f: &[V; Q3],
    m: &Moments,
    out: &mut [V; Q3],
) {
    let j = OPP3[I];
    let (fi, fj) = (f[I], f[j]);
    let w = W3[I];
    let cu = c_dot::<I>(&m.u);
    let wr = w * m.rho;
    if BGK {
        let t = wr * (4.5 * cu).mul_add(cu, 1.0 - m.usq);
        let a = wr * 3.0 * cu;
        let omega = V::splat(k.wp);
        out[I] = omega.mul_add((t + a) - fi, fi);
        out[j] = omega.mul_add((t - a) - fj, fj);
        if FORCE {
            let cf = k.cf[I];
            let sym = w * (9.0 * cu * cf - m.uf);
            let asym = w * 3.0 * cf;
            out[I] = out[I] + k.sp * (sym + asym);
            out[j] = out[j] + k.sp * (sym - asym);
        }
    } else {
        let eqp = wr * (1.0 + 4.5 * cu * cu - m.usq);
        let eqm = wr * 3.0 * cu;
        let fp = 0.5 * (fi + fj);
        let fm = 0.5 * (fi - fj);
        let mut sym = -k.wp * (fp - eqp);
        let mut asym = -k.wm * (fm - eqm);
        if FORCE {
            let cf = k.cf[I];
            sym = sym + k.sp * w * (9.0 * cu * cf - m.uf);
            asym = asym + k.sm * w * 3.0 * cf;
        }
        out[I] = fi + sym + asym;
        out[j] = fj + sym - asym;
    }
}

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

/// Zou & He (1997) velocity inlet on the west side with u = (ux, 0, 0), in the
/// D3Q19 form of Hecht & Harting (J. Stat. Mech. 2010, P01018): the unknown
/// east-going populations (1, 7, 9, 11, 13) are their opposites plus rho ux / 3
/// or / 6, less the transverse corrections N_y, N_z (half the y and z momentum
/// of the populations with c_x = 0), which make uy = uz = 0. The twin of
/// `zou_he_inlet3` in kernels/fluid3.cu.
#[inline]
pub fn zou_he_inlet3(f: &mut [f64; Q3], ux: f64) {
    let zero = f[0] + f[3] + f[4] + f[5] + f[6] + f[15] + f[16] + f[17] + f[18];
    let known = zero + 2.0 * (f[2] + f[8] + f[10] + f[12] + f[14]);
    let rho = known / (1.0 - ux);
    let ru = rho * ux;
    let ny = 0.5 * (f[3] - f[4] + f[15] - f[16] + f[17] - f[18]);
    let nz = 0.5 * (f[5] - f[6] + f[15] - f[16] - f[17] + f[18]);
    f[1] = f[2] + ru / 3.0;
    f[7] = f[8] + ru / 6.0 - ny;
    f[9] = f[10] + ru / 6.0 + ny;
    f[11] = f[12] + ru / 6.0 - nz;
    f[13] = f[14] + ru / 6.0 + nz;
}

/// Zou & He pressure outlet on the east side with density rho and uy = uz = 0:
/// the unknown west-going populations (2, 8, 10, 12, 14) as at the inlet. The
/// twin of `zou_he_outlet3` in kernels/fluid3.cu.
#[inline]
pub fn zou_he_outlet3(f: &mut [f64; Q3], rho: f64) {
    let zero = f[0] + f[3] + f[4] + f[5] + f[6] + f[15] + f[16] + f[17] + f[18];
    let known = zero + 2.0 * (f[1] + f[7] + f[9] + f[11] + f[13]);
    let ux = -1.0 + known / rho;
    let ru = rho * ux;
    let ny = 0.5 * (f[3] - f[4] + f[15] - f[16] + f[17] - f[18]);
    let nz = 0.5 * (f[5] - f[6] + f[15] - f[16] - f[17] + f[18]);
    f[2] = f[1] - ru / 3.0;
    f[8] = f[7] - ru / 6.0 + ny;
    f[10] = f[9] - ru / 6.0 - ny;
    f[12] = f[11] - ru / 6.0 + nz;
    f[14] = f[13] - ru / 6.0 - nz;
}
