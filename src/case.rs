//! Case files: TOML in physical (SI) units, laid out like the paper's Table 1
//! (`[physical]`), with the numerical choices (`[numerical]`), the particles
//! (`[particles]`, optional) and the output (`[output]`). Parsing refuses unknown
//! keys and wrong types (serde), and `Case::validate` refuses values outside their
//! range with a message that names the key, the value and what is allowed.
//! Unit conversion is not done here but in `units`.

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// An input error: which key, what value, what is allowed.
#[derive(Debug, thiserror::Error)]
pub enum CaseError {
    /// The reason is part of the message, not a `source`: printed once by `{:#}`.
    #[error("cannot read case file {path}: {error}")]
    Read {
        path: PathBuf,
        error: std::io::Error,
    },
    #[error("case file {path}: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("{key} = {value}: {allowed}")]
    Invalid {
        key: String,
        value: String,
        allowed: String,
    },
}

/// Builds a [`CaseError::Invalid`].
pub fn invalid(key: &str, value: impl std::fmt::Display, allowed: impl Into<String>) -> CaseError {
    let mut value = value.to_string();
    // a number of many digits (1e308 written out) reads in exponent form
    if value.len() > 20 {
        if let Ok(v) = value.parse::<f64>() {
            value = num(v);
        }
    }
    CaseError::Invalid {
        key: key.to_string(),
        value,
        allowed: allowed.into(),
    }
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Case {
    /// Free text shown by `check` and stored in the output.
    #[serde(default)]
    pub title: String,
    pub physical: Physical,
    pub numerical: Numerical,
    #[serde(default)]
    pub particles: Option<ParticlesSpec>,
    #[serde(default)]
    pub output: OutputSpec,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum VelocityKind {
    /// The velocity is the cross-section mean.
    Mean,
    /// The velocity is the centre-line maximum.
    Max,
}

/// Physical description in SI units (Table 1 of the paper).
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Physical {
    /// Channel width W (m), the y extent.
    pub width: f64,
    /// Channel length L (m), the x extent.
    pub length: f64,
    /// Characteristic velocity U (m/s): the inlet/Poiseuille velocity, mean or max.
    pub velocity: f64,
    /// Whether `velocity` is the mean or the maximum of the channel profile.
    pub velocity_kind: VelocityKind,
    /// Reynolds number U W / nu (with U as `velocity_kind` says). Give this or `viscosity`.
    #[serde(default)]
    pub reynolds: Option<f64>,
    /// Kinematic viscosity nu (m^2/s). Give this or `reynolds`.
    #[serde(default)]
    pub viscosity: Option<f64>,
    /// Fluid density (kg/m^3). Default 1.205, air at 20 C.
    #[serde(default = "default_density")]
    pub density: f64,
    /// x velocities (m/s) of the bottom (y = 0) and top (y = W) walls. Default at rest.
    #[serde(default)]
    pub wall_velocity: [f64; 2],
    /// Gravity (m/s^2), acting on particles: [gx, gy], or [gx, gy, gz] on the 3D
    /// lattice (`depth` given; gz is 0 when two are given). Default none.
    #[serde(default = "default_gravity")]
    pub gravity: Vec<f64>,
    /// Channel depth D (m), the z extent. Given, the case runs on the 3D lattice
    /// (D3Q19, nz = depth / dx cells); absent, on the 2D one (D2Q9).
    #[serde(default)]
    pub depth: Option<f64>,
}

fn default_density() -> f64 {
    1.205
}

fn default_gravity() -> Vec<f64> {
    vec![0.0, 0.0]
}

impl Physical {
    /// Gravity's x and y components (m/s^2).
    pub fn gravity2(&self) -> [f64; 2] {
        [self.gravity_k(0), self.gravity_k(1)]
    }

    /// Gravity's three components (m/s^2); gz is 0 when only [gx, gy] are given.
    pub fn gravity3(&self) -> [f64; 3] {
        [self.gravity_k(0), self.gravity_k(1), self.gravity_k(2)]
    }

    fn gravity_k(&self, k: usize) -> f64 {
        self.gravity.get(k).copied().unwrap_or(0.0)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Collision {
    Bgk,
    Trt,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum BoundaryX {
    Periodic,
    InletOutlet,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum BoundaryY {
    Walls,
    Periodic,
}

/// The z boundaries of the 3D lattice (`physical.depth` given).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum BoundaryZ {
    /// Periodic in z: the plane channel (the 2D flow, extruded).
    Periodic,
    /// Half-way bounce-back walls at rest at z = 0 and z = D: with walls in y,
    /// the rectangular duct.
    Walls,
}

/// What a wall (`boundary_y = "walls"`) does to the flow along it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum WallKind {
    /// Half-way bounce-back: no slip (moving with `physical.wall_velocity`).
    NoSlip,
    /// Half-way specular reflection: no flux through the wall, no shear stress
    /// on it (a symmetry plane, or the far side of an unbounded flow).
    FreeSlip,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum InletProfile {
    Parabolic,
    Uniform,
}

/// What drives the flow.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Drive {
    /// The velocity inlet (needs boundary_x = "inlet-outlet").
    Inlet,
    /// A uniform body force: `numerical.body_force` if given, else one in x set so
    /// that the walled channel's Poiseuille profile
    /// has the case's velocity (F = 8 rho nu u_max / W^2).
    BodyForce,
    /// Nothing (decaying flows, moving walls).
    None,
}

/// Initial fluid state.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Initial {
    /// At rest, density 1.
    Rest,
    /// The analytic Poiseuille profile of the case's velocity.
    Poiseuille,
    /// A Taylor-Green vortex (periodic box) of amplitude `velocity`.
    TaylorGreen,
    /// Linear shear between the moving walls.
    Shear,
    /// rho and u read back from an earlier run's fields_*.h5.
    From(PathBuf),
}

/// Numerical choices.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Numerical {
    /// Lattice cells across the channel width (ny). dx = width / cells_across.
    pub cells_across: usize,
    /// Collision operator: "bgk" (the paper's) or "trt". Default "bgk".
    #[serde(default = "default_collision")]
    pub collision: Collision,
    /// TRT magic parameter Lambda. Default 3/16: walls exactly half-way for Poiseuille flow.
    #[serde(default = "default_magic")]
    pub trt_magic: f64,
    /// The case velocity in lattice units (sets dt). Give this or `tau`.
    #[serde(default)]
    pub lattice_velocity: Option<f64>,
    /// Relaxation time (sets dt). Give this or `lattice_velocity`.
    #[serde(default)]
    pub tau: Option<f64>,
    /// Largest allowed Mach number of the maximum velocity, u_max sqrt(3). Default 0.3:
    /// the compressibility error of the second-order equilibrium grows as Ma^2.
    #[serde(default = "default_mach_limit")]
    pub mach_limit: f64,
    #[serde(default = "default_boundary_x")]
    pub boundary_x: BoundaryX,
    #[serde(default = "default_boundary_y")]
    pub boundary_y: BoundaryY,
    /// The z boundaries of the 3D lattice (with `physical.depth`): "periodic"
    /// (default, the plane channel) or "walls" (a duct with walls in y).
    #[serde(default = "default_boundary_z")]
    pub boundary_z: BoundaryZ,
    /// The walls y = 0 and y = W with boundary_y = "walls": "no-slip" or
    /// "free-slip" each. Default both "no-slip" (the channel).
    #[serde(default = "default_walls")]
    pub walls: [WallKind; 2],
    /// Inlet velocity profile. Default "parabolic" (the developed profile).
    /// "uniform" sets every inlet node to the case's velocity (its mean and
    /// maximum alike, whatever `physical.velocity_kind` says).
    #[serde(default = "default_profile")]
    pub inlet_profile: InletProfile,
    /// What drives the flow. Default: "inlet" with an inlet, else "body-force" with
    /// walls or with `body_force` given.
    #[serde(default)]
    pub drive: Option<Drive>,
    /// The body force on the fluid as an acceleration (m/s^2, [x, y], or
    /// [x, y, z] in 3D), any direction and any boundaries (periodic boxes,
    /// inclined channels), with drive = "body-force". Absent: the force in x
    /// that gives the walled channel's (or duct's) developed profile the case's
    /// velocity.
    #[serde(default)]
    pub body_force: Option<Vec<f64>>,
    /// Initial state. Default "poiseuille".
    #[serde(default = "default_initial")]
    pub initial: Initial,
    /// Steps to run. Give this or `time`.
    #[serde(default)]
    pub steps: Option<u64>,
    /// Physical time to run (s). Give this or `steps`.
    #[serde(default)]
    pub time: Option<f64>,
    /// GPU precision: "f32" (default, fast) or "f64" (verification). The CPU engine is f64.
    #[serde(default = "default_precision")]
    pub precision: String,
    /// Density window outside which a run is stopped as unstable. Default [0.5, 2].
    #[serde(default = "default_rho_range")]
    pub rho_range: [f64; 2],
    /// Steps between stability checks (fluid density; particles: finite, in the
    /// box, overlaps below half a radius). Default 100.
    #[serde(default = "default_check_every")]
    pub check_every: u64,
    /// Width (cells) of the absorbing layer in front of the outlet, with
    /// boundary_x = "inlet-outlet"; 0 (default): none. In the layer the fluid is
    /// relaxed towards the developed channel flow, so that sound leaving the
    /// channel is damped instead of reflected (docs/DESIGN.md, "Absorbing layer").
    #[serde(default)]
    pub absorbing_layer: usize,
    /// The layer's damping rate per step at the outlet; it rises from 0 as the
    /// square of the depth into the layer. Default 0.1.
    #[serde(default = "default_absorbing_strength")]
    pub absorbing_strength: f64,
}

fn default_collision() -> Collision {
    Collision::Bgk
}
fn default_magic() -> f64 {
    3.0 / 16.0
}
fn default_mach_limit() -> f64 {
    0.3
}
fn default_boundary_x() -> BoundaryX {
    BoundaryX::InletOutlet
}
fn default_boundary_y() -> BoundaryY {
    BoundaryY::Walls
}
fn default_boundary_z() -> BoundaryZ {
    BoundaryZ::Periodic
}
fn default_walls() -> [WallKind; 2] {
    [WallKind::NoSlip; 2]
}
fn default_profile() -> InletProfile {
    InletProfile::Parabolic
}
fn default_initial() -> Initial {
    Initial::Poiseuille
}
fn default_precision() -> String {
    "f32".into()
}
fn default_rho_range() -> [f64; 2] {
    [0.5, 2.0]
}
fn default_absorbing_strength() -> f64 {
    0.1
}
fn default_check_every() -> u64 {
    100
}

/// Coupling model between particles and fluid.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Coupling {
    /// Frozen flow, drag law on the particles, no feedback.
    OneWay,
    /// PSC both ways, no particle contacts.
    TwoWay,
    /// PSC and DEM contacts.
    FourWay,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum DragLaw {
    /// F = 1/2 C_D A rho |v| v with a constant C_D (the paper: 1.2).
    Constant,
    /// Stokes drag of a sphere, 3 pi mu d v (C_D = 24/Re).
    Stokes,
    /// Schiller-Naumann: C_D = 24/Re (1 + 0.15 Re^0.687).
    SchillerNaumann,
}

/// How drawn particles are placed (`particles.placement`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Placement {
    /// A jittered grid of sites (the paper's "with some randomness").
    #[default]
    Lattice,
    /// Random sequential addition.
    Random,
}

/// The initial spin of drawn particles (`particles.spin`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(untagged)]
pub enum Spin {
    /// "none" or "flow".
    Named(SpinFrom),
    /// rad/s, counter-clockwise.
    Rate(f64),
}

impl<'de> Deserialize<'de> for Spin {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        const ALLOWED: &str = "must be \"none\", \"flow\" or a rate in rad/s";
        impl serde::de::Visitor<'_> for V {
            type Value = Spin;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                write!(f, "\"none\", \"flow\" or a number")
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<Spin, E> {
                match v {
                    "none" => Ok(Spin::Named(SpinFrom::None)),
                    "flow" => Ok(Spin::Named(SpinFrom::Flow)),
                    _ => Err(E::custom(format!("particles.spin = {v:?}: {ALLOWED}"))),
                }
            }
            fn visit_f64<E: serde::de::Error>(self, v: f64) -> Result<Spin, E> {
                Ok(Spin::Rate(v))
            }
            fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<Spin, E> {
                Ok(Spin::Rate(v as f64))
            }
            fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<Spin, E> {
                Ok(Spin::Rate(v as f64))
            }
            fn visit_bool<E: serde::de::Error>(self, v: bool) -> Result<Spin, E> {
                Err(E::custom(format!("particles.spin = {v}: {ALLOWED}")))
            }
        }
        d.deserialize_any(V)
    }
}

