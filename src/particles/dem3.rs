//! Discrete element method for spheres on the 3D lattice (the 3D twin of
//! `dem`, same contact model and integration; the CPU reference).
//!
//! State: [`Spheres`] (centre, velocity, angular velocity vector, radius,
//! density, the held hydrodynamic force and torque, motion). Lattice units
//! (dx = dt_LBM = 1, fluid density 1); `m = density 4/3 pi r^3`,
//! `I = 2/5 m r^2`.
//!
//! Contact model (per contact, unit normal `n` from body i to body j,
//! overlap `delta = r_i + r_j - |x_j - x_i| > 0`), as in 2D:
//! * normal: linear spring `k delta` and, with a restitution `e`, the linear
//!   dashpot `-gamma v_n` (`dem::dashpot_gamma`: the damped half period gives
//!   `e` exactly; the force is not clipped at zero, so that `e` holds).
//! * tangential: Cundall & Strack (1979) spring `F_t = -k_t xi` on the
//!   accumulated tangential displacement, a vector in the tangent plane:
//!   each step it is first turned into the current tangent plane (its normal
//!   part removed and its length kept, the usual re-projection for a contact
//!   that rolls or rotates), then advanced by `v_t dt` with `v_t` the
//!   tangential relative velocity of the contact points (rotation included),
//!   and truncated to the Coulomb limit `|F_t| <= mu max(F_n, 0)` with
//!   `xi = -F_t / k_t` on sliding; reset when the bodies separate. The
//!   tangential force exerts `r x F` on both bodies.
//! * walls: the planes y = 0 and y = ny (moving in x at `wall_velocity`) and,
//!   when closed, z = 0 and z = nz at rest: the same model with the wall
//!   infinitely heavy (`m_eff = m`).
//! * `m_eff = m_i m_j / (m_i + m_j)`; a body that is not free in translation
//!   is infinitely heavy.
//!
//! Integration: velocity Verlet in its half-kick / drift / forces / half-kick
//! form with the velocity-dependent forces at the half-step velocity, and the
//! same for the rotation (a sphere's inertia is isotropic, so `I domega/dt = T`
//! needs no gyroscopic term); `substeps` sub-steps of `1 / substeps` per LBM
//! step. Pair list (Nishiura & Sakaguchi 2011): bins no smaller than
//! `2 r_max + skin` find every pair `i < j` whose gap is below `skin`
//! (minimum image along periodic axes), sorted, with their tangential
//! histories carried over rebuilds; the list is rebuilt when some sphere
//! has moved more than `skin / 2` since the build.

use super::dem::dashpot_gamma;
use std::f64::consts::PI;

/// How a sphere moves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Motion3 {
    /// Under contact, hydrodynamic and body forces.
    Free,
    /// Never moves (v and omega set to 0).
    Fixed,
    /// Moves with the given velocity and angular velocity, whatever the forces.
    Prescribed { v: [f64; 3], omega: [f64; 3] },
    /// Centre held, free to rotate.
    Rotating,
}

/// Sphere state, structure of arrays.
#[derive(Debug, Clone, Default)]
pub struct Spheres {
    pub x: Vec<[f64; 3]>,
    pub v: Vec<[f64; 3]>,
    pub omega: Vec<[f64; 3]>,
    pub radius: Vec<f64>,
    /// Sphere density / fluid density.
    pub density: Vec<f64>,
    /// Hydrodynamic force and torque (held over the DEM sub-steps).
    pub force: Vec<[f64; 3]>,
    pub torque: Vec<[f64; 3]>,
    pub motion: Vec<Motion3>,
}

