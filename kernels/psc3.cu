/* Partially saturated cells on the 3D lattice (spheres, D3Q19); CPU twins in
 * src/cpu/psc3.rs and src/particles/sphere.rs.
 *
 * The 2D mapping's structure and its kernels where they do not depend on the
 * dimension (psc.cu): psc_clear, psc_finalize and the reduction walk each
 * particle's box (PscBox, three axes), so they serve spheres as they serve
 * disks. Here the two kernels that do depend on it:
 *   map_solid_fraction3  one block per sphere: zeroes the final counts of its
 *                        previous box, then the solid fraction of each box cell
 *                        (sphere::sphere_cell_fraction: the curvature-corrected
 *                        plane cut, or supersampling) into the raw slots, as the
 *                        2D mapping does;
 *   psc_collide3         a thread per covered cell of psc_finalize's list redoes
 *                        the cell from f with the PSC operator on D3Q19
 *                        (cpu::psc3::psc_node3), writing f_next and per-slot force
 *                        and torque vectors (6 values a slot).
 * Then reduce_particle_forces3 (psc.cu, K = 6): force and torque vectors. */

/* ---- geometry (double precision, as src/particles/sphere.rs) ---- */

/* sphere::t2 and t1: the second and first antiderivatives of clamp(t / m, 0, 1) */
__device__ __forceinline__ double plane_t2(double t, double m) {
  if (t <= 0.0) return 0.0;
  if (t < m) return t * t * t / (6.0 * m);
  return 0.5 * t * t - 0.5 * m * t + m * m / 6.0;
}
__device__ __forceinline__ double plane_t1(double t, double m) {
  if (t <= 0.0) return 0.0;
  if (t < m) return t * t / (2.0 * m);
  return t - 0.5 * m;
}

/* sphere::plane_cut_volume: the volume of [0, 1]^3 where m . u < alpha (m >= 0, |m| = 1) */
__device__ double plane_cut_volume(double m0, double m1, double m2, double alpha) {
  /* sorted a <= b <= c (total order of finite values) */
  double a = m0, b = m1, c = m2, t;
  if (a > b) { t = a; a = b; b = t; }
  if (b > c) { t = b; b = c; c = t; }
  if (a > b) { t = a; a = b; b = t; }
  if (alpha <= 0.0) return 0.0;
  if (alpha >= a + b + c) return 1.0;
  const double small = 1e-5;
  double v;
  if (a >= small) {
    v = (plane_t2(alpha, c) - plane_t2(alpha - b, c) - plane_t2(alpha - a, c) + plane_t2(alpha - a - b, c)) / (a * b);
  } else if (b >= small) {
    const double beta = alpha - 0.5 * a;
    v = (plane_t1(beta, c) - plane_t1(beta - b, c)) / b;
  } else {
    v = fmin(fmax((alpha - 0.5 * (a + b)) / c, 0.0), 1.0);
  }
  return fmin(fmax(v, 0.0), 1.0);
}

/* sphere::sphere_cell_fraction: the covered fraction of the cell with lower corner
 * (x, y, z) (unwrapped) for the sphere (cx, cy, cz, r) */
__device__ double sphere_cell_fraction(int method, unsigned n, double cx, double cy, double cz, double r, double x,
                                       double y, double z) {
  const double lo[3] = {x - cx, y - cy, z - cz};
  if (method == FRACTION_PLANE) {
    const double d0 = lo[0] + 0.5, d1 = lo[1] + 0.5, d2 = lo[2] + 0.5;
    const double dist = sqrt(d0 * d0 + d1 * d1 + d2 * d2);
    const double s0 = r - 1.0 / (12.0 * r) - dist;
    if (dist == 0.0) return s0 > 0.0 ? 1.0 : 0.0;
    const double m0 = fabs(d0) / dist, m1 = fabs(d1) / dist, m2 = fabs(d2) / dist;
    return plane_cut_volume(m0, m1, m2, s0 + 0.5 * (m0 + m1 + m2));
  }
  if (n < 1) n = 1;
  double near = 0.0, far = 0.0;
  for (int a = 0; a < 3; a++) {
    const double l = lo[a], h = l + 1.0;
    const double nearest = l > 0.0 ? l : (h < 0.0 ? h : 0.0);
    const double f = fmax(fabs(l), fabs(h));
    near += nearest * nearest;
    far += f * f;
  }
  if (near >= r * r) return 0.0;
  if (far <= r * r) return 1.0;
  const double hs = 1.0 / double(n);
  unsigned long long inside = 0;
  for (unsigned k = 0; k < n; k++) {
    const double dz = lo[2] + (double(k) + 0.5) * hs;
    for (unsigned j = 0; j < n; j++) {
      const double dy = lo[1] + (double(j) + 0.5) * hs;
      const double ryz = dz * dz + dy * dy;
      for (unsigned i = 0; i < n; i++) {
        const double dx = lo[0] + (double(i) + 0.5) * hs;
        if (ryz + dx * dx < r * r) inside++;
      }
    }
  }
  const double nf = double(n);
  return double(inside) / (nf * nf * nf);
}

