/* Parameter and argument structs shared by the CUDA kernels and the Rust engines.
 *
 * Declared once here; src/params.rs is the bindgen mirror (regenerate with
 * `BLESS=1 cargo test --release --test bindings`, which also checks that the
 * committed file matches this header when libclang is available), and
 * kernels/layout_check.c, compiled by build.rs with the C compiler, reports
 * sizeof/offsetof so tests assert the layout without libclang.
 * Fixed-width types; device addresses through PSC_PTR (below). Lattice units
 * throughout. */
#ifndef PSC_LBM_PARAMS_H
#define PSC_LBM_PARAMS_H

#ifdef __CUDACC_RTC__
/* NVRTC (scripts/ptx61.py) has no C library headers: the fixed-width types */
typedef signed char int8_t;
typedef short int16_t;
typedef int int32_t;
typedef long long int64_t;
typedef unsigned char uint8_t;
typedef unsigned short uint16_t;
typedef unsigned int uint32_t;
typedef unsigned long long uint64_t;
#else
#include <stdint.h>
#endif

#define PSC_SLOTS 2 /* particles that can share one cell */

#define COLLISION_BGK 0
#define COLLISION_TRT 1
#define BOUNDARY_X_PERIODIC 0
#define BOUNDARY_X_INLET_OUTLET 1
#define BOUNDARY_Y_PERIODIC 0
#define BOUNDARY_Y_WALLS 1
#define BOUNDARY_Z_PERIODIC 0 /* 3D: the span z */
#define BOUNDARY_Z_WALLS 1
#define INLET_UNIFORM 0
#define INLET_PARABOLIC 1
#define FLAG_FLUID 0
#define FLAG_INLET 2
#define FLAG_OUTLET 3
#define PSC_WEIGHT_NOBLE 0
#define PSC_WEIGHT_EPS 1
/* PSC operator: Noble & Torczynski's f + (1 - B) Delta + sum_s B_s Omega_s, or the
 * form the paper prints, f + Delta + sum_s B_s Omega_s (a research option, not
 * Noble & Torczynski's: a fully covered cell does not reduce to bounce-back, and
 * a body force is given twice on covered cells; docs/DESIGN.md) */
#define PSC_OPERATOR_NOBLE 0
#define PSC_OPERATOR_PRINTED 1
/* Solid-fraction method of map_solid_fraction (particles::geometry): the exact
 * circle-cell area, the polygon by the CPU's Sutherland-Hodgman clipping,
 * supersampling, or the polygon by Green's theorem over the sectors a cell spans
 * (the kernels' default for polygons, equal to the clipping to round-off) */
#define FRACTION_EXACT 0
#define FRACTION_POLYGON 1
#define FRACTION_SUPERSAMPLE 2
#define FRACTION_POLYGON_SECTORS 3
/* spheres (particles::sphere, map_solid_fraction3): the cube cut by the tangent
 * plane, curvature-corrected; FRACTION_SUPERSAMPLE samples n^3 points */
#define FRACTION_PLANE 4
/* How a particle moves (particles::dem::Motion) */
#define MOTION_FREE 0
#define MOTION_FIXED 1
#define MOTION_PRESCRIBED 2
#define MOTION_ROTATING 3
/* One-way drag law of drag_force (case::DragLaw) */
#define DRAG_CONSTANT 0
#define DRAG_STOKES 1
#define DRAG_SCHILLER_NAUMANN 2

/* The kernels by number, for the two launchers of the CUDA engine
 * (src/cuda/launch.rs): the device looks each up by name in the fatbin
 * (launch.rs KERNEL_NAMES, in this order), the host launcher dispatches on the
 * number (kernels/host/host.cpp host_launch). A kernel of the lattice precision
 * is one number for its _f32 and _f64 forms; the launch says which. */