impl Spheres {
    pub fn len(&self) -> usize {
        self.x.len()
    }

    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }

    /// Appends a sphere with zero hydrodynamic force and torque.
    pub fn push(&mut self, x: [f64; 3], v: [f64; 3], radius: f64, density: f64, motion: Motion3) {
        self.x.push(x);
        self.v.push(v);
        self.omega.push([0.0; 3]);
        self.radius.push(radius);
        self.density.push(density);
        self.force.push([0.0; 3]);
        self.torque.push([0.0; 3]);
        self.motion.push(motion);
    }

    /// `density 4/3 pi r^3`.
    pub fn mass(&self, p: usize) -> f64 {
        self.density[p] * 4.0 / 3.0 * PI * self.radius[p].powi(3)
    }

    /// `2/5 m r^2`.
    pub fn inertia(&self, p: usize) -> f64 {
        0.4 * self.mass(p) * self.radius[p] * self.radius[p]
    }

    /// The states the PSC reads (`cpu::psc3`).
    pub fn states(&self) -> Vec<crate::params::SphereState> {
        let mut out = Vec::with_capacity(self.len());
        self.states_into(&mut out);
        out
    }

    /// [`Spheres::states`] into `out` (reusing its allocation).
    pub fn states_into(&self, out: &mut Vec<crate::params::SphereState>) {
        out.clear();
        out.extend((0..self.len()).map(|p| crate::params::SphereState {
            x: self.x[p][0],
            y: self.x[p][1],
            z: self.x[p][2],
            vx: self.v[p][0],
            vy: self.v[p][1],
            vz: self.v[p][2],
            omega_x: self.omega[p][0],
            omega_y: self.omega[p][1],
            omega_z: self.omega[p][2],
            radius: self.radius[p],
        }));
    }

    fn free(&self, p: usize) -> bool {
        self.motion[p] == Motion3::Free
    }
}

/// Contact and integration parameters (lattice units); as `dem::DemParams`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dem3Params {
    pub stiffness: f64,
    pub restitution: Option<f64>,
    pub tangential_stiffness: f64,
    pub friction: f64,
    /// x velocities of the walls y = 0 and y = ny.
    pub wall_velocity: [f64; 2],
    pub gravity: [f64; 3],
    /// Weight less the displaced fluid's: `(density - 1) V g`.
    pub buoyancy: bool,
    pub skin: f64,
    pub substeps: u32,
    /// Contacts with the closed walls (y, and z when closed); false: the walls
    /// do not touch the spheres (`particles.wall_contacts = false`).
    pub walls: bool,
}

/// The box `[0, n_x] x [0, n_y] x [0, n_z]`: each axis periodic or closed by
/// contact walls (x is never walled: open or periodic).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Domain3 {
    pub n: [f64; 3],
    pub periodic: [bool; 3],
}

impl Domain3 {
    /// `b - a`, to the nearest image along periodic axes.
    pub fn separation(&self, a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
        std::array::from_fn(|k| {
            let d = b[k] - a[k];
            if self.periodic[k] {
                d - self.n[k] * (d / self.n[k]).round()
            } else {
                d
            }
        })
    }

    fn wrap(&self, x: [f64; 3]) -> [f64; 3] {
        std::array::from_fn(|k| {
            if self.periodic[k] {
                let w = x[k].rem_euclid(self.n[k]);
                if w >= self.n[k] {
                    0.0
                } else {
                    w
                }
            } else {
                x[k]
            }
        })
    }
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn axpy(y: &mut [f64; 3], a: f64, x: [f64; 3]) {
    for k in 0..3 {
        y[k] += a * x[k];
    }
}

/// All overlapping pairs `(i, j)`, `i < j`, by the O(N^2) search: for tests.
pub fn brute_force_contacts3(s: &Spheres, d: &Domain3) -> Vec<(u32, u32)> {
    let mut out = Vec::new();
    for i in 0..s.len() {
        for j in i + 1..s.len() {
            let r = d.separation(s.x[i], s.x[j]);
            let rs = s.radius[i] + s.radius[j];
            if dot(r, r) < rs * rs {
                out.push((i as u32, j as u32));
            }
        }
    }
    out
}

/// Bins per axis of the pair list's cell-linked list: at least one bin of at
/// least `2 r_max + skin` (periodic axes with fewer than three bins are
/// searched whole).
pub fn pair_list_bins3(s: &Spheres, d: &Domain3, skin: f64) -> [usize; 3] {
    let rmax = s.radius.iter().copied().fold(0.0, f64::max);
    let reach = 2.0 * rmax + skin;
    std::array::from_fn(|k| ((d.n[k] / reach).floor() as usize).max(1))
}

/// The pair list with its tangential histories (module doc).
#[derive(Debug, Clone, Default)]
pub struct PairList3 {
    pairs: Vec<(u32, u32)>,
    history: Vec<[f64; 3]>,
    x_build: Vec<[f64; 3]>,
    rebuilds: u64,
}

impl PairList3 {
    pub fn pairs(&self) -> &[(u32, u32)] {
        &self.pairs
    }