impl Default for Spin {
    fn default() -> Self {
        Spin::Named(SpinFrom::None)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum SpinFrom {
    /// No spin.
    None,
    /// Half the local vorticity of the fluid.
    Flow,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum FractionMethod {
    Polygon,
    Exact,
    Supersample,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum PscWeight {
    /// B = eps (tau - 1/2) / ((1 - eps) + (tau - 1/2)) (Noble & Torczynski
    /// 1998, eq. 8; the paper's, stated in cases/paper/*.toml). The more
    /// accurate weighting at tau below 1 and at 20 or more cells per diameter
    /// (docs/VALIDATION.md section 5.9).
    Noble,
    /// B = eps. The more accurate weighting at the paper's numerics (BGK,
    /// tau 2.15, 5 cells per diameter) and at 5 cells per diameter from
    /// tau 0.8 up.
    Eps,
}

/// The PSC collision operator.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum PscOperator {
    /// f + (1 - B) Delta + sum_s B_s Omega_s (Noble & Torczynski 1998, eq. 9):
    /// conserves momentum, B = 1 bounces the non-equilibrium part back.
    NobleTorczynski,
    /// f + Delta + sum_s B_s Omega_s, as the paper prints it: the fluid collision
    /// runs in full on covered cells as well. A research option, to test whether
    /// the paper's numbers come from its printed operator. Without a body force
    /// it still conserves mass and momentum (Delta does in every cell), but a
    /// fully covered cell relaxes towards the fluid's own equilibrium before the
    /// solid term, so it is not the bounce-back of the non-equilibrium part that
    /// Noble & Torczynski's operator reduces to; with a body force the fluid of a
    /// covered cell gets the whole F and the particle B F as well, so momentum is
    /// not conserved.
    PaperPrinted,
}

/// One explicitly placed particle (validation cases).
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct PlacedParticle {
    /// Centre (m): [x, y], or [x, y, z] on the 3D lattice (a sphere).
    pub x: Vec<f64>,
    /// Velocity (m/s), as many components as `x`. Not given: a free particle
    /// starts at `particles.velocity_fraction` of the fluid's velocity at its
    /// centre (a fixed one at rest); `v = [0.0, 0.0]` starts it at rest.
    #[serde(default)]
    pub v: Vec<f64>,
    /// Angular velocity (rad/s): a number (about z, counter-clockwise), or on
    /// the 3D lattice [wx, wy, wz].
    #[serde(default)]
    pub omega: AngularVelocity,
    /// "free" (default), "fixed", "prescribed" (moves with v and omega) or
    /// "rotating" (centre held, free to spin from omega under the torques).
    #[serde(default = "default_motion")]
    pub motion: String,
    /// Diameter (m). Default `particles.diameter`.
    #[serde(default)]
    pub diameter: Option<f64>,
    /// Density (kg/m^3). Default `particles.density`.
    #[serde(default)]
    pub density: Option<f64>,
}

impl PlacedParticle {
    /// Velocity component `c` (0 where not given).
    pub fn v_at(&self, c: usize) -> f64 {
        self.v.get(c).copied().unwrap_or(0.0)
    }
}

/// An angular velocity (rad/s) as the case gives it.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(untagged)]
pub enum AngularVelocity {
    /// About z (the 2D lattice's only axis).
    About(f64),
    /// [wx, wy, wz] (the 3D lattice).
    Vector([f64; 3]),
}

impl Default for AngularVelocity {
    fn default() -> Self {
        Self::About(0.0)
    }
}

impl AngularVelocity {
    /// The vector; a number is about z.
    pub fn vector(&self) -> [f64; 3] {
        match *self {
            Self::About(w) => [0.0, 0.0, w],
            Self::Vector(v) => v,
        }
    }

    /// The z component (the 2D lattice's rate).
    pub fn z(&self) -> f64 {
        self.vector()[2]
    }
}

/// A size class of drawn particles (`[[particles.classes]]`).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SizeClass {
    /// Diameter (m).
    pub diameter: f64,
    /// Density (kg/m^3). Default `particles.density`.
    #[serde(default)]
    pub density: Option<f64>,
    /// Share of the drawn particles (by number); the shares sum to 1.
    pub fraction: f64,
}

/// A log-normal distribution of diameters (`particles.size_distribution`):
/// ln d is normal with mean ln `median` and standard deviation ln `gsd`.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SizeDistribution {
    /// Median diameter (m).
    pub median: f64,
    /// Geometric standard deviation (>= 1; 1 is one size).
    pub gsd: f64,
    /// Smallest diameter drawn (m).
    pub min: f64,
    /// Largest diameter drawn (m).
    pub max: f64,
}

fn default_motion() -> String {
    "free".into()
}

/// Particles, drawn from a seeded generator or placed one by one.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ParticlesSpec {
    pub coupling: Coupling,
    /// Particle diameter (m): of every particle that gives none of its own (the
    /// drawn ones without `classes` or `size_distribution`, the placed ones
    /// without `diameter`). The pair-list skin is in it.
    pub diameter: f64,
    /// Particle density (kg/m^3), likewise of every particle without its own.
    pub density: f64,
    /// Drawn particles of several sizes: each class's diameter, density
    /// (default `density`) and share of the drawn particles by number. With
    /// `volume_fraction`, the count is what fills that fraction in these shares.
    #[serde(default)]
    pub classes: Vec<SizeClass>,
    /// Drawn particles' diameters from a log-normal distribution (by number),
    /// truncated to [min, max]; with `volume_fraction`, drawn until they fill it.
    #[serde(default)]
    pub size_distribution: Option<SizeDistribution>,
    /// Number of particles drawn at random. Give this or `volume_fraction`, or `placed`.
    #[serde(default)]
    pub count: Option<usize>,
    /// Target area fraction (2D volume fraction) of the drawn particles.
    #[serde(default)]
    pub volume_fraction: Option<f64>,
    /// Explicit particles.
    #[serde(default)]
    pub placed: Vec<PlacedParticle>,
    /// Seed of the generator. Default 1.
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// Region [x0, x1] (m) where particles are drawn. Default the whole channel.
    #[serde(default)]
    pub region_x: Option<[f64; 2]>,
    /// Region [y0, y1] (m) where particles are drawn. Default the whole width.
    /// `volume_fraction` is of region_x times region_y.
    #[serde(default)]
    pub region_y: Option<[f64; 2]>,
    /// Smallest distance (m) between a drawn disk and a wall. Default half a
    /// lattice cell.
    #[serde(default)]
    pub wall_margin: Option<f64>,
    /// How the drawn particles are placed: "lattice" (default: a jittered grid
    /// of sites, `randomness`) or "random" (random sequential addition:
    /// uniform random, non-overlapping, up to an area fraction of about 0.5 of
    /// the region; 0.547 is its jamming limit). Spheres (3D) are always
    /// drawn by random sequential addition (jamming near 0.38).
    #[serde(default)]
    pub placement: Placement,
    /// Smallest distance (m) between the surfaces of two drawn disks. Default
    /// one lattice cell with "lattice" (its sites keep it), zero with "random".
    #[serde(default)]
    pub gap: Option<f64>,
    /// Randomness of the positions: 0 = a regular grid, 1 = uniform random in the
    /// grid cell (jittered lattice). Default 0.5.
    #[serde(default = "default_randomness")]
    pub randomness: f64,
    /// Initial velocity as a fraction of the local fluid velocity (the paper: 0.9).
    #[serde(default = "default_velocity_fraction")]
    pub velocity_fraction: f64,
    /// Initial velocity (m/s) of every drawn particle, instead of
    /// `velocity_fraction` of the local fluid's: [vx, vy], for spheres (with
    /// `physical.depth`) [vx, vy, vz].
    #[serde(default)]
    pub initial_velocity: Option<Vec<f64>>,
    /// Initial spin of the drawn particles: "none" (default), "flow" (half the
    /// local vorticity of the fluid, the torque-free rate of a small disk in a
    /// shear), or a number (rad/s, counter-clockwise).
    #[serde(default)]
    pub spin: Spin,
    /// Solid-fraction method. Default "polygon" (the paper's). Spheres (3D):
    /// "supersample", or else the tangent-plane cut (`particles::sphere`).
    #[serde(default = "default_method")]
    pub fraction_method: FractionMethod,
    /// Polygon sides (method "polygon"). Default 32.
    #[serde(default = "default_sides")]
    pub polygon_sides: u32,
    /// Sub-samples per cell side (method "supersample"). Default 8.
    #[serde(default = "default_subsamples")]
    pub subsamples: u32,
    /// PSC weighting. Default "eps": at the paper's numerics (BGK, tau 2.15,
    /// 5 cells per diameter) the drag of a disk is 19.8 % low with it and
    /// 22.2 % low with "noble" (a periodic array of cylinders against Sangani
    /// & Acrivos; a settling disk likewise), and it costs nothing. "noble" is
    /// the more accurate at tau below 1 and fine resolution (the validation
    /// cases state it; docs/VALIDATION.md section 5.9).
    #[serde(default = "default_weight")]
    pub psc_weight: PscWeight,
    /// PSC operator. Default "noble-torczynski"; "paper-printed" is a research
    /// option (PscOperator::PaperPrinted).
    #[serde(default = "default_operator")]
    pub psc_operator: PscOperator,
    /// DEM sub-steps per LBM step. Default 10.
    #[serde(default = "default_substeps")]
    pub substeps: u32,
    /// Normal spring constant k (N/m per unit depth, i.e. N/m^2; N/m for
    /// spheres on the 3D lattice). Give this or
    /// `stiffness_lattice`.
    #[serde(default)]
    pub stiffness: Option<f64>,
    /// Normal spring constant in lattice units (force per overlap). Default 0.1 when
    /// `stiffness` is absent.
    #[serde(default)]
    pub stiffness_lattice: Option<f64>,
    /// Restitution coefficient of the linear dashpot; absent: no dashpot (the paper).
    #[serde(default)]
    pub restitution: Option<f64>,
    /// Tangential to normal stiffness ratio; 0 (default) disables the tangential spring.
    #[serde(default)]
    pub tangential_ratio: f64,
    /// Coulomb friction coefficient. Default 0.3.
    #[serde(default = "default_friction")]
    pub friction: f64,
    /// Pair-list skin, in particle diameters. Default 0.5.
    #[serde(default = "default_skin")]
    pub skin: f64,
    /// Contacts with the channel walls. Default true.
    #[serde(default = "default_true")]
    pub wall_contacts: bool,
    /// Buoyancy with gravity. Default true.
    #[serde(default = "default_true")]
    pub buoyancy: bool,
    /// Drag law for one-way coupling. Default "constant".
    #[serde(default = "default_drag")]
    pub drag: DragLaw,
    /// C_D of the constant drag law. Default 1.2 (the paper).
    #[serde(default = "default_cd")]
    pub drag_coefficient: f64,
    /// Fluid steps run before the particles are inserted. Default 0.
    #[serde(default)]
    pub insert_after: u64,
    /// With an inlet and outlet: a particle leaving through the outlet re-enters
    /// at the inlet at the same height and velocity (x wraps for the particles
    /// only), so the loading stays constant over a run. Default true.
    #[serde(default = "default_true")]
    pub recycle: bool,
}