#define KERNEL_STREAM_COLLIDE 0
#define KERNEL_STREAM_COLLIDE_WIDE 1    /* 64-bit indices */
#define KERNEL_STREAM_COLLIDE_CS 2      /* streaming (evict-first) stores */
#define KERNEL_STREAM_COLLIDE_WIDE_CS 3
#define KERNEL_CHECK_STABILITY 4
#define KERNEL_SAMPLE_MACRO 5
#define KERNEL_FILL_EQUILIBRIUM 6
#define KERNEL_ABSORB 7
#define KERNEL_PSC_CLEAR 8              /* one form */
#define KERNEL_MAP_SOLID_FRACTION 9
#define KERNEL_PSC_FINALIZE 10
#define KERNEL_PSC_COLLIDE 11
#define KERNEL_STREAM_COLLIDE_PSC 12
#define KERNEL_REDUCE_PARTICLE_FORCES 13
#define KERNEL_DEM_STEP 14              /* one form */
#define KERNEL_DEM_STEP_GRID 15         /* one form */
#define KERNEL_DRAG_FORCE 16
#define KERNEL_STREAM_COLLIDE3 17       /* the 3D lattice (D3Q19, fluid3.cu) */
#define KERNEL_MAP_SOLID_FRACTION3 18   /* spheres (psc3.cu) */
#define KERNEL_PSC_COLLIDE3 19
#define KERNEL_REDUCE_PARTICLE_FORCES3 20
#define KERNEL_DEM3_STEP 21             /* one form (dem3.cu) */
#define KERNEL_DEM3_STEP_GRID 22        /* one form (dem3.cu) */
#define KERNEL_DRAG_FORCE3 23           /* spheres (drag.cu) */
#define KERNEL_STREAM_COLLIDE3_PSC 24   /* the fluid step and the sphere PSC pass in one (psc3.cu) */
#define KERNEL_PSC_FINALIZE_CELLS 25    /* psc_finalize over the lattice, the covered cells in lattice order (psc.cu) */
#define KERNEL_PSC_COLLIDE_CELLS 26     /* psc_collide over psc_finalize_cells' list (disks) */
#define KERNEL_COUNT 27

/* Block shapes the kernels count on (shared arrays, tree sums, chunks), which
 * the launchers in src/cuda take from here. */
#define PART_THREADS 256     /* most threads of a per-particle block (psc.cu, psc3.cu) */
#define DEM_THREADS 512      /* the one block of dem_step and dem3_step */
#define DEM_GRID_THREADS 128 /* a block of dem_step_grid and dem3_step_grid */
#define LIST_THREADS 256     /* a block of psc_finalize_cells */
#define LIST_ROUNDS 4        /* its chunk: LIST_ROUNDS rounds of LIST_THREADS cells */

/* One lattice Boltzmann step: stream_collide, psc_collide and absorb. */
typedef struct LbmParams {
  int32_t nx;          /* cells along the channel */
  int32_t ny;          /* cells across it */
  int32_t collision;   /* COLLISION_* */
  int32_t boundary_x;  /* BOUNDARY_X_* */
  int32_t boundary_y;  /* BOUNDARY_Y_* */
  int32_t inlet_profile; /* INLET_* */
  int32_t psc_weight;  /* PSC_WEIGHT_* */
  int32_t write_macro; /* 1: also write rho and u this step */
  int32_t slip_bottom; /* 1: the wall y = 0 is free-slip (specular reflection), 0: no-slip */
  int32_t slip_top;    /* 1: the wall y = ny is free-slip, 0: no-slip */
  int32_t psc_operator; /* PSC_OPERATOR_* */
  int32_t absorb_cells; /* width of the absorbing layer before the outlet (cells; 0: none) */
  int32_t nz;          /* cells along the span z of the 3D lattice (D3Q19); 0 or 1: the 2D lattice (D2Q9) */
  int32_t boundary_z;  /* BOUNDARY_Z_* (3D; walls at rest) */
  double omega_plus;   /* 1/tau */
  double omega_minus;  /* TRT antisymmetric rate (= omega_plus for BGK) */
  double tau;          /* relaxation time, for the PSC weighting B(eps, tau) */
  double force_x;      /* body force density, lattice units */
  double force_y;
  double u_inlet;      /* inlet: uniform velocity, or centre-line maximum of the parabola */
  double rho_outlet;   /* outlet density (pressure p = rho/3) */
  double u_wall_bottom; /* x-velocity of the wall at y = 0 */
  double u_wall_top;    /* x-velocity of the wall at y = ny */
  double absorb_strength; /* the layer's largest damping rate per step, at the outlet */
  double absorb_drho_dx;  /* d rho / dx of the layer's reference state (the developed channel's) */
  double force_z;      /* body force density along z (3D) */
} LbmParams;