    pub fn rebuilds(&self) -> u64 {
        self.rebuilds
    }

    /// Rebuilds when the count changed or a sphere moved more than skin / 2.
    fn update(&mut self, s: &Spheres, d: &Domain3, skin: f64) {
        let h = 0.5 * skin;
        let current = self.x_build.len() == s.len()
            && self.rebuilds > 0
            && s.x.iter().zip(&self.x_build).all(|(&x, &b)| {
                let m = d.separation(b, x);
                dot(m, m) <= h * h
            });
        if !current {
            self.rebuild(s, d, skin);
        }
    }

    fn rebuild(&mut self, s: &Spheres, d: &Domain3, skin: f64) {
        let nb = pair_list_bins3(s, d, skin);
        let bin_of = |x: [f64; 3]| -> [usize; 3] {
            std::array::from_fn(|k| {
                let b = (x[k] / d.n[k] * nb[k] as f64).floor();
                (b.max(0.0) as usize).min(nb[k] - 1)
            })
        };
        let idx = |b: [usize; 3]| (b[2] * nb[1] + b[1]) * nb[0] + b[0];
        let total = nb[0] * nb[1] * nb[2];
        let mut members: Vec<Vec<u32>> = vec![Vec::new(); total];
        for (p, &x) in s.x.iter().enumerate() {
            members[idx(bin_of(d.wrap(x)))].push(p as u32);
        }
        let mut pairs = Vec::new();
        for (i, &xi) in s.x.iter().enumerate() {
            let b = bin_of(d.wrap(xi));
            let around = |k: usize| -> Vec<usize> {
                let n = nb[k] as i64;
                if n < 3 {
                    return (0..nb[k]).collect();
                }
                (-1..=1)
                    .filter_map(|o| {
                        let v = b[k] as i64 + o;
                        if d.periodic[k] {
                            Some(v.rem_euclid(n) as usize)
                        } else {
                            (0..n).contains(&v).then_some(v as usize)
                        }
                    })
                    .collect()
            };
            for &bz in &around(2) {
                for &by in &around(1) {
                    for &bx in &around(0) {
                        for &j in &members[idx([bx, by, bz])] {
                            let j = j as usize;
                            if j <= i {
                                continue;
                            }
                            let r = d.separation(xi, s.x[j]);
                            let lim = s.radius[i] + s.radius[j] + skin;
                            if dot(r, r) < lim * lim {
                                pairs.push((i as u32, j as u32));
                            }
                        }
                    }
                }
            }
        }
        pairs.sort_unstable();
        pairs.dedup();
        let history = pairs
            .iter()
            .map(|pr| {
                self.pairs
                    .binary_search(pr)
                    .map_or([0.0; 3], |k| self.history[k])
            })
            .collect();
        self.pairs = pairs;
        self.history = history;
        self.x_build = s.x.clone();
        self.rebuilds += 1;
    }
}

/// The DEM of the spheres: parameters, pair list, wall histories.
#[derive(Debug, Clone)]
pub struct Dem3 {
    pub params: Dem3Params,
    pub pairs: PairList3,
    /// Tangential displacement per sphere at the walls [y = 0, y = ny, z = 0, z = nz].
    wall_history: Vec<[[f64; 3]; 4]>,
    contact_force: Vec<[f64; 3]>,
    contact_torque: Vec<[f64; 3]>,
    /// Sphere-sphere contacts on (four-way) or off (two-way: walls only).
    contacts: bool,
    /// A restart's history ([`Dem3::history`]), applied after the next build.
    pending_history: Option<Vec<f64>>,
}

/// The tangential spring of one contact: re-projects `xi` onto the plane
/// normal to `n` (length kept), advances it by `vt dt` and returns the
/// force, truncated to `mu max(f_n, 0)` (xi = -F_t / k_t on sliding).
fn tangential(
    kt: f64,
    mu: f64,
    f_n: f64,
    xi: &mut [f64; 3],
    n: [f64; 3],
    vt: [f64; 3],
    dt: f64,
) -> [f64; 3] {
    if kt == 0.0 {
        return [0.0; 3];
    }
    let len = dot(*xi, *xi).sqrt();
    let mut p = *xi;
    let pn = dot(p, n);
    axpy(&mut p, -pn, n);
    let plen = dot(p, p).sqrt();
    *xi = if plen > 0.0 {
        p.map(|v| v * len / plen)
    } else {
        [0.0; 3]
    };
    axpy(xi, dt, vt);
    let mut ft = xi.map(|v| -kt * v);
    let lim = mu * f_n.max(0.0);
    let fl = dot(ft, ft).sqrt();
    if fl > lim {
        ft = if fl > 0.0 {
            ft.map(|v| v * lim / fl)
        } else {
            [0.0; 3]
        };
        *xi = ft.map(|v| -v / kt);
    }
    ft
}

/// The force on body j of one contact (normal `n` from i to j, overlap
/// `delta`, `vrel` the velocity of j's contact point relative to i's): the
/// spring and dashpot along n, the tangential spring with its history `xi`.
/// An infinitely heavy pair (`m_eff` infinite: both held) has no dashpot.
/// Returns the whole force and its tangential part (which exerts the torques).
fn contact_force(
    prm: &Dem3Params,
    delta: f64,
    vrel: [f64; 3],
    n: [f64; 3],
    m_eff: f64,
    xi: &mut [f64; 3],
    dt: f64,
) -> ([f64; 3], [f64; 3]) {
    let vn = dot(vrel, n);
    let gamma = match prm.restitution {
        Some(e) if m_eff.is_finite() => dashpot_gamma(e, m_eff, prm.stiffness),
        _ => 0.0,
    };
    // repulsion k delta, the dashpot against the approach
    let f_n = prm.stiffness * delta - gamma * vn;
    let mut vt = vrel;
    axpy(&mut vt, -vn, n);
    let ft = tangential(prm.tangential_stiffness, prm.friction, f_n, xi, n, vt, dt);
    let mut f = n.map(|v| v * f_n);
    axpy(&mut f, 1.0, ft);
    (f, ft)
}

impl Dem3 {
    pub fn new(params: Dem3Params) -> Self {
        Self {
            params,
            pairs: PairList3::default(),
            wall_history: Vec::new(),
            contact_force: Vec::new(),
            contact_torque: Vec::new(),
            contacts: true,
            pending_history: None,
        }
    }

