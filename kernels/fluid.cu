/* Fluid kernels: the fused pull stream-collide step `stream_collide` (CPU twin:
 * cpu::fluid::stream_collide), the absorbing layer `absorb`, the stability scan `check_stability`, the probe
 * gather `sample_macro` and the equilibrium fill used by the benchmark.
 * Layout: f[i * n + cell], cell = y * nx + x, f holds post-collision values in
 * the stored form: f* - w in f32, f* in f64 (common.cuh; docs/DESIGN.md).
 *
 * One thread per cell, threads along x (coalesced), one row per block in y.
 * Cells away from the four sides take a branch-free pull; the side cells take the
 * general pull with the y boundary (periodic or half-way bounce-back with moving
 * walls) and the x boundary (periodic, or Zou-He inlet at x = 0 / outlet at
 * x = nx - 1, placeholders first, then the unknowns overwritten, corners included),
 * exactly as cpu::fluid::pull_with. Templated on the precision T (float default,
 * double for verification) and on the index type I (32-bit when 9 n < 2^32). */
#include "common.cuh"

/* Density, drho = rho - 1 and the Guo-shifted velocity, same association as
 * cpu::fluid::macroscopic. Centred (common.cuh): drho is the sum of h, and the w_i
 * cancel in j. */
template <typename T>
__device__ __forceinline__ void macroscopic(const Lp<T> &p, const T f[Q], T &drho, T &rho, T &ux, T &uy) {
  const T sum = ((f[0] + f[1]) + (f[2] + f[3])) + ((f[4] + f[5]) + (f[6] + f[7])) + f[8];
  drho = centred<T>() ? sum : sum - T(1);
  rho = centred<T>() ? T(1) + sum : sum;
  const T jx = (f[1] - f[3]) + (f[5] - f[6]) + (f[8] - f[7]);
  const T jy = (f[2] - f[4]) + (f[5] + f[6]) - (f[7] + f[8]);
  const T inv = T(1) / rho;
  ux = (jx + T(0.5) * p.fx) * inv;
  uy = (jy + T(0.5) * p.fy) * inv;
}

/* Collision increment in TRT form with the Guo source: cpu::fluid::collision_delta_with.
 * BGK is omega_minus == omega_plus. Centred: f holds h = f - w and the symmetric
 * equilibria are taken minus w (the antisymmetric parts do not see w). */
template <typename T, bool FORCE>
__device__ __forceinline__ void collision_delta(const Lp<T> &p, const T f[Q], T drho, T rho, T ux, T uy, T d[Q]) {
  const T fx = p.fx, fy = p.fy;
  const T wp = p.wp, wm = p.wm;
  const T sp = T(1) - T(0.5) * wp, sm = T(1) - T(0.5) * wm;
  const T usq = T(1.5) * (ux * ux + uy * uy);
  const T uf = T(3) * (ux * fx + uy * fy);
  const T feq0 = centred<T>() ? W<T>(0) * (drho - rho * usq) : W<T>(0) * rho * (T(1) - usq);
  d[0] = -wp * (f[0] - feq0);
  if (FORCE) d[0] += sp * W<T>(0) * (-uf);
#pragma unroll
  for (int k = 0; k < 4; k++) {
    const int i = k == 0 ? 1 : (k == 1 ? 2 : (k == 2 ? 5 : 6));
    const int j = OPP(i);
    /* c_i . u and c_i . F written out: multiplying by +-1 and adding 0 * u are
     * exact, so this equals the CPU's CX * ux + CY * uy. */
    const T cu = i == 1 ? ux : (i == 2 ? uy : (i == 5 ? ux + uy : -ux + uy));
    const T w = W<T>(i);
    const T wr = w * rho;
    const T eqp = centred<T>() ? w * (drho + rho * (T(4.5) * cu * cu - usq)) : wr * (T(1) + T(4.5) * cu * cu - usq);
    const T eqm = wr * T(3) * cu;
    const T fp = T(0.5) * (f[i] + f[j]);
    const T fm = T(0.5) * (f[i] - f[j]);
    T sym = -wp * (fp - eqp);
    T asym = -wm * (fm - eqm);
    if (FORCE) {
      const T cf = i == 1 ? fx : (i == 2 ? fy : (i == 5 ? fx + fy : -fx + fy));
      sym += sp * w * (T(9) * cu * cf - uf);
      asym += sm * w * T(3) * cf;
    }
    d[i] = sym + asym;
    d[j] = sym - asym;
  }
}