/* The box sphere::covered_cells3 visits: [floor(c - reach), ceil(c + reach) - 1]
 * per axis (reach r + sqrt(3)/2 for the plane, whose cut reaches beyond the
 * sphere; r for supersampling), unwrapped along a periodic axis, clipped to the
 * lattice along the others. */
__device__ __forceinline__ PscBox sphere_box(const SphereState &s, const PscArgs &a) {
  PscBox b = {0, 0, 0, 0, 0, 0};
  if (isnan(s.radius) || s.radius <= 0.0 || !isfinite(s.x) || !isfinite(s.y) || !isfinite(s.z)) return b;
  const double reach = a.method == FRACTION_PLANE ? s.radius + 0.5 * sqrt(3.0) : s.radius;
  const double c[3] = {s.x, s.y, s.z};
  const int n[3] = {a.nx, a.ny, a.nz};
  const int per[3] = {a.periodic, a.periodic_y, a.periodic_z};
  long long lo[3], hi[3];
  for (int d = 0; d < 3; d++) {
    /* wholly beyond a closed axis (a sphere thrown out): no cells, and no
     * casts of huge coordinates */
    if (!per[d] && (c[d] + reach <= 0.0 || c[d] - reach >= double(n[d]))) return b;
    lo[d] = (long long)floor(c[d] - reach);
    hi[d] = (long long)ceil(c[d] + reach) - 1;
    if (!per[d]) {
      if (lo[d] < 0) lo[d] = 0;
      if (hi[d] > n[d] - 1) hi[d] = n[d] - 1;
    }
    if (hi[d] < lo[d]) return b;
  }
  b.x0 = int(lo[0]);
  b.y0 = int(lo[1]);
  b.z0 = int(lo[2]);
  b.w = int(hi[0] - lo[0] + 1);
  b.h = int(hi[1] - lo[1] + 1);
  b.d = int(hi[2] - lo[2] + 1);
  return b;
}

/* ---- mapping ---- */

template <typename T>
__device__ void map_solid_fraction3_impl(const PscArgs &a) {
  const PscReal<T> r(a);
  const int p = blockIdx.x;
  if (p >= a.np) return;
  /* psc_finalize(_cells), next, lists the covered cells (psc_collide3 of the
   * last mapping is done: the engine waits for it) */
  if (p == 0 && threadIdx.x == 0) a.ovf_n[2] = 0;
  /* the final counts of the previous box (psc_finalize, next, writes only the
   * covered cells'; psc_finalize_cells writes every cell's) */
  if (a.list_covered < 2) {
    const PscBox ob = load_box(a, p);
    for (int k = threadIdx.x; k < box_cells(ob); k += blockDim.x) a.count[box_cell(ob, a, k)] = 0;
    __syncthreads();
  }
  const SphereState s = a.sphere[p];
  const PscBox b = sphere_box(s, a);
  if (threadIdx.x == 0) store_box(a, p, b);
  const int cells = box_cells(b);
  for (int k = threadIdx.x; k < cells; k += blockDim.x) {
    const int xu = b.x0 + k % b.w, yu = b.y0 + (k / b.w) % b.h, zu = b.z0 + k / (b.w * b.h);
    const double e = sphere_cell_fraction(a.method, a.method_arg, s.x, s.y, s.z, s.radius, double(xu), double(yu),
                                          double(zu));
    if (!(e >= PSC_MIN_FRACTION)) continue;
    add_raw_slot<T>(a, r, box_cell(b, a, k), p, e);
  }
}

/* ---- collision ---- */

/* cpu::psc3::psc_node3 on the node (x, y, z) with k slots (ids sp, fractions se):
 * the populations after the PSC operator and, per slot, (F, T) on the sphere */
