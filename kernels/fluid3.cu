/* The 3D lattice: the fused pull stream-collide step of D3Q19, `stream_collide3`
 * (CPU twin: cpu::fluid3::stream_collide3, whose operations and their order it
 * repeats, so that f64 follows the CPU to round-off).
 * Layout: f[i * n + cell], cell = (z * ny + y) * nx + x, n = nx ny nz, f holds
 * post-collision values in the stored form of common.cuh (f* - w in f32, f* in
 * f64). Numbering of the 19 velocities: crate::lattice3 (rest, then the faces
 * and the edges in pairs of opposite velocities, OPP3(i) = i + 1 for odd i).
 *
 * Boundaries: x periodic, or a Zou-He velocity inlet (x = 0, the profile
 * `inlet`) and pressure outlet (x = nx - 1); y periodic or half-way bounce-back walls moving in x
 * (u_wall_bottom, u_wall_top); z periodic or walls at rest. A population whose
 * source lies beyond a wall (in y, z or both) is the node's own opposite one,
 * plus 6 w_i c_ix u_w when the wall it crosses in y moves. BGK or TRT with the
 * Guo source. One thread per cell: threads along x, the grid's y and z the
 * lattice's rows (each below 65536). Cells away from the six faces take a
 * branch-free pull of 19 shifted loads, the others the general pull; indices
 * are 32-bit while 19 n < 2^32 (unsigned arithmetic, exact modulo 2^32, since
 * every source index is in range), else 64-bit. */
#include "common.cuh"

#define Q3 19

__host__ __device__ constexpr int CX3(int i) {
  return (i == 1 || i == 7 || i == 9 || i == 11 || i == 13) ? 1
         : (i == 2 || i == 8 || i == 10 || i == 12 || i == 14) ? -1
                                                                : 0;
}
__host__ __device__ constexpr int CY3(int i) {
  return (i == 3 || i == 7 || i == 10 || i == 15 || i == 17) ? 1
         : (i == 4 || i == 8 || i == 9 || i == 16 || i == 18) ? -1
                                                               : 0;
}
__host__ __device__ constexpr int CZ3(int i) {
  return (i == 5 || i == 11 || i == 14 || i == 15 || i == 18) ? 1
         : (i == 6 || i == 12 || i == 13 || i == 16 || i == 17) ? -1
                                                                 : 0;
}
__host__ __device__ constexpr int OPP3(int i) { return i == 0 ? 0 : (i % 2 == 1 ? i + 1 : i - 1); }
template <typename T>
__host__ __device__ constexpr T W3(int i) {
  return i == 0 ? T(1.0 / 3.0) : (i <= 6 ? T(1.0 / 18.0) : T(1.0 / 36.0));
}

/* Zou & He (1997) velocity inlet on the west side with u = (ux, 0, 0), in the
 * D3Q19 form of Hecht & Harting (J. Stat. Mech. 2010, P01018):
 * cpu::fluid3::zou_he_inlet3. The unknown east-going populations (1, 7, 9, 11,
 * 13) are their opposites plus rho ux / 3 or / 6, less the transverse
 * corrections N_y, N_z (half the y and z momentum of the populations with
 * c_x = 0), which make uy = uz = 0. Centred (f32): on h = f - w, as in 2D, since
 * the known populations' weights sum to 1 and the w_i cancel in the rest. */
template <typename T>
__device__ __forceinline__ void zou_he_inlet3(T f[Q3], T ux) {
  const T zero = f[0] + f[3] + f[4] + f[5] + f[6] + f[15] + f[16] + f[17] + f[18];
  const T known = zero + T(2) * (f[2] + f[8] + f[10] + f[12] + f[14]);
  const T rho = (centred<T>() ? T(1) + known : known) / (T(1) - ux);
  const T ru = rho * ux;
  const T ny = T(0.5) * (f[3] - f[4] + f[15] - f[16] + f[17] - f[18]);
  const T nz = T(0.5) * (f[5] - f[6] + f[15] - f[16] - f[17] + f[18]);
  f[1] = f[2] + ru / T(3);
  f[7] = f[8] + ru / T(6) - ny;
  f[9] = f[10] + ru / T(6) + ny;
  f[11] = f[12] + ru / T(6) - nz;
  f[13] = f[14] + ru / T(6) + nz;
}

/* Zou & He pressure outlet on the east side with density rho and uy = uz = 0:
 * cpu::fluid3::zou_he_outlet3; the unknown west-going populations (2, 8, 10,
 * 12, 14) as at the inlet. */