/* Rigid-body state of one particle as the PSC kernels see it. */
typedef struct ParticleState {
  double x;
  double y;
  double vx;
  double vy;
  double omega;
  double radius;
} ParticleState;

/* Rigid-body state of one sphere of the 3D lattice (cpu::psc3; the 3D twin of
 * ParticleState): centre, velocity, angular velocity vector, radius, lattice
 * units. */
typedef struct SphereState {
  double x;
  double y;
  double z;
  double vx;
  double vy;
  double vz;
  double omega_x;
  double omega_y;
  double omega_z;
  double radius;
} SphereState;

/* Device addresses in argument structs: typed pointers to the kernels; to the
 * Rust mirror (bindgen defines PSC_LBM_BINDGEN) 64-bit integers, as CUDA's own
 * CUdeviceptr (or a host address for the host-compiled kernels). */
#ifdef PSC_LBM_BINDGEN
#define PSC_PTR(T) uint64_t
#else
#define PSC_PTR(T) T *
#endif

/* One DEM step (kernels/dem.cu dem_step, dem_step_grid): the particle state, the
 * pair list (Nishiura & Sakaguchi 2011) and the scalars, every field 8 bytes wide
 * (no padding). Filled by src/cuda/dem.rs. */
typedef struct DemArgs {
  /* particle state (f64) */
  PSC_PTR(double) x;      /* 2n */
  PSC_PTR(double) v;      /* 2n */
  PSC_PTR(double) om;     /* n */
  /* the state a force pass writes (x, v, om of the next pass: the two sets
   * swap after each pass, and the step ends with the result in x, v, om) */
  PSC_PTR(double) xn;     /* 2n */
  PSC_PTR(double) vn;     /* 2n */
  PSC_PTR(double) omn;    /* n */
  PSC_PTR(const double) rad;
  PSC_PTR(const double) dens;
  PSC_PTR(const long long) motion; /* MOTION_* */
  PSC_PTR(const double) presc;     /* 3n: v, omega of prescribed particles */
  PSC_PTR(const double) hforce;    /* 2n hydrodynamic force (held) */
  PSC_PTR(const double) htorque;   /* n */
  PSC_PTR(double) cf;              /* 2n contact force */
  PSC_PTR(double) ct;              /* n contact torque */
  PSC_PTR(double) wall_hist;       /* 2n */
  PSC_PTR(ParticleState) state;    /* n: written at the end, for the PSC kernels */
  /* pair list, two buffers (ping-pong), current one in ctl[0] */
  PSC_PTR(unsigned) pi[2];
  PSC_PTR(unsigned) pj[2];
  PSC_PTR(double) hist[2];
  PSC_PTR(double) histj; /* per pair of the current list: the history as the second particle keeps it (equal to hist) */
  PSC_PTR(double) pf;    /* one block (dem_step): 4 per pair, fx, fy, f_t, touching */
  PSC_PTR(unsigned) cnt;    /* n: pairs (p, j) of p; then offsets */
  PSC_PTR(unsigned) off;    /* n + 1 */
  PSC_PTR(unsigned) jcnt;   /* n: pairs (i, p) of p */
  PSC_PTR(unsigned) joff;   /* n + 1 */
  PSC_PTR(unsigned) jlist;  /* pair indices of (i, p), per p ascending */
  PSC_PTR(double) xb;       /* 2n positions at the build */
  PSC_PTR(unsigned) bin_of; /* n */
  PSC_PTR(unsigned) bcount; /* nbins */
  PSC_PTR(unsigned) bstart; /* nbins + 1 */
  PSC_PTR(unsigned) bitems; /* n */
  PSC_PTR(long long) ctl;   /* [0] current buffer, [1] pairs, [2] built, [3] rebuilds, [4] overflow,
                       [5] pending history triples (-1 none) */
  PSC_PTR(const double) pending; /* 3 per triple: i, j, xi */
  PSC_PTR(unsigned long long) red; /* grid team: 3 slots of max reductions (bits of doubles >= 0) */
  PSC_PTR(unsigned) part;          /* grid team: gridDim.x + 1 partial sums of a scan */
  PSC_PTR(unsigned) bar;           /* grid team: barrier [arrived, generation], arrived 0 between uses */
  /* scalars */
  double nx, ny, skin, stiffness, cg, kt, mu, gx, gy, wbx, wby;
  double uw0, uw1; /* x velocities of the walls y = 0 and y = ny (tangential contact) */
  long long n, cap, nbx, nby, substeps, periodic, walls, contacts, buoyancy;
} DemArgs;