fn default_seed() -> u64 {
    1
}
fn default_randomness() -> f64 {
    0.5
}
fn default_velocity_fraction() -> f64 {
    0.9
}
fn default_method() -> FractionMethod {
    FractionMethod::Polygon
}
fn default_sides() -> u32 {
    32
}
fn default_subsamples() -> u32 {
    8
}
fn default_operator() -> PscOperator {
    PscOperator::NobleTorczynski
}
fn default_weight() -> PscWeight {
    PscWeight::Eps
}
fn default_substeps() -> u32 {
    10
}
fn default_friction() -> f64 {
    0.3
}
fn default_skin() -> f64 {
    0.5
}
fn default_true() -> bool {
    true
}
fn default_drag() -> DragLaw {
    DragLaw::Constant
}
fn default_cd() -> f64 {
    1.2
}

/// Output choices.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct OutputSpec {
    /// Output folder. Default "out/<case file stem>".
    #[serde(default)]
    pub dir: Option<PathBuf>,
    /// Steps between field outputs; 0: only the last step. Default 0.
    #[serde(default)]
    pub every: u64,
    /// x positions (m) of the u(y) profiles written to CSV.
    #[serde(default)]
    pub profiles_at: Vec<f64>,
    /// Steps between checkpoints; 0: only at the end or on Ctrl-C. Default 0.
    #[serde(default)]
    pub checkpoint_every: u64,
    /// Steps between rows of probes.csv: cross-section mean pressure next to the
    /// inlet and the outlet, their difference, and the centre-line velocity at
    /// each `profiles_at`; cheap enough to resolve acoustic oscillations and
    /// time-average them. 0 (default): no probes.
    #[serde(default)]
    pub probes_every: u64,
    /// Steps between rows of budget.csv (the x-momentum budget of fluid plus
    /// particles: what the inlet, the outlet, the walls, the absorbing layer and
    /// the body force put in, what the particles take) and across.csv (the
    /// particles across the channel: count, area fraction, u_x against the
    /// fluid's); of spheres in N over the duct's cross-section, with their
    /// volume fraction; src/probes.rs names the columns. Each row copies f to the host:
    /// every few hundred steps or more on the paper lattice. 0 (default): none.
    #[serde(default)]
    pub budget_every: u64,
    /// Steps between rows of forces.csv: the x force of each wall on the fluid,
    /// the fluid's force and torque on the particles, their kinetic energy
    /// (src/probes.rs names the columns). Each row copies f to the host. 0
    /// (default): none.
    #[serde(default)]
    pub forces_every: u64,
    /// With `forces_every`: also particles.csv, each particle's position,
    /// velocity, spin, force and torque at the same steps. Default false.
    #[serde(default)]
    pub particle_history: bool,
    /// With `forces_every`: profiles_mean.csv, u(y) averaged over x and over
    /// the forces rows after this step (of spheres u(y, z), the duct's
    /// cross-section). Default: none.
    #[serde(default)]
    pub average_after: Option<u64>,
    /// Datasets of each frame file, from "rho", "u", "u3" (u as f32 with a zero z,
    /// for viewers), "flags", "solid_fraction", "particles". Default (empty): all.
    /// The XDMF index lists what is there; restarts need none of them (checkpoints).
    #[serde(default)]
    pub fields: Vec<String>,
    /// gzip level of the frame fields, 0 (none) to 9. Default 0: fastest to write.
    /// Measured on the 1000 x 4000 channel (fluid only, 2 steps after the analytic
    /// start, 2-core CPU): 144 MB a frame raw; level 1: 69 MB and about 2.5 s more
    /// to write; level 4: 69 MB, about 3.9 s more.
    #[serde(default)]
    pub compression: u8,
    /// Frames hold every `stride`-th cell along each axis (from the first),
    /// `stride` times coarser; default 1: every cell. Full 3D frames are large
    /// (1000 x 1000 x 100 cells: 2.4 GB of f64 velocity).
    #[serde(default = "default_stride")]
    pub stride: usize,
    /// On the 3D lattice, frames hold only the x-y plane through this z (m; the
    /// nearest cell's centre); default: the whole depth.
    #[serde(default)]
    pub slice_z: Option<f64>,
}

