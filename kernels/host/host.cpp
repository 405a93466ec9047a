/* The kernels (kernels/fluid.cu, psc.cu, dem.cu, drag.cu) compiled for the CPU by
 * the C++ compiler (build.rs), launched serially (shim.h): the kernels' own source
 * checked against the CPU reference without a GPU (tests/host_kernels.rs, Rust
 * side src/cuda/host.rs). The DEM runs as a one-thread block (dem_step,
 * unstaged) or a one-block, one-thread grid (dem_step_grid, whose barrier then
 * passes at once). */
#include "shim.h"

#include "../fluid.cu"
#include "../psc.cu"
#include "../dem.cu"
#include "../drag.cu"

#define FLUID(SUF, T)                                                                                       \
  extern "C" void host_stream_collide_##SUF(const LbmParams *p, const T *f, T *g, T *rho, T *u) {          \
    launch(dim(1, unsigned(p->ny)), dim(unsigned(p->nx)), stream_collide_##SUF, *p, f, g, rho, u);         \
  }                                                                                                         \
  extern "C" void host_absorb_##SUF(const LbmParams *p, T *f) {                                            \
    launch(dim(1, unsigned(p->ny)), dim(unsigned(p->absorb_cells)), absorb_##SUF, *p, f);                  \
  }                                                                                                         \
  extern "C" void host_fill_equilibrium_##SUF(const LbmParams *p, T *f) {                                  \
    launch(dim(1), dim(1), fill_equilibrium_##SUF, *p, f);                                                  \
  }                                                                                                         \
  extern "C" unsigned long long host_check_stability_##SUF(const T *rho, const T *u, uint64_t n, double lo, \
                                                           double hi) {                                     \
    unsigned long long r = ~0ull;                                                                           \
    launch(dim(1), dim(1), check_stability_##SUF, rho, u, n, lo, hi, &r);                                   \
    return r;                                                                                               \
  }
FLUID(f32, float)
FLUID(f64, double)

/* one block of one thread per particle (the kernels loop over the box's cells) */
extern "C" void host_psc_clear(const PscArgs *a) { launch(dim(unsigned(a->np)), dim(1), psc_clear, *a); }
#define PSC(SUF, T)                                                                                        \
  extern "C" void host_map_solid_fraction_##SUF(const PscArgs *a) {                                        \
    launch(dim(unsigned(a->np)), dim(1), map_solid_fraction_##SUF, *a);                                    \
  }                                                                                                        \
  extern "C" void host_psc_finalize_##SUF(const PscArgs *a) {                                              \
    launch(dim(unsigned(a->np)), dim(1), psc_finalize_##SUF, *a);                                          \
  }                                                                                                        \
  extern "C" void host_psc_collide_##SUF(const LbmParams *p, const T *f, T *g, const PscArgs *a) {         \
    launch(dim(unsigned(a->np)), dim(1), psc_collide_##SUF, *p, f, g, *a);                                 \
  }                                                                                                        \
  extern "C" void host_stream_collide_psc_##SUF(const LbmParams *p, const T *f, T *g, T *rho, T *u,        \
                                                const PscArgs *a) {                                        \
    launch(dim(1, unsigned(p->ny)), dim(unsigned(p->nx)), stream_collide_psc_##SUF, *p, f, g, rho, u, *a); \
  }                                                                                                        \
  extern "C" void host_reduce_particle_forces_##SUF(const PscArgs *a) {                                    \
    launch(dim(unsigned(a->np)), dim(1), reduce_particle_forces_##SUF, *a);                                \
  }
PSC(f32, float)
PSC(f64, double)

extern "C" void host_dem_step(const DemArgs *a, int grid) {
  if (grid)
    launch(dim(1), dim(1), dem_step_grid, *a);
  else
    launch(dim(1), dim(1), dem_step, *a, 0);
}

#define HOST_DRAG(SUF, F) \
  extern "C" void host_drag_force_##SUF(const DragArgs *a) { launch(dim(unsigned(a->np)), dim(1), drag_force_##SUF, *a); }
HOST_DRAG(f32, float)
HOST_DRAG(f64, double)