template <typename T>
__device__ __forceinline__ T inlet_velocity(const Lp<T> &p, int y) {
  if (p.parabolic) {
    const T h = T(p.ny);
    const T yc = T(y) + T(0.5);
    return p.u_inlet * T(4) * yc * (h - yc) / (h * h);
  }
  return p.u_inlet;
}

/* Zou & He (1997) velocity inlet, west side, u = (ux, 0): cpu::fluid::zou_he_inlet.
 * Centred, on h: the weights of the known populations sum to 1; the unknowns are
 * their opposites plus terms in rho u, in which the w_i cancel. */
template <typename T>
__device__ __forceinline__ void zou_he_inlet(T f[Q], T ux) {
  const T known = f[0] + f[2] + f[4] + T(2) * (f[3] + f[6] + f[7]);
  const T rho = (centred<T>() ? T(1) + known : known) / (T(1) - ux);
  const T ru = rho * ux;
  f[1] = f[3] + T(2.0 / 3.0) * ru;
  f[5] = f[7] - T(0.5) * (f[2] - f[4]) + ru / T(6);
  f[8] = f[6] + T(0.5) * (f[2] - f[4]) + ru / T(6);
}

/* Zou & He (1997) pressure outlet, east side, uy = 0: cpu::fluid::zou_he_outlet
 * (centred: on h, as the inlet). */
template <typename T>
__device__ __forceinline__ void zou_he_outlet(T f[Q], T rho) {
  const T known = f[0] + f[2] + f[4] + T(2) * (f[1] + f[5] + f[8]);
  const T ux = centred<T>() ? ((T(1) - rho) + known) / rho : T(-1) + known / rho;
  const T ru = rho * ux;
  f[3] = f[1] - T(2.0 / 3.0) * ru;
  f[7] = f[5] + T(0.5) * (f[2] - f[4]) - ru / T(6);
  f[6] = f[8] - T(0.5) * (f[2] - f[4]) - ru / T(6);
}

/* General pull of node (x, y) with both boundaries: cpu::fluid::pull_node. */
template <typename T, typename I>
__device__ __forceinline__ void pull_node(const Lp<T> &p, const T *__restrict__ f, int x, int y, T fi[Q]) {
  const int nx = p.nx, ny = p.ny;
  const I n = I(nx) * I(ny);
  const I cell = I(y) * I(nx) + I(x);
#pragma unroll
  for (int i = 0; i < Q; i++) {
    int ys = y - CY(i);
    const bool out_y = ys < 0 || ys >= ny;
    int plane = i;
    if (out_y && p.walls) {
      if (!(ys < 0 ? p.slip_b : p.slip_t)) {
        const T uw = ys < 0 ? p.ub : p.ut;
        fi[i] = __ldg(&f[I(OPP(i)) * n + cell]) + T(6) * W<T>(i) * T(CX(i)) * uw; /* half-way bounce-back */
        continue;
      }
      /* free-slip: the mirrored population leaving (x - c_x, y) towards the wall comes back */
      plane = MIRROR_Y(i);
      ys = y;
    } else if (out_y) {
      ys = ys < 0 ? ys + ny : ys - ny;
    }
    int xs = x - CX(i);
    if (xs < 0 || xs >= nx) {
      if (p.io) {
        fi[i] = __ldg(&f[I(OPP(i)) * n + cell]); /* placeholder, Zou-He below */
        continue;
      }
      xs = xs < 0 ? xs + nx : xs - nx;
    }
    fi[i] = __ldg(&f[I(plane) * n + I(ys) * I(nx) + I(xs)]);
  }
  if (p.io) {
    if (x == 0)
      zou_he_inlet(fi, inlet_velocity(p, y));
    else if (x == nx - 1)
      zou_he_outlet(fi, p.rho_outlet);
  }
}

