/* Reports the C layout of the structs in params.h (size, then each field's
 * offset in declaration order) so that tests/bindings.rs can assert that the
 * Rust mirror in src/params.rs matches it byte for byte. Compiled by build.rs. */
#include <stddef.h>
#include "params.h"

#define PUT(expr) do { if (k < cap) out[k] = (size_t)(expr); k++; } while (0)

size_t psc_layout_lbm_params(size_t *out, size_t cap) {
  size_t k = 0;
  PUT(sizeof(LbmParams));
  PUT(offsetof(LbmParams, nx));
  PUT(offsetof(LbmParams, ny));
  PUT(offsetof(LbmParams, collision));
  PUT(offsetof(LbmParams, boundary_x));
  PUT(offsetof(LbmParams, boundary_y));
  PUT(offsetof(LbmParams, inlet_profile));
  PUT(offsetof(LbmParams, psc_weight));
  PUT(offsetof(LbmParams, write_macro));
  PUT(offsetof(LbmParams, slip_bottom));
  PUT(offsetof(LbmParams, slip_top));
  PUT(offsetof(LbmParams, psc_operator));
  PUT(offsetof(LbmParams, absorb_cells));
  PUT(offsetof(LbmParams, nz));
  PUT(offsetof(LbmParams, boundary_z));
  PUT(offsetof(LbmParams, omega_plus));
  PUT(offsetof(LbmParams, omega_minus));
  PUT(offsetof(LbmParams, tau));
  PUT(offsetof(LbmParams, force_x));
  PUT(offsetof(LbmParams, force_y));
  PUT(offsetof(LbmParams, u_inlet));
  PUT(offsetof(LbmParams, rho_outlet));
  PUT(offsetof(LbmParams, u_wall_bottom));
  PUT(offsetof(LbmParams, u_wall_top));
  PUT(offsetof(LbmParams, absorb_strength));
  PUT(offsetof(LbmParams, absorb_drho_dx));
  PUT(offsetof(LbmParams, force_z));
  return k;
}

size_t psc_layout_particle_state(size_t *out, size_t cap) {
  size_t k = 0;
  PUT(sizeof(ParticleState));
  PUT(offsetof(ParticleState, x));
  PUT(offsetof(ParticleState, y));
  PUT(offsetof(ParticleState, vx));
  PUT(offsetof(ParticleState, vy));
  PUT(offsetof(ParticleState, omega));
  PUT(offsetof(ParticleState, radius));
  return k;
}

size_t psc_layout_sphere_state(size_t *out, size_t cap) {
  size_t k = 0;
  PUT(sizeof(SphereState));
  PUT(offsetof(SphereState, x));
  PUT(offsetof(SphereState, y));
  PUT(offsetof(SphereState, z));
  PUT(offsetof(SphereState, vx));
  PUT(offsetof(SphereState, vy));
  PUT(offsetof(SphereState, vz));
  PUT(offsetof(SphereState, omega_x));
  PUT(offsetof(SphereState, omega_y));
  PUT(offsetof(SphereState, omega_z));
  PUT(offsetof(SphereState, radius));
  return k;
}

size_t psc_layout_dem_args(size_t *out, size_t cap) {
  size_t k = 0;
  PUT(sizeof(DemArgs));
  PUT(offsetof(DemArgs, x));
  PUT(offsetof(DemArgs, state));
  PUT(offsetof(DemArgs, pi));
  PUT(offsetof(DemArgs, hist));
  PUT(offsetof(DemArgs, bar));
  PUT(offsetof(DemArgs, nx));
  PUT(offsetof(DemArgs, uw1));
  PUT(offsetof(DemArgs, n));
  PUT(offsetof(DemArgs, buoyancy));
  return k;
}

size_t psc_layout_dem3_args(size_t *out, size_t cap) {
  size_t k = 0;
  PUT(sizeof(Dem3Args));
  PUT(offsetof(Dem3Args, x));
  PUT(offsetof(Dem3Args, state));
  PUT(offsetof(Dem3Args, pi));
  PUT(offsetof(Dem3Args, hist));
  PUT(offsetof(Dem3Args, ctl));
  PUT(offsetof(Dem3Args, pending));
  PUT(offsetof(Dem3Args, bar));
  PUT(offsetof(Dem3Args, len));
  PUT(offsetof(Dem3Args, skin));
  PUT(offsetof(Dem3Args, g));
  PUT(offsetof(Dem3Args, uw1));
  PUT(offsetof(Dem3Args, n));
  PUT(offsetof(Dem3Args, buoyancy));
  PUT(offsetof(Dem3Args, nb));
  PUT(offsetof(Dem3Args, periodic));
  return k;
}

size_t psc_layout_drag_args(size_t *out, size_t cap) {
  size_t k = 0;
  PUT(sizeof(DragArgs));
  PUT(offsetof(DragArgs, u));
  PUT(offsetof(DragArgs, rho));
  PUT(offsetof(DragArgs, x));
  PUT(offsetof(DragArgs, v));
  PUT(offsetof(DragArgs, rad));
  PUT(offsetof(DragArgs, force));
  PUT(offsetof(DragArgs, torque));
  PUT(offsetof(DragArgs, cd));
  PUT(offsetof(DragArgs, nu));
  PUT(offsetof(DragArgs, nx));
  PUT(offsetof(DragArgs, ny));
  PUT(offsetof(DragArgs, np));
  PUT(offsetof(DragArgs, nz));
  PUT(offsetof(DragArgs, periodic));
  PUT(offsetof(DragArgs, law));
  PUT(offsetof(DragArgs, periodic_y));
  PUT(offsetof(DragArgs, periodic_z));
  return k;
}

size_t psc_layout_psc_args(size_t *out, size_t cap) {
  size_t k = 0;
  PUT(sizeof(PscArgs));
  PUT(offsetof(PscArgs, state));
  PUT(offsetof(PscArgs, sphere));
  PUT(offsetof(PscArgs, bbox));
  PUT(offsetof(PscArgs, raw_count));
  PUT(offsetof(PscArgs, raw_pid));
  PUT(offsetof(PscArgs, raw_eps));
  PUT(offsetof(PscArgs, ovf_n));
  PUT(offsetof(PscArgs, ovf_cell));
  PUT(offsetof(PscArgs, ovf_pid));
  PUT(offsetof(PscArgs, ovf_eps));
  PUT(offsetof(PscArgs, count));
  PUT(offsetof(PscArgs, pid));
  PUT(offsetof(PscArgs, eps));
  PUT(offsetof(PscArgs, slot_force));
  PUT(offsetof(PscArgs, force));
  PUT(offsetof(PscArgs, torque));
  PUT(offsetof(PscArgs, covered));
  PUT(offsetof(PscArgs, poly));
  PUT(offsetof(PscArgs, poly_inner));
  PUT(offsetof(PscArgs, np));
  PUT(offsetof(PscArgs, nx));
  PUT(offsetof(PscArgs, ny));
  PUT(offsetof(PscArgs, nz));
  PUT(offsetof(PscArgs, periodic));
  PUT(offsetof(PscArgs, periodic_y));
  PUT(offsetof(PscArgs, periodic_z));
  PUT(offsetof(PscArgs, method));
  PUT(offsetof(PscArgs, method_arg));
  PUT(offsetof(PscArgs, ovf_cap));
  PUT(offsetof(PscArgs, list_covered));
  return k;
}