template <typename T>
__device__ void psc_node3(const LbmParams &prm, const T fi[Q3], int x, int y, int z, int k, const unsigned *sp,
                          const T *se, const SphereState *__restrict__ st, T out[Q3], T forces[PSC_SLOTS][6]) {
  T drho, rho, ux, uy, uz;
  macroscopic3<T>(prm, fi, drho, rho, ux, uy, uz);
  T post[Q3];
  collide3<T>(prm, fi, drho, rho, ux, uy, uz, post);
  T bs[PSC_SLOTS];
  T btot = T(0);
  for (int s = 0; s < k; s++) {
    bs[s] = psc_weight<T>(prm.psc_weight, T(prm.tau), se[s]);
    btot += bs[s];
  }
  const T scale = btot > T(1) ? T(1) / btot : T(1);
  const T bb = btot * scale;
  const T wf = prm.psc_operator == PSC_OPERATOR_PRINTED ? T(1) : T(1) - bb;
  T equ[Q3];
#pragma unroll
  for (int i = 0; i < Q3; i++) {
    out[i] = fi[i] + wf * (post[i] - fi[i]);
    equ[i] = feq3<T>(i, drho, rho, ux, uy, uz);
  }
  const int n[3] = {prm.nx, prm.ny, prm.nz > 1 ? prm.nz : 1};
  const bool per[3] = {prm.boundary_x == BOUNDARY_X_PERIODIC, prm.boundary_y == BOUNDARY_Y_PERIODIC,
                       prm.boundary_z == BOUNDARY_Z_PERIODIC};
  const double centre[3] = {double(x) + 0.5, double(y) + 0.5, double(z) + 0.5};
  const T body[3] = {T(prm.force_x), T(prm.force_y), T(prm.force_z)};
  for (int s = 0; s < k; s++) {
    const T b = bs[s] * scale;
    const SphereState q = st[sp[s]];
    const double xp[3] = {q.x, q.y, q.z};
    double rd[3];
    for (int d = 0; d < 3; d++) {
      rd[d] = centre[d] - xp[d];
      if (per[d]) rd[d] -= double(n[d]) * round(rd[d] / double(n[d]));
    }
    /* cpu::psc3::solid_velocity3 */
    const T vx = T(q.vx + q.omega_y * rd[2] - q.omega_z * rd[1]);
    const T vy = T(q.vy + q.omega_z * rd[0] - q.omega_x * rd[2]);
    const T vz = T(q.vz + q.omega_x * rd[1] - q.omega_y * rd[0]);
    T fx = T(0), fy = T(0), fz = T(0);
#pragma unroll
    for (int i = 0; i < Q3; i++) {
      const int j = OPP3(i);
      const T om = (fi[j] - equ[j]) - (fi[i] - feq3<T>(i, drho, rho, vx, vy, vz));
      const T dlt = b * om;
      out[i] += dlt;
      fx -= dlt * T(CX3(i));
      fy -= dlt * T(CY3(i));
      fz -= dlt * T(CZ3(i));
    }
    fx += b * body[0];
    fy += b * body[1];
    fz += b * body[2];
    const T rx = T(rd[0]), ry = T(rd[1]), rz = T(rd[2]);
    forces[s][0] = fx;
    forces[s][1] = fy;
    forces[s][2] = fz;
    forces[s][3] = ry * fz - rz * fy;
    forces[s][4] = rz * fx - rx * fz;
    forces[s][5] = rx * fy - ry * fx;
  }
}

/* The covered cell c = (x, y, z) of kc slots: its pull into fi, psc_node3,
 * f_next and the slot forces written (psc_collide3 and stream_collide3_psc). */
template <typename T, typename I>
__device__ __forceinline__ void psc3_cell(const LbmParams &prm, const T *__restrict__ f, T *__restrict__ g,
                                          const T *__restrict__ inlet, const PscArgs &a, const PscReal<T> &r, I n,
                                          I c, int x, int y, int z, int kc, T fi[Q3]) {
  pull3_node<T, I>(prm, f, inlet, n, c, x, y, z, fi);
  unsigned sp[PSC_SLOTS];
  T se[PSC_SLOTS];
  for (int s = 0; s < PSC_SLOTS; s++) {
    sp[s] = a.pid[PSC_SLOTS * c + s];
    se[s] = r.eps[PSC_SLOTS * c + s];
  }
  T out[Q3], forces[PSC_SLOTS][6];
  psc_node3<T>(prm, fi, x, y, z, kc, sp, se, a.sphere, out, forces);
#pragma unroll
  for (int i = 0; i < Q3; i++) g[I(i) * n + c] = out[i];
  for (int s = 0; s < kc; s++)
    for (int d = 0; d < 6; d++) r.slot_force[(PSC_SLOTS * c + s) * 6 + d] = forces[s][d];
}

