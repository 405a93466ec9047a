/* The kernels (kernels/fluid.cu, psc.cu, dem.cu, drag.cu) compiled for the CPU by
 * the C++ compiler (build.rs), launched serially (shim.h): the host launcher of
 * the CUDA engine (src/cuda/launch.rs `Host`), which runs the engine's own launch
 * sequence without a GPU (tests/host_parity.rs). One entry, host_launch, takes a
 * kernel by number (kernels/params.h KERNEL_*) and its parameters as the driver's
 * cuLaunchKernel does (one pointer per parameter). The fluid kernels and the drag
 * run over the launch's own grid and blocks; the kernels that call __syncthreads
 * get one thread per block (where the barrier is a no-op), and the DEM one block
 * of one thread (dem_step unstaged, or dem_step_grid as a grid of one, whose
 * barrier then passes at once). */
#include "shim.h"

#include "../fluid.cu"
#include "../fluid3.cu"
#include "../psc.cu"
#include "../psc3.cu"
#include "../dem.cu"
#include "../dem3.cu"
#include "../drag.cu"

/* parameter i of the launch, of type T */
#define A(i, T) (*static_cast<T *>(params[i]))
/* a kernel of the lattice precision: its _f32 or _f64 form with T float or double */
#define TYPED(CALL)      \
  if (f64) {             \
    typedef double T;    \
    (void)sizeof(T);     \
    CALL(f64)            \
  } else {               \
    typedef float T;     \
    (void)sizeof(T);     \
    CALL(f32)            \
  }

