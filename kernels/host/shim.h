/* What the kernels use of CUDA, for a host C++ compile (kernels/host/host.cpp):
 * qualifiers become nothing, each launch runs its blocks and threads one after
 * the other on the calling thread (launch below), so a kernel that calls
 * __syncthreads is launched with ONE thread per block, where the barrier is a
 * no-op and shared memory is that thread's. Indices are thread_local: tests on
 * several threads launch at once. Not a CUDA emulator: no warps, no timing, no
 * FMA contraction (build.rs compiles with -ffp-contract=off), so f64 results
 * follow the CPU reference's operations exactly. */
#ifndef PSC_LBM_HOST_SHIM_H
#define PSC_LBM_HOST_SHIM_H

#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#define __global__
#define __device__
#define __host__
#define __forceinline__ inline
#define __noinline__
#define __launch_bounds__(...)
#define __restrict__ __restrict
#define __shared__ static thread_local

struct uint3 {
  unsigned x, y, z;
};
static thread_local uint3 threadIdx, blockIdx, blockDim, gridDim;

struct float2 {
  float x, y;
};
struct double2 {
  double x, y;
};
struct int4 {
  int x, y, z, w;
};
inline double2 make_double2(double x, double y) { return double2{x, y}; }
inline int4 make_int4(int x, int y, int z, int w) { return int4{x, y, z, w}; }

template <typename T>
inline T min(T a, T b) {
  return b < a ? b : a;
}
template <typename T>
inline T max(T a, T b) {
  return a < b ? b : a;
}
template <typename T>
inline T __ldg(const T *p) {
  return *p;
}
template <typename T>
inline void __stcs(T *p, T v) {
  *p = v;
}
inline void __syncthreads() {}
/* one thread a block on the host: a warp of one */
template <typename T>
inline T __shfl_xor_sync(unsigned, T v, int) {
  return v;
}
template <typename T>
inline T __shfl_down_sync(unsigned, T v, unsigned) {
  return v;
}
/* a warp of one: the predicate's bit 0 */
inline unsigned __ballot_sync(unsigned, int pred) { return pred ? 1u : 0u; }
inline int __popc(unsigned v) { return __builtin_popcount(v); }
inline void __threadfence() {}
inline long long __double_as_longlong(double d) {
  long long r;
  memcpy(&r, &d, sizeof r);
  return r;
}
inline double __longlong_as_double(long long l) {
  double r;
  memcpy(&r, &l, sizeof r);
  return r;
}
/* dem_step's staging buffer: none on the host, where it is launched unstaged */
#define DEM_DYNAMIC_SHARED(name) double *name = nullptr
template <typename T>
inline T atomicAdd(T *p, T v) {
  const T old = *p;
  *p = old + v;
  return old;
}
template <typename T>
inline T atomicMax(T *p, T v) {
  const T old = *p;
  if (old < v) *p = v;
  return old;
}
template <typename T>
inline T atomicMin(T *p, T v) {
  const T old = *p;
  if (v < old) *p = v;
  return old;
}

inline uint3 dim(unsigned x, unsigned y = 1, unsigned z = 1) { return uint3{x, y, z}; }

/* kernel<<<grid, block>>>(args...), serially */
template <typename K, typename... A>
void launch(uint3 grid, uint3 block, K kernel, A... args) {
  gridDim = grid;
  blockDim = block;
  for (unsigned bz = 0; bz < grid.z; bz++)
    for (unsigned by = 0; by < grid.y; by++)
      for (unsigned bx = 0; bx < grid.x; bx++) {
        blockIdx = uint3{bx, by, bz};
        for (unsigned tz = 0; tz < block.z; tz++)
          for (unsigned ty = 0; ty < block.y; ty++)
            for (unsigned tx = 0; tx < block.x; tx++) {
              threadIdx = uint3{tx, ty, tz};
              kernel(args...);
            }
      }
}

#endif