    /// Tangential spring state, flat, for checkpoints (the 3D form of
    /// `Dem::history`): `npairs, (i, j, xi_x, xi_y, xi_z)*` for the list pairs
    /// with a non-zero history, then `n, (12 values: the walls y = 0, y = ny,
    /// z = 0, z = nz)*` per sphere.
    pub fn history(&self) -> Vec<f64> {
        let mut out = vec![0.0];
        for (&(i, j), xi) in self.pairs.pairs.iter().zip(&self.pairs.history) {
            if *xi != [0.0; 3] {
                out.extend([f64::from(i), f64::from(j), xi[0], xi[1], xi[2]]);
            }
        }
        out[0] = ((out.len() - 1) / 5) as f64;
        out.push(self.wall_history.len() as f64);
        for w in &self.wall_history {
            out.extend(w.iter().flatten());
        }
        out
    }

    /// Restores [`Dem3::history`]: applied right after the pair list of the
    /// next step is built, so that a restarted run continues exactly.
    pub fn set_history(&mut self, h: &[f64]) {
        self.pending_history = Some(h.to_vec());
    }

    fn apply_pending_history(&mut self, n: usize) {
        let Some(h) = self.pending_history.take() else {
            return;
        };
        let np = h[0] as usize;
        for q in h[1..1 + 5 * np].chunks(5) {
            let pair = (q[0] as u32, q[1] as u32);
            if let Ok(k) = self.pairs.pairs.binary_search(&pair) {
                self.pairs.history[k] = [q[2], q[3], q[4]];
            }
        }
        let base = 1 + 5 * np;
        let nw = (h[base] as usize).min(n);
        self.wall_history.resize(n, [[0.0; 3]; 4]);
        for (p, w) in self.wall_history.iter_mut().enumerate().take(nw) {
            let v = &h[base + 1 + 12 * p..base + 13 + 12 * p];
            *w = std::array::from_fn(|k| [v[3 * k], v[3 * k + 1], v[3 * k + 2]]);
        }
    }