/* Branch-free pull of an interior node (1 <= x < nx-1, 1 <= y < ny-1). */
template <typename T, typename I>
__device__ __forceinline__ void pull_bulk(const T *__restrict__ f, I n, I cell, I nx, T fi[Q]) {
  fi[0] = __ldg(&f[cell]);
  fi[1] = __ldg(&f[n + cell - 1]);
  fi[2] = __ldg(&f[I(2) * n + cell - nx]);
  fi[3] = __ldg(&f[I(3) * n + cell + 1]);
  fi[4] = __ldg(&f[I(4) * n + cell + nx]);
  fi[5] = __ldg(&f[I(5) * n + cell - nx - 1]);
  fi[6] = __ldg(&f[I(6) * n + cell - nx + 1]);
  fi[7] = __ldg(&f[I(7) * n + cell + nx + 1]);
  fi[8] = __ldg(&f[I(8) * n + cell + nx - 1]);
}

template <typename T, bool FORCE>
__device__ __forceinline__ void collide(const Lp<T> &p, T fi[Q], T &rho, T &ux, T &uy) {
  T drho;
  macroscopic(p, fi, drho, rho, ux, uy);
  T d[Q];
  collision_delta<T, FORCE>(p, fi, drho, rho, ux, uy, d);
#pragma unroll
  for (int i = 0; i < Q; i++) fi[i] += d[i];
}

template <typename T>
struct Vec2;
template <>
struct Vec2<float> {
  typedef float2 type;
};
template <>
struct Vec2<double> {
  typedef double2 type;
};

/* Store of a post-collision value: plain, or streaming (evict-first, `st.global.cs`:
 * f_next is not read again before the next step, which is a full lattice later). */
template <bool CS, typename T>
__device__ __forceinline__ void put(T *p, T v) {
  if (CS)
    __stcs(p, v);
  else
    *p = v;
}

template <typename T, typename I, bool FORCE, bool CS>
__device__ __forceinline__ void stream_collide_row(const Lp<T> &p, const T *__restrict__ f, T *__restrict__ g,
                                                   T *__restrict__ rho_out, T *__restrict__ u_out, int x, int y) {
  const int nx = p.nx, ny = p.ny;
  const I n = I(nx) * I(ny);
  const I cell = I(y) * I(nx) + I(x);
  T fi[Q];
  if (x > 0 && x < nx - 1 && y > 0 && y < ny - 1)
    pull_bulk<T, I>(f, n, cell, I(nx), fi);
  else
    pull_node<T, I>(p, f, x, y, fi);
  T rho, ux, uy;
  collide<T, FORCE>(p, fi, rho, ux, uy);
#pragma unroll
  for (int i = 0; i < Q; i++) put<CS>(&g[I(i) * n + cell], fi[i]);
  if (p.write_macro) {
    rho_out[cell] = rho;
    typename Vec2<T>::type v;
    v.x = ux;
    v.y = uy;
    reinterpret_cast<typename Vec2<T>::type *>(u_out)[cell] = v;
  }
}

template <typename T, typename I, bool CS>
__device__ __forceinline__ void stream_collide_impl(const LbmParams &prm, const T *__restrict__ f, T *__restrict__ g,
                                                    T *__restrict__ rho_out, T *__restrict__ u_out) {
  grid_dependency();
  const Lp<T> p(prm);
  const int x = blockIdx.x * blockDim.x + threadIdx.x;
  if (x >= p.nx) return;
  for (int y = blockIdx.y; y < p.ny; y += gridDim.y) {
    if (p.force)
      stream_collide_row<T, I, true, CS>(p, f, g, rho_out, u_out, x, y);
    else
      stream_collide_row<T, I, false, CS>(p, f, g, rho_out, u_out, x, y);
  }
}

/* Instantiations: precision, index width, store kind (_cs: streaming stores; the
 * benchmark compares the two, the engine uses STREAM_COLLIDE_CS_DEFAULT). */
#define STREAM_COLLIDE(NAME, T, I, CS)                                                                  \
  extern "C" __global__ void __launch_bounds__(256)                                                   \
      NAME(const LbmParams p, const T *__restrict__ f, T *__restrict__ g, T *__restrict__ rho_out,   \
           T *__restrict__ u_out) {                                                                   \
    stream_collide_impl<T, I, CS>(p, f, g, rho_out, u_out);                                           \
  }