template <typename T>
__device__ __forceinline__ void zou_he_outlet3(T f[Q3], T rho) {
  const T zero = f[0] + f[3] + f[4] + f[5] + f[6] + f[15] + f[16] + f[17] + f[18];
  const T known = zero + T(2) * (f[1] + f[7] + f[9] + f[11] + f[13]);
  const T ux = centred<T>() ? ((T(1) - rho) + known) / rho : T(-1) + known / rho;
  const T ru = rho * ux;
  const T ny = T(0.5) * (f[3] - f[4] + f[15] - f[16] + f[17] - f[18]);
  const T nz = T(0.5) * (f[5] - f[6] + f[15] - f[16] - f[17] + f[18]);
  f[2] = f[1] - ru / T(3);
  f[8] = f[7] - ru / T(6) + ny;
  f[10] = f[9] - ru / T(6) - ny;
  f[12] = f[11] - ru / T(6) + nz;
  f[14] = f[13] - ru / T(6) - nz;
}

/* The general pull of node (x, y, z): periodic wraps, the walls, and with an
 * inlet and outlet, a placeholder (the node's own opposite population) for each
 * population from beyond x, then the Zou-He step of the end columns; `inlet`
 * holds u_x(y, z) of the inlet (row z ny + y). */
template <typename T, typename I>
__device__ __forceinline__ void pull3_node(const LbmParams &p, const T *__restrict__ f, const T *__restrict__ inlet,
                                           I n, I cell, int x, int y, int z, T fi[Q3]) {
  const int nx = p.nx, ny = p.ny, nz = p.nz > 1 ? p.nz : 1;
  const bool walls_y = p.boundary_y == BOUNDARY_Y_WALLS, walls_z = p.boundary_z == BOUNDARY_Z_WALLS;
  const bool io = p.boundary_x == BOUNDARY_X_INLET_OUTLET;
  const T ub = T(p.u_wall_bottom), ut = T(p.u_wall_top);
#pragma unroll
  for (int i = 0; i < Q3; i++) {
    const int ys = y - CY3(i), zs = z - CZ3(i);
    const bool out_y = ys < 0 || ys >= ny, out_z = zs < 0 || zs >= nz;
    int xs = x - CX3(i);
    if ((out_y && walls_y) || (out_z && walls_z)) {
      const T uw = !(out_y && walls_y) ? T(0) : (ys < 0 ? ub : ut);
      fi[i] = f[I(OPP3(i)) * n + cell] + T(6) * W3<T>(i) * T(CX3(i)) * uw;
    } else if (io && (xs < 0 || xs >= nx)) {
      fi[i] = f[I(OPP3(i)) * n + cell]; /* placeholder, Zou-He below */
    } else {
      xs = xs < 0 ? xs + nx : (xs >= nx ? xs - nx : xs);
      const int yw = ys < 0 ? ys + ny : (ys >= ny ? ys - ny : ys);
      const int zw = zs < 0 ? zs + nz : (zs >= nz ? zs - nz : zs);
      fi[i] = f[I(i) * n + (I(zw) * I(ny) + I(yw)) * I(nx) + I(xs)];
    }
  }
  if (io) {
    if (x == 0)
      zou_he_inlet3(fi, inlet[z * ny + y]);
    else if (x == nx - 1)
      zou_he_outlet3(fi, T(p.rho_outlet));
  }
}

/* The moments of one node, in cpu::fluid3::macroscopic3's order (centred: the
 * sum is drho), with half the body force in the momentum (Guo). */
template <typename T>
__device__ __forceinline__ void macroscopic3(const LbmParams &p, const T fi[Q3], T &drho, T &rho, T &ux, T &uy,
                                             T &uz) {
  T sum = T(0);
#pragma unroll
  for (int i = 0; i < Q3; i++) sum += fi[i];
  drho = centred<T>() ? sum : sum - T(1);
  rho = centred<T>() ? T(1) + sum : sum;
  T jx = T(0.5) * T(p.force_x), jy = T(0.5) * T(p.force_y), jz = T(0.5) * T(p.force_z);
#pragma unroll
  for (int i = 1; i < Q3; i++) {
    jx += T(CX3(i)) * fi[i];
    jy += T(CY3(i)) * fi[i];
    jz += T(CZ3(i)) * fi[i];
  }
  const T inv = T(1) / rho;
  ux = jx * inv;
  uy = jy * inv;
  uz = jz * inv;
}

/* The equilibrium of velocity i in the stored form (centred: f_eq - w_i), in
 * lattice3::feq3's order. */
template <typename T>
__device__ __forceinline__ T feq3(int i, T drho, T rho, T ux, T uy, T uz) {
  const T cu = T(CX3(i)) * ux + T(CY3(i)) * uy + T(CZ3(i)) * uz;
  const T usq = ux * ux + uy * uy + uz * uz;
  if (centred<T>()) return W3<T>(i) * (drho + rho * (T(3) * cu + T(4.5) * cu * cu - T(1.5) * usq));
  return W3<T>(i) * rho * (T(1) + T(3) * cu + T(4.5) * cu * cu - T(1.5) * usq);
}

/* The collision of one node (cpu::fluid3::collide3): TRT, or BGK with equal
 * rates, with the Guo source split between them. */