    /// [`Dem3::step`] with sphere-sphere contacts on or off (two-way coupling
    /// keeps only the wall contacts, so that spheres stay in the box).
    pub fn step_with(&mut self, s: &mut Spheres, d: &Domain3, contacts: bool) {
        self.contacts = contacts;
        self.step(s, d);
    }

    /// Contact force and torque on each sphere from the last evaluation.
    pub fn contact_force(&self) -> (&[[f64; 3]], &[[f64; 3]]) {
        (&self.contact_force, &self.contact_torque)
    }

    /// Contact forces at the current state (velocities `s.v`, `s.omega`),
    /// advancing the tangential histories by `dt` (0: not advanced).
    fn forces(&mut self, s: &Spheres, d: &Domain3, dt: f64) {
        let n = s.len();
        let prm = self.params;
        // zeroed in place: this runs every sub-step
        self.contact_force.clear();
        self.contact_force.resize(n, [0.0; 3]);
        self.contact_torque.clear();
        self.contact_torque.resize(n, [0.0; 3]);
        let m_of = |p: usize| if s.free(p) { s.mass(p) } else { f64::INFINITY };
        for (k, &(i, j)) in self.pairs.pairs.iter().enumerate() {
            if !self.contacts {
                break;
            }
            let (i, j) = (i as usize, j as usize);
            let r = d.separation(s.x[i], s.x[j]);
            let dist = dot(r, r).sqrt();
            let delta = s.radius[i] + s.radius[j] - dist;
            if delta <= 0.0 || dist == 0.0 {
                self.pairs.history[k] = [0.0; 3];
                continue;
            }
            let nv = r.map(|v| v / dist);
            let (mi, mj) = (m_of(i), m_of(j));
            let m_eff = if mi.is_infinite() {
                mj
            } else if mj.is_infinite() {
                mi
            } else {
                mi * mj / (mi + mj)
            };
            // velocity of j's contact point relative to i's
            let mut vrel = s.v[j];
            axpy(&mut vrel, -1.0, s.v[i]);
            let ci = cross(s.omega[i], nv.map(|v| v * s.radius[i]));
            let cj = cross(s.omega[j], nv.map(|v| -v * s.radius[j]));
            axpy(&mut vrel, 1.0, cj);
            axpy(&mut vrel, -1.0, ci);
            let (fj, ft) =
                contact_force(&prm, delta, vrel, nv, m_eff, &mut self.pairs.history[k], dt);
            axpy(&mut self.contact_force[j], 1.0, fj);
            axpy(&mut self.contact_force[i], -1.0, fj);
            axpy(
                &mut self.contact_torque[i],
                1.0,
                cross(nv.map(|v| v * s.radius[i]), ft.map(|v| -v)),
            );
            axpy(
                &mut self.contact_torque[j],
                1.0,
                cross(nv.map(|v| -v * s.radius[j]), ft),
            );
        }
        // walls: [y = 0, y = ny, z = 0, z = nz], the sphere as body i, the wall as j
        self.wall_history.resize(n, [[0.0; 3]; 4]);
        for p in 0..n {
            for (w, (axis, at, normal)) in [
                (1usize, 0.0, -1.0),
                (1, d.n[1], 1.0),
                (2, 0.0, -1.0),
                (2, d.n[2], 1.0),
            ]
            .into_iter()
            .enumerate()
            {
                if d.periodic[axis] || !prm.walls {
                    continue;
                }
                let gap = normal * (at - s.x[p][axis]);
                let delta = s.radius[p] - gap;
                if delta <= 0.0 {
                    self.wall_history[p][w] = [0.0; 3];
                    continue;
                }
                let mut nv = [0.0; 3];
                nv[axis] = normal;
                let mut vwall = [0.0; 3];
                if axis == 1 {
                    vwall[0] = prm.wall_velocity[w];
                }
                let mut vrel = vwall;
                axpy(&mut vrel, -1.0, s.v[p]);
                axpy(
                    &mut vrel,
                    -1.0,
                    cross(s.omega[p], nv.map(|v| v * s.radius[p])),
                );
                let m_eff = if s.free(p) { s.mass(p) } else { f64::INFINITY };
                // on the wall; on the sphere the opposite
                let (fw, ft) = contact_force(
                    &prm,
                    delta,
                    vrel,
                    nv,
                    m_eff,
                    &mut self.wall_history[p][w],
                    dt,
                );
                axpy(&mut self.contact_force[p], -1.0, fw);
                axpy(
                    &mut self.contact_torque[p],
                    1.0,
                    cross(nv.map(|v| v * s.radius[p]), ft.map(|v| -v)),
                );
            }
        }
    }