fn default_stride() -> usize {
    1
}

impl Default for OutputSpec {
    /// An empty `[output]` section: every key at its serde default.
    fn default() -> Self {
        toml::from_str("").expect("every output key has a default")
    }
}

impl OutputSpec {
    /// The frame content this section asks for, on the lattice of `u`.
    pub fn frame_options(&self, u: &crate::units::Units) -> crate::output::FrameOptions {
        let mut o = crate::output::FrameOptions {
            compression: self.compression,
            stride: self.stride,
            slice_z: self
                .slice_z
                .map(|z| ((z / u.dx - 0.5).round().max(0.0) as usize).min(u.nz - 1)),
            ..Default::default()
        };
        if !self.fields.is_empty() {
            o.fields = self.fields.clone();
        }
        o
    }
}

impl Case {
    /// Reads, parses and validates a case file.
    pub fn load(path: &Path) -> Result<(Case, String), CaseError> {
        Self::load_with(path, &[], &[])
    }

    /// [`Case::load`] with `--unset KEY` and `--set KEY=VALUE` overrides applied
    /// (see [`with_overrides`]); the text returned is the effective case, the one
    /// the output stores (the file as written when there are none).
    pub fn load_with(
        path: &Path,
        sets: &[String],
        unsets: &[String],
    ) -> Result<(Case, String), CaseError> {
        let mut text = std::fs::read_to_string(path).map_err(|error| CaseError::Read {
            path: path.to_path_buf(),
            error,
        })?;
        let shown = if sets.is_empty() && unsets.is_empty() {
            path.to_path_buf()
        } else {
            PathBuf::from(format!("{} with --set/--unset", path.display()))
        };
        let named = |e: CaseError| match e {
            CaseError::Parse { message, .. } => CaseError::Parse {
                path: shown.clone(),
                message,
            },
            other => other,
        };
        if !sets.is_empty() || !unsets.is_empty() {
            text = with_overrides(&text, sets, unsets).map_err(named)?;
        }
        let case = Self::parse(&text).map_err(named)?;
        Ok((case, text))
    }

    /// Parses and validates case text.
    pub fn parse(text: &str) -> Result<Case, CaseError> {
        let case: Case = toml::from_str(text).map_err(|e| CaseError::Parse {
            path: PathBuf::from("<text>"),
            message: e.to_string(),
        })?;
        case.validate()?;
        Ok(case)
    }

    /// The absorbing layer: an outlet, a width of at most half the channel and
    /// a flow whose developed state the layer knows (module model,
    /// `developed_gradient`): the inlet's profile must be the one the walls
    /// develop, so that the layer's reference is the flow that arrives.
    /// Whether the case runs on the 3D lattice (`physical.depth` given).
    pub fn is_3d(&self) -> bool {
        self.physical.depth.is_some()
    }