STREAM_COLLIDE(stream_collide_f32, float, uint32_t, false)
STREAM_COLLIDE(stream_collide_f64, double, uint32_t, false)
STREAM_COLLIDE(stream_collide_wide_f32, float, uint64_t, false)
STREAM_COLLIDE(stream_collide_wide_f64, double, uint64_t, false)
STREAM_COLLIDE(stream_collide_cs_f32, float, uint32_t, true)
STREAM_COLLIDE(stream_collide_cs_f64, double, uint32_t, true)
STREAM_COLLIDE(stream_collide_wide_cs_f32, float, uint64_t, true)
STREAM_COLLIDE(stream_collide_wide_cs_f64, double, uint64_t, true)

/* The absorbing layer in front of the outlet, on the post-collision populations
 * of the last absorb_cells columns (cpu::fluid::absorb, same operations): each
 * cell's density and momentum relaxed at the rate sigma(x) towards the developed
 * channel's, f_i += sigma (feq_i(rho_r, u_r) - feq_i(rho, j / rho)), with
 * rho_r u_r = rho_in(y) u_in(y), rho_in(y) the density of the row's inlet node. One thread
 * per layer cell, threads along x, rows looped over by the blocks in y. */
template <typename T, typename I>
__device__ __forceinline__ void absorb_impl(const LbmParams &p, T *__restrict__ f) {
  const int w = p.absorb_cells, nx = p.nx, ny = p.ny;
  const int k = blockIdx.x * blockDim.x + threadIdx.x;
  if (k >= w) return;
  const int x = nx - w + k;
  const I n = I(nx) * I(ny);
  const double d = (double(x) - (double(nx) - 1.0 - double(w))) / double(w);
  const T sigma = T(p.absorb_strength * (d * d));
  /* reference density (absorb_density) and drho of it, kept apart from 1 in f32 */
  const double drr = p.absorb_drho_dx * (double(x) - (double(nx) - 1.0));
  const double rr = p.rho_outlet + drr;
  const Lp<double> lp(p);
  for (int y = blockIdx.y; y < ny; y += gridDim.y) {
    const I cell = I(y) * I(nx) + I(x);
    T fi[Q];
#pragma unroll
    for (int i = 0; i < Q; i++) fi[i] = f[I(i) * n + cell];
    T sum = fi[0];
#pragma unroll
    for (int i = 1; i < Q; i++) sum += fi[i];
    const T rho = centred<T>() ? T(1) + sum : sum;
    const T jx = fi[1] - fi[3] + fi[5] - fi[6] - fi[7] + fi[8];
    const T jy = fi[2] - fi[4] + fi[5] + fi[6] - fi[7] - fi[8];
    /* the momentum the inlet delivers: the density of this row's inlet node
     * (post-collision, this step; column 0 is outside the layer) times u_in(y) */
    const I c0 = I(y) * I(nx);
    T s0 = f[c0];
#pragma unroll
    for (int i = 1; i < Q; i++) s0 += f[I(i) * n + c0];
    const double rho_in = centred<T>() ? 1.0 + double(s0) : double(s0);
    const T jr = T(rho_in * inlet_velocity<double>(lp, y));
    /* feq_i(rho, j) = w_i (rho + 3 c.j + 4.5 (c.j)^2 / rho - 1.5 j.j / rho): the
     * reference's minus the node's; rho_r - rho from drho when centred */
    const T qr = T(1) / T(rr), q = T(1) / rho;
    const T dr = centred<T>() ? T((p.rho_outlet - 1.0) + drr) - sum : T(rr) - rho;
    const T djx = jr - jx, djy = -jy;
    const T de = jr * jr * qr - (jx * jx + jy * jy) * q;
#pragma unroll
    for (int i = 0; i < Q; i++) {
      const T cx = T(CX(i)), cy = T(CY(i));
      const T cr = cx * jr, cj = cx * jx + cy * jy;
      const T dq = cr * cr * qr - cj * cj * q;
      f[I(i) * n + cell] = fi[i] + sigma * W<T>(i) * (dr + T(3) * (cx * djx + cy * djy) + T(4.5) * dq - T(1.5) * de);
    }
  }
}
extern "C" __global__ void __launch_bounds__(256) absorb_f32(const LbmParams p, float *f) {
  grid_dependency();
  absorb_impl<float, uint64_t>(p, f);
}
extern "C" __global__ void __launch_bounds__(256) absorb_f64(const LbmParams p, double *f) {
  grid_dependency();
  absorb_impl<double, uint64_t>(p, f);
}