    /// Acceleration and angular acceleration of sphere p: contact, held
    /// hydrodynamic and body forces.
    fn accel(&self, s: &Spheres, p: usize) -> ([f64; 3], [f64; 3]) {
        let (m, i) = (s.mass(p), s.inertia(p));
        let body = if self.params.buoyancy {
            (s.density[p] - 1.0) / s.density[p]
        } else {
            1.0
        };
        let a = std::array::from_fn(|k| {
            (self.contact_force[p][k] + s.force[p][k]) / m + body * self.params.gravity[k]
        });
        let al = std::array::from_fn(|k| (self.contact_torque[p][k] + s.torque[p][k]) / i);
        (a, al)
    }

    /// Half a velocity-Verlet kick of every sphere (`h` = dt / 2): the
    /// velocity of free spheres, the spin of free and axle-held ones.
    fn half_kick(&self, s: &mut Spheres, h: f64) {
        for p in 0..s.len() {
            let (a, al) = self.accel(s, p);
            if s.free(p) {
                axpy(&mut s.v[p], h, a);
            }
            if matches!(s.motion[p], Motion3::Free | Motion3::Rotating) {
                axpy(&mut s.omega[p], h, al);
            }
        }
    }

    /// One LBM step of DEM: `substeps` velocity-Verlet sub-steps.
    pub fn step(&mut self, s: &mut Spheres, d: &Domain3) {
        let sub = self.params.substeps.max(1);
        let dt = 1.0 / sub as f64;
        for p in 0..s.len() {
            match s.motion[p] {
                Motion3::Fixed => {
                    s.v[p] = [0.0; 3];
                    s.omega[p] = [0.0; 3];
                }
                Motion3::Prescribed { v, omega } => {
                    s.v[p] = v;
                    s.omega[p] = omega;
                }
                Motion3::Rotating => s.v[p] = [0.0; 3],
                Motion3::Free => {}
            }
        }
        self.pairs.update(s, d, self.params.skin);
        self.apply_pending_history(s.len());
        self.forces(s, d, 0.0);
        for _ in 0..sub {
            // half kick, drift, forces, half kick
            self.half_kick(s, 0.5 * dt);
            for p in 0..s.len() {
                let v = s.v[p];
                axpy(&mut s.x[p], dt, v);
                s.x[p] = d.wrap(s.x[p]);
            }
            self.pairs.update(s, d, self.params.skin);
            self.forces(s, d, dt);
            self.half_kick(s, 0.5 * dt);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two held spheres that overlap (a fixed one and one on an axle) with a
    /// dashpot: the pair is infinitely heavy, so there is no dashpot (no
    /// infinite damping times zero velocity), the forces are finite, and
    /// neither centre moves.
    #[test]
    fn held_spheres_in_contact_stay_finite() {
        let d = Domain3 {
            n: [20.0; 3],
            periodic: [true; 3],
        };
        let mut s = Spheres::default();
        s.push([9.0, 10.0, 10.0], [0.0; 3], 1.5, 2.0, Motion3::Fixed);
        s.push([11.5, 10.0, 10.0], [0.0; 3], 1.5, 2.0, Motion3::Rotating);
        let mut dem = Dem3::new(Dem3Params {
            stiffness: 1.0,
            restitution: Some(0.5),
            tangential_stiffness: 0.5,
            friction: 0.3,
            wall_velocity: [0.0; 2],
            gravity: [0.0; 3],
            buoyancy: false,
            skin: 0.5,
            substeps: 4,
            walls: true,
        });
        dem.step(&mut s, &d);
        let (f, t) = dem.contact_force();
        assert!(f.iter().chain(t).flatten().all(|v| v.is_finite()));
        assert_eq!(f[1][0], 0.5, "k delta along +x on the second");
        assert_eq!(s.x[0], [9.0, 10.0, 10.0]);
        assert_eq!(s.x[1], [11.5, 10.0, 10.0]);
    }
}