    /// The 3D lattice's keys, and what it does not run yet (docs/DESIGN.md, "3D").
    fn validate_3d(&self) -> Result<(), CaseError> {
        let nm = &self.numerical;
        let Some(depth) = self.physical.depth else {
            if nm.boundary_z != BoundaryZ::Periodic {
                return Err(invalid(
                    "numerical.boundary_z",
                    "\"walls\"",
                    "needs physical.depth (m): z boundaries belong to the 3D lattice",
                ));
            }
            return Ok(());
        };
        positive("physical.depth", depth)?;
        let not_yet = |key: &str, value: String, what: &str| {
            Err(invalid(
                key,
                value,
                format!("the 3D lattice (physical.depth given) has no {what} yet: remove physical.depth to run it in 2D"),
            ))
        };
        if let Some(sp) = &self.particles {
            self.validate_spheres(sp)?;
        } else if self.output.forces_every > 0 {
            return not_yet(
                "output.forces_every",
                self.output.forces_every.to_string(),
                "force log without spheres (the walls' forces)",
            );
        }
        if nm.walls.contains(&WallKind::FreeSlip) {
            return not_yet(
                "numerical.walls",
                format!("{:?}", nm.walls),
                "free-slip walls",
            );
        }
        if nm.absorbing_layer > 0 {
            return not_yet(
                "numerical.absorbing_layer",
                nm.absorbing_layer.to_string(),
                "absorbing layer",
            );
        }
        Ok(())
    }

    /// What spheres on the 3D lattice do not run yet, each refused by its key
    /// (docs/DESIGN.md, "3D").
    fn validate_spheres(&self, sp: &ParticlesSpec) -> Result<(), CaseError> {
        let not_yet = |key: &str, value: String, what: &str| {
            Err(invalid(
                key,
                value,
                format!("not yet for spheres (particles with physical.depth): {what}"),
            ))
        };
        // An inlet and outlet carry spheres that stay where they are (an
        // obstacle, the drag of a fixed sphere) or moving ones that the outlet
        // hands back to the inlet (particles.recycle).
        let held = sp.count.is_none()
            && sp.volume_fraction.is_none()
            && !sp.placed.is_empty()
            && sp.placed.iter().all(|p| p.motion == "fixed");
        if self.numerical.boundary_x != BoundaryX::Periodic && !held && !sp.recycle {
            return not_yet(
                "particles.recycle",
                "false".into(),
                "moving spheres with an inlet and outlet that are not recycled; keep particles.recycle = true, hold every sphere (placed, motion = \"fixed\") or use numerical.boundary_x = \"periodic\"",
            );
        }
        Ok(())
    }

    fn validate_absorbing_layer(&self, drive: Drive) -> Result<(), CaseError> {
        let nm = &self.numerical;
        let key = "numerical.absorbing_layer";
        if nm.boundary_x != BoundaryX::InletOutlet || drive != Drive::Inlet {
            return Err(invalid(
                key,
                nm.absorbing_layer,
                "needs numerical.boundary_x = \"inlet-outlet\" (the layer stands in front of the outlet)",
            ));
        }
        let nx = (self.physical.length / self.physical.width * nm.cells_across as f64).round();
        if nm.absorbing_layer as f64 > 0.5 * nx {
            return Err(invalid(
                key,
                nm.absorbing_layer,
                format!("must be at most half the channel's {nx} cells"),
            ));
        }
        if !(nm.absorbing_strength > 0.0 && nm.absorbing_strength <= 1.0) {
            return Err(invalid(
                "numerical.absorbing_strength",
                nm.absorbing_strength,
                "must lie in (0, 1] (a damping rate per step)",
            ));
        }
        if self.output.budget_every > 0 && nm.absorbing_strength >= 1.0 {
            return Err(invalid(
                "numerical.absorbing_strength",
                nm.absorbing_strength,
                "must be below 1 with output.budget_every: the budget recovers the layer's source from the flow it leaves, and a strength of 1 leaves no trace of it in the outlet column",
            ));
        }
        let no_slip = nm.boundary_y == BoundaryY::Walls && nm.walls == [WallKind::NoSlip; 2];
        let plug = nm.boundary_y == BoundaryY::Periodic || nm.walls == [WallKind::FreeSlip; 2];
        let developed = match nm.inlet_profile {
            InletProfile::Parabolic => no_slip,
            InletProfile::Uniform => plug,
        };
        if !developed {
            return Err(invalid(
                key,
                nm.absorbing_layer,
                "relaxes the flow towards the inlet's profile, which must be the developed one: \"parabolic\" between no-slip walls, \"uniform\" between free-slip walls or across a periodic y",
            ));
        }
        Ok(())
    }