/* The DEM of spheres (kernels/dem3.cu dem3_step; CPU twin particles::dem3):
 * the state (f64, three components per vector), the pair list of DemArgs's
 * structure with three history values a pair, the walls y = 0, ny (moving in
 * x) and, when z is closed, z = 0, nz, and the scalars. Filled by
 * src/cuda/dem3.rs. */
typedef struct Dem3Args {
  PSC_PTR(double) x;      /* 3n */
  PSC_PTR(double) v;      /* 3n */
  PSC_PTR(double) om;     /* 3n */
  PSC_PTR(double) xn;     /* 3n: as DemArgs::xn */
  PSC_PTR(double) vn;     /* 3n */
  PSC_PTR(double) omn;    /* 3n */
  PSC_PTR(const double) rad;
  PSC_PTR(const double) dens;
  PSC_PTR(const long long) motion; /* MOTION_* */
  PSC_PTR(const double) presc;     /* 6n: v, omega of prescribed spheres */
  PSC_PTR(const double) hforce;    /* 3n hydrodynamic force (held) */
  PSC_PTR(const double) htorque;   /* 3n */
  PSC_PTR(double) cf;              /* 3n contact force */
  PSC_PTR(double) ct;              /* 3n contact torque */
  PSC_PTR(double) wall_hist;       /* 12n: walls y = 0, y = ny, z = 0, z = nz, 3 each */
  PSC_PTR(SphereState) state;      /* n: written at the end, for the PSC kernels */
  PSC_PTR(unsigned) pi[2];
  PSC_PTR(unsigned) pj[2];
  PSC_PTR(double) hist[2];  /* 3 per pair */
  PSC_PTR(double) histj;    /* 3 per pair: as DemArgs::histj */
  PSC_PTR(unsigned) cnt;    /* n */
  PSC_PTR(unsigned) off;    /* n + 1 */
  PSC_PTR(unsigned) jcnt;   /* n */
  PSC_PTR(unsigned) joff;   /* n + 1 */
  PSC_PTR(unsigned) jlist;
  PSC_PTR(double) xb;       /* 3n positions at the build */
  PSC_PTR(unsigned) bin_of; /* n */
  PSC_PTR(unsigned) bcount; /* nbins */
  PSC_PTR(unsigned) bstart; /* nbins + 1 */
  PSC_PTR(unsigned) bitems; /* n */
  PSC_PTR(long long) ctl;   /* as DemArgs::ctl; ctl[5]: entries of pending, or -1 */
  PSC_PTR(const double) pending; /* a restart's pair histories, 5 each: i, j, xi (3) */
  PSC_PTR(unsigned long long) red; /* grid team (dem3_step_grid): as DemArgs::red; 0 for one block */
  PSC_PTR(unsigned) part;          /* grid team: as DemArgs::part */
  PSC_PTR(unsigned) bar;           /* grid team: as DemArgs::bar */
  double len[3];            /* the box: nx, ny, nz */
  double skin, stiffness, cg, kt, mu;
  double g[3];              /* gravity */
  double uw0, uw1;          /* x velocities of the walls y = 0 and y = ny */
  long long n, cap, substeps, contacts, buoyancy;
  long long walls;          /* 1: the closed walls touch the spheres, 0: they do not */
  long long nb[3];          /* bins per axis */
  long long periodic[3];
} Dem3Args;

/* The PSC kernels (kernels/psc.cu psc_clear, map_solid_fraction, psc_finalize,
 * psc_collide, stream_collide_psc, reduce_particle_forces): the particle states,
 * the mapping's buffers, the per-particle sums and the scalars, each kernel
 * reading what it needs; n = nx ny cells. The fluid's f, g, rho and u (f and g
 * swap every step) and LbmParams stay arguments of their own. Filled for both
 * engines by src/cuda/psc.rs (PscBuffers::args). The arrays of the
 * lattice precision T (float or double, the kernel's suffix _f32 or _f64) are
 * PSC_PTR(void), one struct for both precisions: the kernels cast them to T
 * (psc.cu PscReal); the Rust side fills them from buffers of that T. */