#define RUN_STREAM_COLLIDE(S) \
  launch(g, b, stream_collide_##S, A(0, LbmParams), A(1, const T *), A(2, T *), A(3, T *), A(4, T *));
#define RUN_STREAM_COLLIDE_WIDE(S) \
  launch(g, b, stream_collide_wide_##S, A(0, LbmParams), A(1, const T *), A(2, T *), A(3, T *), A(4, T *));
#define RUN_STREAM_COLLIDE_CS(S) \
  launch(g, b, stream_collide_cs_##S, A(0, LbmParams), A(1, const T *), A(2, T *), A(3, T *), A(4, T *));
#define RUN_STREAM_COLLIDE_WIDE_CS(S)                                                                           \
  launch(g, b, stream_collide_wide_cs_##S, A(0, LbmParams), A(1, const T *), A(2, T *), A(3, T *), \
         A(4, T *));
#define RUN_CHECK_STABILITY(S)                                                                               \
  launch(g, b, check_stability_##S, A(0, const T *), A(1, const T *), A(2, uint64_t), A(3, double), \
         A(4, double), A(5, unsigned long long *), A(6, uint32_t));
#define RUN_SAMPLE_MACRO(S)                                                                                   \
  launch(g, b, sample_macro_##S, A(0, const T *), A(1, const T *), A(2, const uint64_t *), A(3, uint64_t), \
         A(4, double *), A(5, uint32_t));
#define RUN_FILL_EQUILIBRIUM(S) launch(g, b, fill_equilibrium_##S, A(0, LbmParams), A(1, T *));
#define RUN_ABSORB(S) launch(g, b, absorb_##S, A(0, LbmParams), A(1, T *));
#define RUN_MAP_SOLID_FRACTION(S) launch(g, one, map_solid_fraction_##S, A(0, PscArgs));
#define RUN_PSC_FINALIZE(S) launch(g, one, psc_finalize_##S, A(0, PscArgs));
#define RUN_PSC_FINALIZE_CELLS(S) launch(g, one, psc_finalize_cells_##S, A(0, PscArgs));
#define RUN_PSC_COLLIDE(S) launch(g, one, psc_collide_##S, A(0, LbmParams), A(1, const T *), A(2, T *), A(3, PscArgs));
#define RUN_PSC_COLLIDE_CELLS(S) \
  launch(g, b, psc_collide_cells_##S, A(0, LbmParams), A(1, const T *), A(2, T *), A(3, PscArgs));
#define RUN_STREAM_COLLIDE_PSC(S)                                                                             \
  launch(g, b, stream_collide_psc_##S, A(0, LbmParams), A(1, const T *), A(2, T *), A(3, T *), A(4, T *), \
         A(5, PscArgs));
#define RUN_REDUCE_PARTICLE_FORCES(S) launch(g, one, reduce_particle_forces_##S, A(0, PscArgs));
#define RUN_DRAG_FORCE(S) launch(g, b, drag_force_##S, A(0, DragArgs));
#define RUN_DRAG_FORCE3(S) launch(g, b, drag_force3_##S, A(0, DragArgs));
#define RUN_MAP_SOLID_FRACTION3(S) launch(g, one, map_solid_fraction3_##S, A(0, PscArgs));
#define RUN_PSC_COLLIDE3(S) \
  launch(g, b, psc_collide3_##S, A(0, LbmParams), A(1, const T *), A(2, T *), A(3, const T *), A(4, PscArgs));
#define RUN_REDUCE_PARTICLE_FORCES3(S) launch(g, one, reduce_particle_forces3_##S, A(0, PscArgs));
#define RUN_STREAM_COLLIDE3_PSC(S)                                                                              \
  launch(g, b, stream_collide3_psc_##S, A(0, LbmParams), A(1, const T *), A(2, T *), A(3, T *), A(4, T *), \
         A(5, const T *), A(6, PscArgs));
#define RUN_STREAM_COLLIDE3(S) \
  launch(g, b, stream_collide3_##S, A(0, LbmParams), A(1, const T *), A(2, T *), A(3, T *), A(4, T *), A(5, const T *));

extern "C" int host_launch(int id, int f64, const unsigned *grid, const unsigned *block, void **params) {
  const uint3 g = dim(grid[0], grid[1], grid[2]);
  const uint3 b = dim(block[0], block[1], block[2]);
  const uint3 one = dim(1);
  switch (id) {
    case KERNEL_STREAM_COLLIDE: TYPED(RUN_STREAM_COLLIDE) break;
    case KERNEL_STREAM_COLLIDE_WIDE: TYPED(RUN_STREAM_COLLIDE_WIDE) break;
    case KERNEL_STREAM_COLLIDE_CS: TYPED(RUN_STREAM_COLLIDE_CS) break;
    case KERNEL_STREAM_COLLIDE_WIDE_CS: TYPED(RUN_STREAM_COLLIDE_WIDE_CS) break;
    case KERNEL_CHECK_STABILITY: TYPED(RUN_CHECK_STABILITY) break;
    case KERNEL_SAMPLE_MACRO: TYPED(RUN_SAMPLE_MACRO) break;
    case KERNEL_FILL_EQUILIBRIUM: TYPED(RUN_FILL_EQUILIBRIUM) break;
    case KERNEL_ABSORB: TYPED(RUN_ABSORB) break;
    case KERNEL_PSC_CLEAR: launch(g, one, psc_clear, A(0, PscArgs)); break;
    case KERNEL_MAP_SOLID_FRACTION: TYPED(RUN_MAP_SOLID_FRACTION) break;
    case KERNEL_PSC_FINALIZE: TYPED(RUN_PSC_FINALIZE) break;
    case KERNEL_PSC_COLLIDE: TYPED(RUN_PSC_COLLIDE) break;
    case KERNEL_STREAM_COLLIDE_PSC: TYPED(RUN_STREAM_COLLIDE_PSC) break;
    case KERNEL_REDUCE_PARTICLE_FORCES: TYPED(RUN_REDUCE_PARTICLE_FORCES) break;
    /* unstaged (the host has no dynamic shared memory), whatever the launch asked */
    case KERNEL_DEM_STEP: launch(one, one, dem_step, A(0, DemArgs), 0); break;
    case KERNEL_DEM_STEP_GRID: launch(one, one, dem_step_grid, A(0, DemArgs)); break;
    case KERNEL_DRAG_FORCE: TYPED(RUN_DRAG_FORCE) break;
    case KERNEL_STREAM_COLLIDE3: TYPED(RUN_STREAM_COLLIDE3) break;
    case KERNEL_MAP_SOLID_FRACTION3: TYPED(RUN_MAP_SOLID_FRACTION3) break;
    case KERNEL_PSC_COLLIDE3: TYPED(RUN_PSC_COLLIDE3) break;
    case KERNEL_REDUCE_PARTICLE_FORCES3: TYPED(RUN_REDUCE_PARTICLE_FORCES3) break;
    case KERNEL_DEM3_STEP: launch(one, one, dem3_step, A(0, Dem3Args)); break;
    case KERNEL_DEM3_STEP_GRID: launch(one, one, dem3_step_grid, A(0, Dem3Args)); break;
    case KERNEL_DRAG_FORCE3: TYPED(RUN_DRAG_FORCE3) break;
    case KERNEL_STREAM_COLLIDE3_PSC: TYPED(RUN_STREAM_COLLIDE3_PSC) break;
    case KERNEL_PSC_FINALIZE_CELLS: TYPED(RUN_PSC_FINALIZE_CELLS) break;
    case KERNEL_PSC_COLLIDE_CELLS: TYPED(RUN_PSC_COLLIDE_CELLS) break;
    default: return -1;
  }
  return 0;
}