    /// Range checks that serde cannot express. Unit-dependent checks (tau, Mach)
    /// are in `units::Units::new`.
    pub fn validate(&self) -> Result<(), CaseError> {
        let ph = &self.physical;
        positive("physical.width", ph.width)?;
        positive("physical.length", ph.length)?;
        finite("physical.velocity", ph.velocity)?;
        if ph.velocity < 0.0 {
            return Err(invalid(
                "physical.velocity",
                ph.velocity,
                "must be >= 0 (m/s); the flow runs in +x",
            ));
        }
        at_most("physical.density", ph.density, MAX_DENSITY, "kg/m^3")?;
        for (k, &w) in ph.wall_velocity.iter().enumerate() {
            finite(&format!("physical.wall_velocity[{k}]"), w)?;
        }
        let dims_allowed = if ph.depth.is_some() {
            "must be [gx, gy] or [gx, gy, gz] (m/s^2) on the 3D lattice (physical.depth given)"
        } else {
            "must be [gx, gy] (m/s^2) on the 2D lattice (a third component needs physical.depth)"
        };
        let n_max = if ph.depth.is_some() { 3 } else { 2 };
        if ph.gravity.len() < 2 || ph.gravity.len() > n_max {
            return Err(invalid(
                "physical.gravity",
                format!("{:?}", ph.gravity),
                dims_allowed,
            ));
        }
        for (k, &g) in ph.gravity.iter().enumerate() {
            finite(&format!("physical.gravity[{k}]"), g)?;
        }
        match (ph.reynolds, ph.viscosity) {
            (Some(re), None) => positive("physical.reynolds", re)?,
            (None, Some(nu)) => positive("physical.viscosity", nu)?,
            (Some(_), Some(_)) => {
                return Err(invalid(
                    "physical.reynolds",
                    "given together with physical.viscosity",
                    "give exactly one of reynolds and viscosity",
                ))
            }
            (None, None) => {
                return Err(invalid(
                    "physical.reynolds",
                    "missing",
                    "give physical.reynolds (U W / nu) or physical.viscosity (m^2/s)",
                ))
            }
        }
        if let (Some(re), true) = (ph.reynolds, ph.velocity == 0.0) {
            return Err(invalid(
                "physical.reynolds",
                re,
                "needs physical.velocity > 0; give physical.viscosity for a flow at rest",
            ));
        }
        let nm = &self.numerical;
        if !(2..=MAX_CELLS_PER_AXIS).contains(&nm.cells_across) {
            return Err(invalid(
                "numerical.cells_across",
                nm.cells_across,
                format!("must be an integer >= 2 and <= {MAX_CELLS_PER_AXIS}"),
            ));
        }
        // Lambda = (tau+ - 1/2)(tau- - 1/2): 1/4 (stability), 3/16 (walls), 1/12 (advection)
        // are the values in use; far above 1 the odd relaxation all but stops.
        in_range("numerical.trt_magic", nm.trt_magic, 0.0, false, 10.0)?;
        // LBM is a low-Mach method: its equilibrium is a second-order expansion in Ma.
        in_range("numerical.mach_limit", nm.mach_limit, 0.0, false, 1.0)?;
        match (nm.lattice_velocity, nm.tau) {
            (Some(u), None) => {
                positive("numerical.lattice_velocity", u)?;
                if ph.velocity == 0.0 {
                    return Err(invalid(
                        "numerical.lattice_velocity",
                        u,
                        "needs physical.velocity > 0 to set the time step; give numerical.tau instead",
                    ));
                }
            }
            (None, Some(t)) => {
                finite("numerical.tau", t)?;
                if t <= 0.5 || t > MAX_TAU {
                    return Err(invalid(
                        "numerical.tau",
                        t,
                        format!(
                            "must be > 0.5 and at most {MAX_TAU} (the viscosity (tau - 1/2)/3 must be positive; BGK wall errors grow as tau^2)"
                        ),
                    ));
                }
            }
            (Some(_), Some(_)) => {
                return Err(invalid(
                    "numerical.tau",
                    "given together with numerical.lattice_velocity",
                    "give exactly one of tau and lattice_velocity",
                ))
            }
            (None, None) => {
                return Err(invalid(
                    "numerical.lattice_velocity",
                    "missing",
                    "give numerical.lattice_velocity (e.g. 0.05) or numerical.tau (> 0.5)",
                ))
            }
        }
        match (nm.steps, nm.time) {
            (Some(0), _) => {
                return Err(invalid("numerical.steps", 0, "must be an integer >= 1"));
            }
            (Some(_), Some(_)) => {
                return Err(invalid(
                    "numerical.steps",
                    "given together with numerical.time",
                    "give exactly one of steps and time",
                ))
            }
            (Some(n), None) if n > MAX_STEPS => {
                return Err(invalid(
                    "numerical.steps",
                    n,
                    format!("must be at most {MAX_STEPS:e}"),
                ));
            }
            (None, Some(t)) => positive("numerical.time", t)?,
            (None, None) => {
                return Err(invalid(
                    "numerical.steps",
                    "missing",
                    "give numerical.steps or numerical.time (s)",
                ))
            }
            _ => {}
        }
        if nm.precision != "f32" && nm.precision != "f64" {
            return Err(invalid(
                "numerical.precision",
                format!("{:?}", nm.precision),
                "must be \"f32\" or \"f64\"",
            ));
        }
        if !(nm.rho_range[0] > 0.0
            && nm.rho_range[0] < 1.0
            && nm.rho_range[1] > 1.0
            && nm.rho_range[1].is_finite())
        {
            return Err(invalid(
                "numerical.rho_range",
                format!("{:?}", nm.rho_range),
                "must be [lo, hi] with 0 < lo < 1 < hi, hi finite",
            ));
        }
        if nm.check_every == 0 {
            return Err(invalid("numerical.check_every", 0, "must be >= 1"));
        }
        let drive = self.drive();
        if drive == Drive::Inlet && nm.boundary_x != BoundaryX::InletOutlet {
            return Err(invalid(
                "numerical.drive",
                "\"inlet\"",
                "needs numerical.boundary_x = \"inlet-outlet\"",
            ));
        }
        if let Some(g) = &nm.body_force {
            let dims = if self.is_3d() { "2 or 3" } else { "2" };
            if !(g.len() == 2 || (g.len() == 3 && self.is_3d())) {
                return Err(invalid(
                    "numerical.body_force",
                    format!("{g:?}"),
                    format!(
                        "must have {dims} components (m/s^2): [ax, ay] or, in 3D, [ax, ay, az]"
                    ),
                ));
            }
            for (k, &a) in g.iter().enumerate() {
                finite(&format!("numerical.body_force[{k}]"), a)?;
            }
            if drive != Drive::BodyForce {
                return Err(invalid(
                    "numerical.body_force",
                    format!("{g:?}"),
                    "needs numerical.drive = \"body-force\"",
                ));
            }
        }
        let slip = nm.walls.map(|w| w == WallKind::FreeSlip);
        if slip.contains(&true) {
            if nm.boundary_y != BoundaryY::Walls {
                return Err(invalid(
                    "numerical.walls",
                    format!("{:?}", nm.walls),
                    "a free-slip wall needs numerical.boundary_y = \"walls\"",
                ));
            }
            if drive == Drive::Inlet && nm.inlet_profile == InletProfile::Parabolic {
                return Err(invalid(
                    "numerical.inlet_profile",
                    "\"parabolic\" with a free-slip wall",
                    "the parabolic inlet is the no-slip channel's profile: give inlet_profile = \"uniform\"",
                ));
            }
            if slip == [true, true] && drive == Drive::BodyForce && nm.body_force.is_none() {
                return Err(invalid(
                    "numerical.drive",
                    "\"body-force\" between two free-slip walls",
                    "no force gives a steady flow without a no-slip wall: give numerical.body_force = [ax, ay] (m/s^2)",
                ));
            }
        }
        self.validate_3d()?;
        let z_walls = self.is_3d() && nm.boundary_z == BoundaryZ::Walls;
        if drive == Drive::BodyForce
            && nm.boundary_y != BoundaryY::Walls
            && !z_walls
            && nm.body_force.is_none()
        {
            return Err(invalid(
                "numerical.drive",
                "\"body-force\"",
                "needs numerical.boundary_y = \"walls\" (the force is set from the Poiseuille profile), or numerical.body_force = [ax, ay] (m/s^2)",
            ));
        }
        if nm.boundary_x == BoundaryX::InletOutlet && drive != Drive::Inlet {
            return Err(invalid(
                "numerical.drive",
                format!("{drive:?}"),
                "must be \"inlet\" with numerical.boundary_x = \"inlet-outlet\"",
            ));
        }
        if nm.absorbing_layer > 0 {
            self.validate_absorbing_layer(drive)?;
        }
        for (k, &x) in self.output.profiles_at.iter().enumerate() {
            if !(x >= 0.0 && x <= ph.length) {
                return Err(invalid(
                    &format!("output.profiles_at[{k}]"),
                    x,
                    format!("must lie in [0, physical.length = {}] (m)", ph.length),
                ));
            }
        }
        for f in &self.output.fields {
            if !crate::output::FRAME_FIELDS.contains(&f.as_str()) {
                return Err(invalid(
                    "output.fields",
                    format!("{f:?}"),
                    format!("each one of {}", crate::output::FRAME_FIELDS.join(", ")),
                ));
            }
        }
        if self.output.stride == 0 {
            return Err(invalid(
                "output.stride",
                0,
                "must be an integer >= 1 (1: every cell)",
            ));
        }
        if let Some(z) = self.output.slice_z {
            match ph.depth {
                None => {
                    return Err(invalid(
                        "output.slice_z",
                        num(z),
                        "needs physical.depth: a z slice belongs to the 3D lattice",
                    ))
                }
                Some(d) if !(z >= 0.0 && z <= d) => {
                    return Err(invalid(
                        "output.slice_z",
                        num(z),
                        format!("must lie in [0, physical.depth = {}] (m)", num(d)),
                    ))
                }
                _ => {}
            }
        }
        if self.output.compression > 9 {
            return Err(invalid(
                "output.compression",
                self.output.compression,
                "must be 0 (none) to 9 (gzip level)",
            ));
        }
        if self.output.forces_every == 0 {
            if self.output.particle_history {
                return Err(invalid(
                    "output.particle_history",
                    true,
                    "needs output.forces_every (the steps of its rows) above 0",
                ));
            }
            if let Some(a) = self.output.average_after {
                return Err(invalid(
                    "output.average_after",
                    a,
                    "needs output.forces_every (the steps it averages) above 0",
                ));
            }
        }
        if let Some(p) = &self.particles {
            p.validate(if self.is_3d() { 3 } else { 2 })?;
            // One-way coupling freezes the initial flow field (model::engine_init):
            // a fluid at rest leaves nothing to carry the particles.
            if p.coupling == Coupling::OneWay && nm.initial == Initial::Rest {
                return Err(invalid(
                    "particles.coupling",
                    "\"one-way\" with numerical.initial = \"rest\"",
                    "one-way coupling moves the particles in the frozen initial flow; give numerical.initial = \"poiseuille\", \"shear\", \"taylor-green\" or a fields file, or use \"two-way\"",
                ));
            }
        }
        Ok(())
    }

