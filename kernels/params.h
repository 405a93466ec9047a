/* Parameter structs shared by the CUDA kernels and the Rust engines.
 *
 * Declared once here; src/params.rs is the bindgen mirror (regenerate with
 * `BLESS=1 cargo test --release --test bindings`, which also checks that the
 * committed file matches this header when libclang is available), and
 * kernels/layout_check.c, compiled by build.rs with the C compiler, reports
 * sizeof/offsetof so tests assert the layout without libclang.
 * Fixed-width types only, no pointers. Lattice units throughout. */
#ifndef PSC_LBM_PARAMS_H
#define PSC_LBM_PARAMS_H

#include <stdint.h>

#define PSC_SLOTS 2 /* particles that can share one cell */

#define COLLISION_BGK 0
#define COLLISION_TRT 1
#define BOUNDARY_X_PERIODIC 0
#define BOUNDARY_X_INLET_OUTLET 1
#define BOUNDARY_Y_PERIODIC 0
#define BOUNDARY_Y_WALLS 1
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
/* How a particle moves (particles::dem::Motion) */
#define MOTION_FREE 0
#define MOTION_FIXED 1
#define MOTION_PRESCRIBED 2
#define MOTION_ROTATING 3
/* One-way drag law of drag_force (case::DragLaw) */
#define DRAG_CONSTANT 0
#define DRAG_STOKES 1
#define DRAG_SCHILLER_NAUMANN 2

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

#endif