template <typename T>
__device__ __forceinline__ void collide3(const LbmParams &p, const T fi[Q3], T drho, T rho, T ux, T uy, T uz,
                                         T post[Q3]) {
  const T fx = T(p.force_x), fy = T(p.force_y), fz = T(p.force_z);
  const T wp = T(p.omega_plus), wm = T(p.omega_minus);
  const T sp = T(1) - T(0.5) * wp, sm = T(1) - T(0.5) * wm;
  const T usq = T(1.5) * (ux * ux + uy * uy + uz * uz);
  const T uf = T(3) * (ux * fx + uy * fy + uz * fz);
  const T feq0 = centred<T>() ? W3<T>(0) * (drho - rho * usq) : W3<T>(0) * rho * (T(1) - usq);
  post[0] = fi[0] - wp * (fi[0] - feq0) + sp * W3<T>(0) * (-uf);
#pragma unroll
  for (int i = 1; i < Q3; i += 2) {
    const int j = i + 1;
    const T cu = T(CX3(i)) * ux + T(CY3(i)) * uy + T(CZ3(i)) * uz;
    const T cf = T(CX3(i)) * fx + T(CY3(i)) * fy + T(CZ3(i)) * fz;
    const T w = W3<T>(i);
    const T wr = w * rho;
    const T eqp = centred<T>() ? w * (drho + rho * (T(4.5) * cu * cu - usq)) : wr * (T(1) + T(4.5) * cu * cu - usq);
    const T eqm = wr * T(3) * cu;
    const T fp = T(0.5) * (fi[i] + fi[j]);
    const T fm = T(0.5) * (fi[i] - fi[j]);
    const T sym = -wp * (fp - eqp) + sp * w * (T(9) * cu * cf - uf);
    const T asym = -wm * (fm - eqm) + sm * w * T(3) * cf;
    post[i] = fi[i] + sym + asym;
    post[j] = fi[j] + sym - asym;
  }
}

template <typename T, typename I>
__device__ __forceinline__ void stream_collide3_cell(const LbmParams &p, const T *__restrict__ f, T *__restrict__ g,
                                                     T *__restrict__ rho_out, T *__restrict__ u_out,
                                                     const T *__restrict__ inlet, int x, int y, int z) {
  const int nx = p.nx, ny = p.ny, nz = p.nz > 1 ? p.nz : 1;
  const I nxy = I(nx) * I(ny);
  const I n = nxy * I(nz);
  const I cell = (I(z) * I(ny) + I(y)) * I(nx) + I(x);
  T fi[Q3];
  if (x > 0 && x < nx - 1 && y > 0 && y < ny - 1 && z > 0 && z < nz - 1) {
#pragma unroll
    for (int i = 0; i < Q3; i++)
      fi[i] = __ldg(&f[I(i) * n + cell - I(CX3(i)) - I(CY3(i)) * I(nx) - I(CZ3(i)) * nxy]);
  } else {
    pull3_node<T, I>(p, f, inlet, n, cell, x, y, z, fi);
  }
  T drho, rho, ux, uy, uz;
  macroscopic3<T>(p, fi, drho, rho, ux, uy, uz);
  T post[Q3];
  collide3<T>(p, fi, drho, rho, ux, uy, uz, post);
#pragma unroll
  for (int i = 0; i < Q3; i++) g[I(i) * n + cell] = post[i];
  if (p.write_macro) {
    rho_out[cell] = rho;
    u_out[3 * cell] = ux;
    u_out[3 * cell + 1] = uy;
    u_out[3 * cell + 2] = uz;
  }
}

template <typename T>
__device__ __forceinline__ void stream_collide3_impl(const LbmParams &p, const T *__restrict__ f, T *__restrict__ g,
                                                     T *__restrict__ rho_out, T *__restrict__ u_out,
                                                     const T *__restrict__ inlet) {
  grid_dependency();
  const int nz = p.nz > 1 ? p.nz : 1;
  const int x = blockIdx.x * blockDim.x + threadIdx.x;
  const int y = blockIdx.y, z = blockIdx.z;
  if (x >= p.nx || y >= p.ny || z >= nz) return;
  if (uint64_t(Q3) * uint64_t(p.nx) * uint64_t(p.ny) * uint64_t(nz) <= uint64_t(0xffffffffu))
    stream_collide3_cell<T, uint32_t>(p, f, g, rho_out, u_out, inlet, x, y, z);
  else
    stream_collide3_cell<T, uint64_t>(p, f, g, rho_out, u_out, inlet, x, y, z);
}

extern "C" __global__ void __launch_bounds__(256)
    stream_collide3_f32(const LbmParams p, const float *__restrict__ f, float *__restrict__ g,
                        float *__restrict__ rho_out, float *__restrict__ u_out, const float *__restrict__ inlet) {
  stream_collide3_impl<float>(p, f, g, rho_out, u_out, inlet);
}
extern "C" __global__ void __launch_bounds__(256)
    stream_collide3_f64(const LbmParams p, const double *__restrict__ f, double *__restrict__ g,
                        double *__restrict__ rho_out, double *__restrict__ u_out, const double *__restrict__ inlet) {
  stream_collide3_impl<double>(p, f, g, rho_out, u_out, inlet);
}