    /// The drive, with its default filled in.
    pub fn drive(&self) -> Drive {
        self.numerical.drive.unwrap_or(
            match (self.numerical.boundary_x, self.numerical.boundary_y) {
                (BoundaryX::InletOutlet, _) => Drive::Inlet,
                (BoundaryX::Periodic, BoundaryY::Walls) => Drive::BodyForce,
                _ if self.is_3d() && self.numerical.boundary_z == BoundaryZ::Walls => {
                    Drive::BodyForce
                }
                _ if self.numerical.body_force.is_some() => Drive::BodyForce,
                _ => Drive::None,
            },
        )
    }
}

impl ParticlesSpec {
    /// `dims`: the lattice's (2, or 3 with `physical.depth`), the components
    /// of a placed particle's centre and velocity.
    fn validate(&self, dims: usize) -> Result<(), CaseError> {
        positive("particles.diameter", self.diameter)?;
        at_most("particles.density", self.density, MAX_DENSITY, "kg/m^3")?;
        if !(1..=MAX_SUBSTEPS).contains(&self.substeps) {
            return Err(invalid(
                "particles.substeps",
                self.substeps,
                format!("must be an integer >= 1 and <= {MAX_SUBSTEPS}"),
            ));
        }
        if self.count == Some(0) {
            return Err(invalid(
                "particles.count",
                0,
                "must be >= 1 (leave out [particles] for a fluid-only run)",
            ));
        }
        if self.count.is_some() && self.volume_fraction.is_some() {
            return Err(invalid(
                "particles.count",
                "given together with particles.volume_fraction",
                "give one of count and volume_fraction",
            ));
        }
        if let Some(v) = self.volume_fraction {
            if !(v > 0.0 && v < 0.5) {
                return Err(invalid(
                    "particles.volume_fraction",
                    v,
                    "must be in (0, 0.5)",
                ));
            }
        }
        if self.count.is_none() && self.volume_fraction.is_none() && self.placed.is_empty() {
            return Err(invalid(
                "particles.count",
                "missing",
                "give particles.count, particles.volume_fraction or [[particles.placed]]",
            ));
        }
        if !(0.0..=1.0).contains(&self.randomness) {
            return Err(invalid(
                "particles.randomness",
                self.randomness,
                "must be in [0, 1]",
            ));
        }
        in_range(
            "particles.velocity_fraction",
            self.velocity_fraction,
            0.0,
            true,
            1.0,
        )?;
        if !(3..=MAX_POLYGON_SIDES).contains(&self.polygon_sides) {
            return Err(invalid(
                "particles.polygon_sides",
                self.polygon_sides,
                format!(
                    "must be an integer in [3, {MAX_POLYGON_SIDES}] (the CUDA kernels clip at most {MAX_POLYGON_SIDES})"
                ),
            ));
        }
        if !(1..=MAX_SUBSAMPLES).contains(&self.subsamples) {
            return Err(invalid(
                "particles.subsamples",
                self.subsamples,
                format!("must be an integer in [1, {MAX_SUBSAMPLES}] (n^2 samples per cell)"),
            ));
        }
        if let Some(k) = self.stiffness {
            positive("particles.stiffness", k)?;
        }
        if let Some(k) = self.stiffness_lattice {
            positive("particles.stiffness_lattice", k)?;
        }
        if self.stiffness.is_some() && self.stiffness_lattice.is_some() {
            return Err(invalid(
                "particles.stiffness",
                "given together with particles.stiffness_lattice",
                "give one of stiffness and stiffness_lattice",
            ));
        }
        if let Some(e) = self.restitution {
            if !(e > 0.0 && e <= 1.0) {
                return Err(invalid("particles.restitution", e, "must be in (0, 1]"));
            }
        }
        // k_t / k is 2/7 for spheres in the Mindlin limit; above 1 the tangential
        // spring is stiffer than the normal one.
        in_range(
            "particles.tangential_ratio",
            self.tangential_ratio,
            0.0,
            true,
            1.0,
        )?;
        in_range("particles.friction", self.friction, 0.0, true, 10.0)?;
        // the pair list holds every pair within 2 r + skin: a larger skin only costs
        in_range("particles.skin", self.skin, 0.0, false, 5.0)?;
        at_most("particles.drag_coefficient", self.drag_coefficient, 1e6, "")?;
        if let Some([x0, x1]) = self.region_x {
            finite("particles.region_x[0]", x0)?;
            finite("particles.region_x[1]", x1)?;
        }
        for (k, c) in self.classes.iter().enumerate() {
            positive(&format!("particles.classes[{k}].diameter"), c.diameter)?;
            if let Some(d) = c.density {
                at_most(
                    &format!("particles.classes[{k}].density"),
                    d,
                    MAX_DENSITY,
                    "kg/m^3",
                )?;
            }
            in_range(
                &format!("particles.classes[{k}].fraction"),
                c.fraction,
                0.0,
                false,
                1.0,
            )?;
        }
        if !self.classes.is_empty() {
            let sum: f64 = self.classes.iter().map(|c| c.fraction).sum();
            if (sum - 1.0).abs() > 1e-9 {
                return Err(invalid(
                    "particles.classes",
                    format!("fractions summing to {}", num(sum)),
                    "the fractions (shares by number) must sum to 1",
                ));
            }
            if self.size_distribution.is_some() {
                return Err(invalid(
                    "particles.classes",
                    "given together with particles.size_distribution",
                    "give one of classes and size_distribution",
                ));
            }
        }
        if let Some(sd) = &self.size_distribution {
            positive("particles.size_distribution.min", sd.min)?;
            positive("particles.size_distribution.max", sd.max)?;
            positive("particles.size_distribution.median", sd.median)?;
            if !(sd.min <= sd.median && sd.median <= sd.max && sd.min < sd.max) {
                return Err(invalid(
                    "particles.size_distribution",
                    format!(
                        "min {}, median {}, max {}",
                        num(sd.min),
                        num(sd.median),
                        num(sd.max)
                    ),
                    "must satisfy min <= median <= max and min < max",
                ));
            }
            in_range("particles.size_distribution.gsd", sd.gsd, 1.0, true, 10.0)?;
        }
        for (k, pp) in self.placed.iter().enumerate() {
            if let Some(d) = pp.diameter {
                positive(&format!("particles.placed[{k}].diameter"), d)?;
            }
            if let Some(d) = pp.density {
                at_most(
                    &format!("particles.placed[{k}].density"),
                    d,
                    MAX_DENSITY,
                    "kg/m^3",
                )?;
            }
        }
        if let Some([y0, y1]) = self.region_y {
            finite("particles.region_y[0]", y0)?;
            finite("particles.region_y[1]", y1)?;
        }
        if let Some(m) = self.wall_margin {
            in_range("particles.wall_margin", m, 0.0, true, 1.0)?;
        }
        if let Some(g) = self.gap {
            in_range("particles.gap", g, 0.0, true, 1.0)?;
        }
        if let Some(v) = &self.initial_velocity {
            if v.len() != dims {
                return Err(invalid(
                    "particles.initial_velocity",
                    format!("{v:?}"),
                    format!(
                        "must have {dims} components (m/s): [vx, vy] on the 2D lattice, [vx, vy, vz] with physical.depth"
                    ),
                ));
            }
            for (c, &x) in v.iter().enumerate() {
                finite(&format!("particles.initial_velocity[{c}]"), x)?;
            }
        }
        if let Spin::Rate(w) = self.spin {
            finite("particles.spin", w)?;
        }
        for (k, pp) in self.placed.iter().enumerate() {
            if !matches!(
                pp.motion.as_str(),
                "free" | "fixed" | "prescribed" | "rotating"
            ) {
                return Err(invalid(
                    &format!("particles.placed[{k}].motion"),
                    format!("{:?}", pp.motion),
                    "must be \"free\", \"fixed\", \"prescribed\" or \"rotating\"",
                ));
            }
            let what = if dims == 3 {
                "[x, y, z] on the 3D lattice"
            } else {
                "[x, y] on the 2D lattice (3 with physical.depth)"
            };
            if pp.x.len() != dims {
                return Err(invalid(
                    &format!("particles.placed[{k}].x"),
                    format!("{:?}", pp.x),
                    format!("must have {dims} components (m): {what}"),
                ));
            }
            if !(pp.v.is_empty() || pp.v.len() == dims) {
                return Err(invalid(
                    &format!("particles.placed[{k}].v"),
                    format!("{:?}", pp.v),
                    format!("must have {dims} components (m/s), as x: {what}"),
                ));
            }
            if dims == 2 && matches!(pp.omega, AngularVelocity::Vector(_)) {
                return Err(invalid(
                    &format!("particles.placed[{k}].omega"),
                    format!("{:?}", pp.omega.vector()),
                    "is a number (rad/s, about z) on the 2D lattice; a vector needs physical.depth",
                ));
            }
            for (c, &x) in pp.x.iter().enumerate() {
                finite(&format!("particles.placed[{k}].x[{c}]"), x)?;
            }
            for (c, &v) in pp.v.iter().enumerate() {
                finite(&format!("particles.placed[{k}].v[{c}]"), v)?;
            }
            match pp.omega {
                AngularVelocity::About(w) => finite(&format!("particles.placed[{k}].omega"), w)?,
                AngularVelocity::Vector(v) => {
                    for (c, &w) in v.iter().enumerate() {
                        finite(&format!("particles.placed[{k}].omega[{c}]"), w)?;
                    }
                }
            }
        }
        Ok(())
    }
}