typedef struct PscArgs {
  PSC_PTR(const ParticleState) state; /* np */
  PSC_PTR(const SphereState) sphere; /* np, 3D (map_solid_fraction3, psc_collide3); state unused there */
  PSC_PTR(struct int4) bbox;  /* 2 np: the particle's box ((x0, y0, z0, width), (height, depth, 0, 0)), written by the mapping */
  PSC_PTR(unsigned) raw_count; /* n: candidates per cell (map_solid_fraction's atomics) */
  PSC_PTR(unsigned) raw_pid;   /* PSC_SLOTS n */
  PSC_PTR(void) raw_eps;       /* PSC_SLOTS n, T */
  PSC_PTR(unsigned) ovf_n;     /* 3: [0] entries of the mapping being built, [1] of the last finished one, [2] its covered cells */
  PSC_PTR(unsigned) ovf_cell;  /* ovf_cap: third and further candidates of a cell */
  PSC_PTR(unsigned) ovf_pid;   /* ovf_cap */
  PSC_PTR(void) ovf_eps;       /* ovf_cap, T */
  PSC_PTR(unsigned char) count; /* n: final slots per cell */
  PSC_PTR(unsigned) pid;        /* PSC_SLOTS n */
  PSC_PTR(void) eps;            /* PSC_SLOTS n, T */
  PSC_PTR(void) slot_force;     /* K PSC_SLOTS n, T: fx, fy, torque per cell slot (K = 3), 3D force and torque vectors (K = 6) */
  PSC_PTR(double) force;        /* 2 np (3D: 3 np): per-particle sums */
  PSC_PTR(double) torque;       /* np (3D: 3 np) */
  PSC_PTR(unsigned) covered;    /* spheres, n: the cells the mapping covered (ovf_n[2] of them), psc_collide3's */
  PSC_PTR(const double) poly;   /* 2 method_arg: (cos, sin) of the polygon's vertex angles (the CPU's values) */
  double poly_inner;            /* cos(pi / sides): a polygon's inscribed radius over r */
  int32_t np;         /* particles (one block each) */
  int32_t nx;
  int32_t ny;
  int32_t nz;         /* 3D: cells along z; 2D: 0 or 1 */
  int32_t periodic;   /* 1: the particles' x wraps */
  int32_t periodic_y; /* 3D: y wraps (2D: 0, the walls) */
  int32_t periodic_z; /* 3D: z wraps */
  int32_t method;     /* FRACTION_* */
  uint32_t method_arg; /* polygon sides or sub-samples per side */
  uint32_t ovf_cap;
  int32_t list_covered; /* 2: psc_finalize_cells finalizes the lattice and lists the covered
                           cells in `covered` in lattice order (psc_collide_cells, psc_collide3);
                           3: it finalizes the lattice without the list (the fused passes read
                           every cell's count); else psc_finalize a box per particle, which
                           with 1 (spheres) lists them box by box */
} PscArgs;

/* The one-way drag (kernels/drag.cu drag_force for disks, drag_force3 for
 * spheres): the fluid's fields, of the kernel's precision (the _f64 form on
 * the frozen f64 fields, or the live ones of the lattice precision;
 * PSC_PTR(void), cast in the kernel), the particles (the device DEM's arrays)
 * and the drag law. D = 2 components a vector for disks, 3 for spheres; n =
 * nx ny nz cells. Filled for both engines by src/cuda/drag.rs (drag_args). */
typedef struct DragArgs {
  PSC_PTR(const void) u;     /* D n, interleaved */
  PSC_PTR(const void) rho;   /* n */
  PSC_PTR(const double) x;   /* D np */
  PSC_PTR(const double) v;   /* D np */
  PSC_PTR(const double) rad; /* np */
  PSC_PTR(double) force;     /* D np: the held hydrodynamic force */
  PSC_PTR(double) torque;    /* np (spheres: 3 np): zero */
  double cd;                 /* C_D of DRAG_CONSTANT */
  double nu;                 /* lattice viscosity */
  int64_t nx;
  int64_t ny;
  int64_t np;
  int64_t nz;         /* spheres: cells along z; disks: 1 */
  int32_t periodic;   /* 1: x wraps */
  int32_t law;        /* DRAG_* */
  int32_t periodic_y; /* spheres: 1, y wraps */
  int32_t periodic_z; /* spheres: 1, z wraps */
} DragArgs;

#endif
