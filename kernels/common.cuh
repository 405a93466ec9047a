/* D2Q9 constants and small device helpers shared by the kernels.
 * Numbering and conventions: docs/DESIGN.md. Everything is written so that, in
 * double precision, the operations and their order mirror the CPU reference
 * (src/cpu/fluid.rs, src/cpu/psc.rs): parity tests compare the two. */
#ifndef PSC_LBM_COMMON_CUH
#define PSC_LBM_COMMON_CUH

#ifdef __CUDACC_RTC__
/* NVRTC: no math.h (params.h defines the integer types) */
#define M_PI 3.14159265358979323846
#define INFINITY __int_as_float(0x7f800000)
#else
#include <stdint.h>
#endif
#include "params.h"

#define Q 9

/* Compile-time lattice tables as functions, so that unrolled loops fold them. */
__host__ __device__ constexpr int CX(int i) {
  return (i == 1 || i == 5 || i == 8) ? 1 : ((i == 3 || i == 6 || i == 7) ? -1 : 0);
}
__host__ __device__ constexpr int CY(int i) {
  return (i == 2 || i == 5 || i == 6) ? 1 : ((i == 4 || i == 7 || i == 8) ? -1 : 0);
}
/* The direction mirrored in y, (c_x, -c_y): specular reflection at a free-slip wall. */
__host__ __device__ constexpr int MIRROR_Y(int i) {
  return i == 2 ? 4 : (i == 4 ? 2 : (i == 5 ? 8 : (i == 8 ? 5 : (i == 6 ? 7 : (i == 7 ? 6 : i)))));
}
__host__ __device__ constexpr int OPP(int i) {
  return i == 0 ? 0 : (i == 1 ? 3 : (i == 2 ? 4 : (i == 3 ? 1 : (i == 4 ? 2 : (i == 5 ? 7 : (i == 6 ? 8 : (i == 7 ? 5 : 6)))))));
}
template <typename T>
__host__ __device__ constexpr T W(int i) {
  return i == 0 ? T(4.0 / 9.0) : (i <= 4 ? T(1.0 / 9.0) : T(1.0 / 36.0));
}

/* Stored form. In f32 the device stores h_i = f_i - w_i ("zero-centred"
 * populations; Skordos 1993, Lehmann et al. 2022): at rest h is zero, so f32 keeps
 * its digits for the small deviations that carry the flow instead of spending them
 * on w_i (in f, a density change under one unit in the last place of f_0 is lost:
 * docs/VALIDATION.md, "Precision"). In f64 the device stores f itself, with
 * the CPU reference's operations, so that f64 runs and their checkpoints (which
 * hold f) round-trip bit for bit. The host sees f: cuda::store and cuda::unstore
 * convert. Every formula below is written for both forms, chosen at compile time. */
template <typename T>
__host__ __device__ constexpr bool centred() {
  return false;
}
template <>
__host__ __device__ constexpr bool centred<float>() {
  return true;
}

/* Second-order equilibrium in the stored form: crate::lattice::feq, minus w_i when
 * centred, from drho = rho - 1 (kept apart so that it is not rounded against 1). */
template <typename T>
__device__ __forceinline__ T seq(int i, T drho, T rho, T ux, T uy) {
  const T cu = T(CX(i)) * ux + T(CY(i)) * uy;
  if (centred<T>()) return W<T>(i) * (drho + rho * (T(3) * cu + T(4.5) * cu * cu - T(1.5) * (ux * ux + uy * uy)));
  return W<T>(i) * rho * (T(1) + T(3) * cu + T(4.5) * cu * cu - T(1.5) * (ux * ux + uy * uy));
}

/* Programmatic dependent launch (sm_90 and later; CudaOptions::pdl): the
 * next kernel of the stream, launched with programmatic stream serialization,
 * may be scheduled once every block of this one has started, onto the
 * multiprocessors this one's tail leaves free; each kernel waits here, before
 * its first load, until the previous one has completed and its stores are
 * visible. Launched without the attribute, the wait returns at once. No-op
 * below sm_90 and on the host. */
__device__ __forceinline__ void grid_dependency() {
#if defined(__CUDA_ARCH__) && __CUDA_ARCH__ >= 900
  asm volatile("griddepcontrol.launch_dependents;" ::: "memory");
  asm volatile("griddepcontrol.wait;" ::: "memory");
#endif
}

/* The lattice parameters converted once to the working precision. */
template <typename T>
struct Lp {
  int nx, ny;
  bool io, walls, slip_b, slip_t, parabolic, write_macro, force;
  T wp, wm, fx, fy, u_inlet, rho_outlet, ub, ut;
  __device__ __forceinline__ explicit Lp(const LbmParams &p)
      : nx(p.nx), ny(p.ny), io(p.boundary_x == BOUNDARY_X_INLET_OUTLET),
        walls(p.boundary_y == BOUNDARY_Y_WALLS), slip_b(p.slip_bottom != 0), slip_t(p.slip_top != 0),
        parabolic(p.inlet_profile == INLET_PARABOLIC),
        write_macro(p.write_macro != 0), force(p.force_x != 0.0 || p.force_y != 0.0),
        wp(T(p.omega_plus)), wm(T(p.omega_minus)), fx(T(p.force_x)), fy(T(p.force_y)),
        u_inlet(T(p.u_inlet)), rho_outlet(T(p.rho_outlet)), ub(T(p.u_wall_bottom)),
        ut(T(p.u_wall_top)) {}
};

#endif