/// Case text with `KEY=VALUE` overrides (`--set numerical.cells_across=2000`):
/// KEY is a dotted path of tables (created where absent), VALUE a TOML value
/// (`0.05`, `"trt"`, `[0.0, -9.81]`, `true`), or a bare word taken as a string
/// (`collision=trt`). `unsets` are dotted paths of keys or tables removed first
/// (`--unset particles`: the channel without particles); one that the case does
/// not have is refused. The result is validated like a file: an unknown key or a
/// value out of range is refused with the key named. Comments of the file are
/// not kept in the effective text.
pub fn with_overrides(text: &str, sets: &[String], unsets: &[String]) -> Result<String, CaseError> {
    let parse_err = |message: String| CaseError::Parse {
        path: PathBuf::from("<text>"),
        message,
    };
    let mut doc: toml::Table = toml::from_str(text).map_err(|e| parse_err(e.to_string()))?;
    for key in unsets {
        let parts: Vec<&str> = key.trim().split('.').collect();
        let mut table = &mut doc;
        for part in &parts[..parts.len() - 1] {
            table = match table.get_mut(*part).and_then(|v| v.as_table_mut()) {
                Some(t) => t,
                None => return Err(invalid("--unset", key, "the case has no such key or table")),
            };
        }
        if table.remove(parts[parts.len() - 1]).is_none() {
            return Err(invalid("--unset", key, "the case has no such key or table"));
        }
    }
    for set in sets {
        let Some((key, raw)) = set.split_once('=') else {
            return Err(invalid(
                "--set",
                set,
                "must be KEY=VALUE, e.g. numerical.cells_across=2000",
            ));
        };
        let (key, raw) = (key.trim(), raw.trim());
        let value = toml::from_str::<toml::Table>(&format!("v = {raw}"))
            .ok()
            .and_then(|mut t| t.remove("v"))
            .unwrap_or_else(|| toml::Value::String(raw.to_string()));
        let parts: Vec<&str> = key.split('.').collect();
        if parts.iter().any(|p| p.is_empty()) {
            return Err(invalid(
                "--set",
                set,
                "KEY must be a dotted path such as numerical.tau",
            ));
        }
        let mut table = &mut doc;
        for (depth, part) in parts[..parts.len() - 1].iter().enumerate() {
            let entry = table
                .entry(part.to_string())
                .or_insert_with(|| toml::Value::Table(toml::Table::new()));
            table = entry.as_table_mut().ok_or_else(|| {
                invalid(
                    "--set",
                    set,
                    format!("{} is not a table", parts[..=depth].join(".")),
                )
            })?;
        }
        table.insert(parts[parts.len() - 1].to_string(), value);
    }
    toml::to_string(&doc).map_err(|e| parse_err(e.to_string()))
}

/// Largest `numerical.cells_across`, and the largest lattice extent along x: the
/// kernels take nx and ny as 32-bit integers.
pub const MAX_CELLS_PER_AXIS: usize = i32::MAX as usize;
/// Largest number of steps of a run (`numerical.steps`, or from `numerical.time`):
/// a trillion steps is beyond any run this solver makes, and far below overflow.
pub const MAX_STEPS: u64 = 1_000_000_000_000;
/// Largest relaxation time: the lattice viscosity (tau - 1/2)/3 is then 33, every
/// flow is creeping, and BGK's viscosity-dependent wall error has grown as tau^2.
pub const MAX_TAU: f64 = 100.0;
/// Largest fluid or particle density (kg/m^3): far above any material (the
/// densest are near 2.3e4), room for the very heavy disks that decouple a DEM
/// test from the fluid, and far below overflow in the unit conversions.
pub const MAX_DENSITY: f64 = 1e12;
/// Largest DEM sub-step count per LBM step.
pub const MAX_SUBSTEPS: u32 = 10_000;
/// Largest polygon of the "polygon" solid-fraction method (kernels/psc.cu PSC_MAX_SIDES).
pub const MAX_POLYGON_SIDES: u32 = 128;
/// Largest sub-sample count per cell side of the "supersample" method (64^2 samples).
pub const MAX_SUBSAMPLES: u32 = 64;

/// A number as a message shows it: in exponent form when very large or small
/// (1e308 rather than its 309 digits).
pub fn num(v: f64) -> String {
    if v != 0.0 && v.is_finite() && (v.abs() >= 1e16 || v.abs() < 1e-4) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

/// `v` finite, above `lo` (or equal when `lo_closed`) and at most `hi`.
fn in_range(key: &str, v: f64, lo: f64, lo_closed: bool, hi: f64) -> Result<(), CaseError> {
    let above = if lo_closed { v >= lo } else { v > lo };
    if v.is_finite() && above && v <= hi {
        Ok(())
    } else {
        let open = if lo_closed { '[' } else { '(' };
        Err(invalid(
            key,
            num(v),
            format!("must be in {open}{lo}, {hi}]"),
        ))
    }
}

/// `v` finite, > 0 and at most `hi` (in `unit`).
fn at_most(key: &str, v: f64, hi: f64, unit: &str) -> Result<(), CaseError> {
    if v.is_finite() && v > 0.0 && v <= hi {
        Ok(())
    } else {
        let unit = if unit.is_empty() {
            String::new()
        } else {
            format!(" {unit}")
        };
        Err(invalid(
            key,
            num(v),
            format!("must be in (0, {hi:e}]{unit}"),
        ))
    }
}

fn finite(key: &str, v: f64) -> Result<(), CaseError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(invalid(key, num(v), "must be a finite number"))
    }
}

fn positive(key: &str, v: f64) -> Result<(), CaseError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(invalid(key, num(v), "must be a finite number > 0"))
    }
}