/* First (lowest-index) cell whose density is outside [lo, hi] or whose density or
 * velocity (`dims` components a cell: 2, or 3 on the 3D lattice) is not finite:
 * atomicMin on an integer, so the answer is deterministic. `result` must hold ~0
 * before the launch. CPU twin: cpu::first_unstable. */
template <typename T>
__device__ __forceinline__ void check_stability_impl(const T *__restrict__ rho, const T *__restrict__ u, uint64_t n,
                                                     double lo, double hi, unsigned long long *result,
                                                     uint32_t dims) {
  for (uint64_t c = uint64_t(blockIdx.x) * blockDim.x + threadIdx.x; c < n; c += uint64_t(gridDim.x) * blockDim.x) {
    const double r = double(rho[c]);
    bool ok = isfinite(r) && r >= lo && r <= hi;
    for (uint32_t k = 0; k < dims; k++) ok = ok && isfinite(double(u[dims * c + k]));
    if (!ok) atomicMin(result, (unsigned long long)c);
  }
}
extern "C" __global__ void check_stability_f32(const float *rho, const float *u, uint64_t n, double lo, double hi,
                                               unsigned long long *result, uint32_t dims) {
  check_stability_impl<float>(rho, u, n, lo, hi, result, dims);
}
extern "C" __global__ void check_stability_f64(const double *rho, const double *u, uint64_t n, double lo, double hi,
                                               unsigned long long *result, uint32_t dims) {
  check_stability_impl<double>(rho, u, n, lo, hi, result, dims);
}

/* (rho, ux, uy) of cells[k] into out[3k..3k+3], as double, from u of `dims`
 * components a cell: what the probes read (probes.csv) without copying the
 * whole fields. CPU twin: engine::sample_fields. */
template <typename T>
__device__ __forceinline__ void sample_macro_impl(const T *__restrict__ rho, const T *__restrict__ u,
                                                  const uint64_t *__restrict__ cells, uint64_t m, double *out,
                                                  uint32_t dims) {
  const uint64_t k = uint64_t(blockIdx.x) * blockDim.x + threadIdx.x;
  if (k >= m) return;
  const uint64_t c = cells[k];
  out[3 * k] = double(rho[c]);
  out[3 * k + 1] = double(u[dims * c]);
  out[3 * k + 2] = double(u[dims * c + 1]);
}
extern "C" __global__ void sample_macro_f32(const float *rho, const float *u, const uint64_t *cells, uint64_t m,
                                            double *out, uint32_t dims) {
  sample_macro_impl<float>(rho, u, cells, m, out, dims);
}
extern "C" __global__ void sample_macro_f64(const double *rho, const double *u, const uint64_t *cells, uint64_t m,
                                            double *out, uint32_t dims) {
  sample_macro_impl<double>(rho, u, cells, m, out, dims);
}

/* f = feq(1, u(y), 0) with u(y) the inlet profile of p, in the stored form
 * (benchmark start). */
template <typename T>
__device__ __forceinline__ void fill_equilibrium_impl(const LbmParams &prm, T *f) {
  const Lp<T> p(prm);
  const uint64_t n = uint64_t(p.nx) * uint64_t(p.ny);
  for (uint64_t c = uint64_t(blockIdx.x) * blockDim.x + threadIdx.x; c < n; c += uint64_t(gridDim.x) * blockDim.x) {
    const int y = int(c / uint64_t(p.nx));
    const T ux = inlet_velocity(p, y);
#pragma unroll
    for (int i = 0; i < Q; i++) f[uint64_t(i) * n + c] = seq<T>(i, T(0), T(1), ux, T(0));
  }
}
extern "C" __global__ void fill_equilibrium_f32(const LbmParams p, float *f) { fill_equilibrium_impl<float>(p, f); }
extern "C" __global__ void fill_equilibrium_f64(const LbmParams p, double *f) { fill_equilibrium_impl<double>(p, f); }