/* A thread per covered cell of the last mapping (psc_finalize's list,
 * PscArgs::covered; grid-stride), as psc_collide. */
template <typename T>
__device__ void psc_collide3_impl(const LbmParams &prm, const T *__restrict__ f, T *__restrict__ g,
                                  const T *__restrict__ inlet, const PscArgs &a) {
  const PscReal<T> r(a);
  const int nx = prm.nx, ny = prm.ny, nz = prm.nz > 1 ? prm.nz : 1;
  const uint64_t n = uint64_t(nx) * uint64_t(ny) * uint64_t(nz);
  const unsigned ncov = a.ovf_n[2];
  for (unsigned i = blockIdx.x * blockDim.x + threadIdx.x; i < ncov; i += gridDim.x * blockDim.x) {
    const uint64_t c = a.covered[i];
    const int kc = a.count[c];
    const int x = int(c % uint64_t(nx)), y = int((c / uint64_t(nx)) % uint64_t(ny)), z = int(c / (uint64_t(nx) * ny));
    T fi[Q3];
    psc3_cell<T, uint64_t>(prm, f, g, inlet, a, r, n, c, x, y, z, kc, fi);
  }
}

/* The fluid step and the PSC pass of spheres in one kernel
 * (stream_collide3_psc, the engine's `fused_psc` option): a thread per cell as
 * stream_collide3, which steps an uncovered cell as stream_collide3 does and a
 * covered one as psc_collide3 does (same pull, same psc_node3), writing its
 * slot forces and, with write_macro, rho and u of the pull as stream_collide3
 * writes them. One pass over f instead of a second, scattered one over the
 * covered cells; the mapping of the step must be complete before it starts.
 * 32-bit indices (the engine takes the two kernels beyond them). */
template <typename T>
__device__ void stream_collide3_psc_impl(const LbmParams &prm, const T *__restrict__ f, T *__restrict__ g,
                                         T *__restrict__ rho_out, T *__restrict__ u_out,
                                         const T *__restrict__ inlet, const PscArgs &a) {
  const int nx = prm.nx, ny = prm.ny, nz = prm.nz > 1 ? prm.nz : 1;
  const int x = blockIdx.x * blockDim.x + threadIdx.x;
  const int y = blockIdx.y, z = blockIdx.z;
  if (x >= nx || y >= ny || z >= nz) return;
  const uint32_t n = uint32_t(nx) * uint32_t(ny) * uint32_t(nz);
  const uint32_t c = (uint32_t(z) * uint32_t(ny) + uint32_t(y)) * uint32_t(nx) + uint32_t(x);
  const int kc = a.count[c];
  if (kc == 0) {
    stream_collide3_cell<T, uint32_t>(prm, f, g, rho_out, u_out, inlet, x, y, z);
    return;
  }
  const PscReal<T> r(a);
  T fi[Q3];
  psc3_cell<T, uint32_t>(prm, f, g, inlet, a, r, n, c, x, y, z, kc, fi);
  if (prm.write_macro) {
    T drho, rho, ux, uy, uz;
    macroscopic3<T>(prm, fi, drho, rho, ux, uy, uz);
    rho_out[c] = rho;
    u_out[3 * c] = ux;
    u_out[3 * c + 1] = uy;
    u_out[3 * c + 2] = uz;
  }
}

#define PSC3_KERNELS(SUF, T)                                                                                       \
  extern "C" __global__ void map_solid_fraction3_##SUF(const PscArgs a) { map_solid_fraction3_impl<T>(a); }        \
  extern "C" __global__ void psc_collide3_##SUF(const LbmParams p, const T *f, T *g, const T *inlet,               \
                                                const PscArgs a) {                                                \
    psc_collide3_impl<T>(p, f, g, inlet, a);                                                                       \
  }                                                                                                                \
  extern "C" __global__ void __launch_bounds__(256)                                                                \
      stream_collide3_psc_##SUF(const LbmParams p, const T *f, T *g, T *rho_out, T *u_out, const T *inlet,       \
                                const PscArgs a) {                                                               \
    stream_collide3_psc_impl<T>(p, f, g, rho_out, u_out, inlet, a);                                              \
  }                                                                                                              \
  extern "C" __global__ void __launch_bounds__(PART_THREADS) reduce_particle_forces3_##SUF(const PscArgs a) {    \
    reduce_particle_forces_impl<T, 6>(a);                                                                          \
  }
PSC3_KERNELS(f32, float)
PSC3_KERNELS(f64, double)
