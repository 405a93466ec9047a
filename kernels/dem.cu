/* DEM on the GPU: one LBM step of velocity-Verlet sub-steps with the pair list of
 * Nishiura & Sakaguchi (2011) built from a cell-linked list, contacts with
 * particles and walls (linear spring, optional dashpot, tangential spring with the
 * Coulomb limit), mirroring src/particles/dem.rs expression for expression and in
 * the same accumulation order. The one-way drag is in drag.cu.
 *
 * The same code runs on a "team" of threads whose phases are separated by the
 * team's barrier: `dem_step` is ONE block (__syncthreads, cheap; the particle
 * counts of the paper's cases are small and the sub-steps sequential) and
 * `dem_step_grid` is a cooperative grid (every block resident, a grid barrier
 * of our own: the pip nvcc has no libcu++ headers for cooperative_groups) for
 * thousands of particles. Both give the same bits. Deterministic:
 * integer atomics only for counts and bin filling, every list whose filling order
 * is not deterministic is sorted before use, and each particle sums its pair
 * forces in pair-list order (pairs (i, p), i < p, then (p, j), then the walls),
 * exactly as Dem::compute_forces does.
 *
 * Arguments: one struct of device pointers and scalars, DemArgs, declared in
 * params.h (mirrored by bindgen into src/params.rs). */
#include "common.cuh"

/* The staging buffer of dem_step (dynamic shared memory; kernels/host/shim.h
 * gives none, and the host never stages). */
#ifndef DEM_DYNAMIC_SHARED
#define DEM_DYNAMIC_SHARED(name) extern __shared__ double name[]
#endif



/* ctl words are written by one thread and read by all after a barrier: volatile reads. */
__device__ __forceinline__ long long ctl(const DemArgs &a, int k) { return ((volatile long long *)a.ctl)[k]; }

__device__ __forceinline__ double min_image(double dx, const DemArgs &a) {
  return a.periodic ? dx - a.nx * round(dx / a.nx) : dx;
}

__device__ __forceinline__ double dem_wrap_x(double x, const DemArgs &a) {
  if (!a.periodic) return x;
  double r = fmod(x, a.nx);
  if (r < 0.0) r += a.nx;
  return r >= a.nx ? 0.0 : r;
}

__device__ __forceinline__ double mass(const DemArgs &a, long long i) {
  return a.dens[i] * M_PI * a.rad[i] * a.rad[i];
}

__device__ __forceinline__ double tangential_force(double kt, double mu, double f_n, double &xi, double vt,
                                                   double dt) {
  if (kt <= 0.0) {
    xi = 0.0;
    return 0.0;
  }
  xi += vt * dt;
  double ft = -kt * xi;
  const double lim = fmax(mu, 0.0) * fmax(f_n, 0.0);
  if (fabs(ft) > lim) {
    ft = copysign(lim, ft);
    xi = -ft / kt;
  }
  return ft;
}

/* ---- teams: the threads that run one DEM step, and their barrier ---- */

/* One block. */
struct BlockTeam {
  /* a force pass computes the pairs in parallel first (DemArgs::pf), then a
   * barrier: a block has threads to spare and its barrier is cheap */
  static const bool pair_pass = true;
  __device__ long long rank() const { return threadIdx.x; }
  __device__ long long size() const { return blockDim.x; }
  __device__ bool leader() const { return threadIdx.x == 0; }
  __device__ void sync() const { __syncthreads(); }
};

/* Barrier of all blocks of a grid whose blocks are all resident: the block's
 * thread 0 publishes the block's writes (fence), arrives, and the last block to
 * arrive resets the count and bumps the generation the others spin on. */
__device__ void grid_barrier(unsigned *bar) {
  __syncthreads();
  if (threadIdx.x == 0) {
    volatile unsigned *gen = bar + 1;
    const unsigned g = *gen;
    __threadfence();
    if (atomicAdd(bar, 1u) == gridDim.x - 1) {
      bar[0] = 0u;
      __threadfence();
      atomicAdd(bar + 1, 1u);
    } else {
      while (*gen == g) {
#if __CUDA_ARCH__ >= 700
        __nanosleep(20);
#endif
      }
    }
    __threadfence();
  }
  __syncthreads();
}

/* A cooperative grid (launched with cuLaunchCooperativeKernel, so every block is resident). */
struct GridTeam {
  /* each particle computes its own pairs: one barrier a force pass */
  static const bool pair_pass = false;
  unsigned long long *red;
  unsigned *part;
  unsigned *bar;
  int k; /* max reductions done so far (the same in every thread) */
  __device__ long long rank() const { return (long long)blockIdx.x * blockDim.x + threadIdx.x; }
  __device__ long long size() const { return (long long)gridDim.x * blockDim.x; }
  __device__ bool leader() const { return blockIdx.x == 0 && threadIdx.x == 0; }
  __device__ void sync() const { grid_barrier(bar); }
};

/* Exclusive scan of cnt[lo..hi) into off[lo..hi) by one block; returns the total. */
__device__ unsigned block_scan_range(const unsigned *cnt, unsigned *off, long long lo, long long hi, unsigned *sh) {
  __shared__ unsigned carry;
  if (threadIdx.x == 0) carry = 0;
  __syncthreads();
  for (long long base = lo; base < hi; base += blockDim.x) {
    const long long k = base + threadIdx.x;
    const unsigned v = k < hi ? cnt[k] : 0u;
    sh[threadIdx.x] = v;
    __syncthreads();
    for (unsigned s = 1; s < blockDim.x; s <<= 1) {
      const unsigned t = threadIdx.x >= s ? sh[threadIdx.x - s] : 0u;
      __syncthreads();
      sh[threadIdx.x] += t;
      __syncthreads();
    }
    if (k < hi) off[k] = carry + sh[threadIdx.x] - v;
    __syncthreads();
    if (threadIdx.x == blockDim.x - 1) carry += sh[threadIdx.x];
    __syncthreads();
  }
  const unsigned total = carry;
  __syncthreads();
  return total;
}

/* Team-wide exclusive scan of cnt[0..m) into off[0..m], off[m] = total. */
__device__ void team_scan(BlockTeam &, const unsigned *cnt, unsigned *off, long long m, unsigned *sh) {
  const unsigned total = block_scan_range(cnt, off, 0, m, sh);
  if (threadIdx.x == 0) off[m] = total;
  __syncthreads();
}

/* Grid version: each block scans its segment, then adds the totals of the blocks before it. */
__device__ void team_scan(GridTeam &t, const unsigned *cnt, unsigned *off, long long m, unsigned *sh) {
  const long long seg = (m + gridDim.x - 1) / gridDim.x;
  const long long lo = min(m, seg * (long long)blockIdx.x), hi = min(m, lo + seg);
  const unsigned total = block_scan_range(cnt, off, lo, hi, sh);
  if (threadIdx.x == 0) t.part[blockIdx.x] = total;
  t.sync();
  __shared__ unsigned before;
  if (threadIdx.x == 0) {
    unsigned b = 0;
    for (unsigned q = 0; q < blockIdx.x; q++) b += ((volatile unsigned *)t.part)[q];
    before = b;
    if (blockIdx.x == gridDim.x - 1) off[m] = b + total;
  }
  __syncthreads();
  for (long long k = lo + threadIdx.x; k < hi; k += blockDim.x) off[k] += before;
  t.sync();
}

/* Largest value of the block's threads' `m` (whole warps): each warp's by
 * shuffles, then the warps' in shared memory (max is exact: the order of the
 * comparisons changes no bit). */
__device__ double block_max(double m, double *shd) {
  for (int o = 16; o > 0; o >>= 1) m = fmax(m, __shfl_xor_sync(0xffffffffu, m, o));
  if ((threadIdx.x & 31) == 0) shd[threadIdx.x >> 5] = m;
  __syncthreads();
  double r = shd[0];
  for (unsigned w = 1; w < (blockDim.x + 31) / 32; w++) r = fmax(r, shd[w]);
  __syncthreads();
  return r;
}

__device__ double team_max(BlockTeam &, double m, double *shd) { return block_max(m, shd); }

/* Grid version: block maxima combined with an integer atomicMax on the bits (the
 * order of non-negative doubles, +inf included, is that of their bits). Slot k % 3;
 * slot k + 1 is cleared here, its last reader having passed an earlier barrier. */
__device__ double team_max(GridTeam &t, double m, double *shd) {
  const double r = block_max(m, shd);
  unsigned long long *slot = t.red + t.k % 3;
  if (t.leader()) t.red[(t.k + 1) % 3] = 0ull;
  if (threadIdx.x == 0) atomicMax(slot, (unsigned long long)__double_as_longlong(r));
  t.sync();
  t.k++;
  return __longlong_as_double((long long)*(volatile unsigned long long *)slot);
}

/* The squared displacement of a particle, now at (x, y), since the list's
 * build, where it was at (xb0, xb1). */
__device__ __forceinline__ double moved2(const DemArgs &a, double xb0, double xb1, double x, double y) {
  const double dx = min_image(x - xb0, a);
  const double dy = y - xb1;
  return dx * dx + dy * dy;
}

/* Largest squared displacement since the build (NaN: infinite), team-wide. */
template <class Team>
__device__ double max_disp2(const DemArgs &a, Team &t, double *shd) {
  double m = 0.0;
  for (long long i = t.rank(); i < a.n; i += t.size()) {
    const double d2 = moved2(a, a.xb[2 * i], a.xb[2 * i + 1], a.x[2 * i], a.x[2 * i + 1]);
    if (isnan(d2))
      m = INFINITY;
    else if (d2 > m)
      m = d2;
  }
  return team_max(t, m, shd);
}

__device__ __forceinline__ bool pair_in_reach(const DemArgs &a, long long i, long long j) {
  const double sx = min_image(a.x[2 * j] - a.x[2 * i], a), sy = a.x[2 * j + 1] - a.x[2 * i + 1];
  const double lim = a.rad[i] + a.rad[j] + a.skin;
  return sx * sx + sy * sy < lim * lim;
}

/* Visits every j > i in the 3 x 3 neighbour bins of i (x bins deduplicated when
 * periodic with fewer than 3 bins), as PairList::rebuild. */
template <typename F>
__device__ __forceinline__ void for_neighbours(const DemArgs &a, long long i, F fn) {
  const long long b = a.bin_of[i];
  const long long bx = b % a.nbx, by = b / a.nbx;
  long long xs[3];
  int nxs = 0;
  for (int o = -1; o <= 1; o++) {
    long long c = bx + o;
    if (a.periodic) {
      c = ((c % a.nbx) + a.nbx) % a.nbx;
    } else if (c < 0 || c >= a.nbx) {
      continue;
    }
    bool dup = false;
    for (int q = 0; q < nxs; q++) dup |= xs[q] == c;
    if (!dup) xs[nxs++] = c;
  }
  const long long y0 = by > 0 ? by - 1 : 0, y1 = by + 1 < a.nby - 1 ? by + 1 : a.nby - 1;
  for (long long yy = y0; yy <= y1; yy++)
    for (int q = 0; q < nxs; q++) {
      const long long bb = yy * a.nbx + xs[q];
      for (unsigned k = a.bstart[bb]; k < a.bstart[bb + 1]; k++) {
        const long long j = a.bitems[k];
        if (j > i && pair_in_reach(a, i, j)) fn(j);
      }
    }
}

/* The index of pair (ki, kj) in the sorted list (pi, pj)[0, np), or -1. */
__device__ __forceinline__ long long find_pair(const unsigned *pi, const unsigned *pj, long long np, unsigned ki,
                                               unsigned kj) {
  long long lo = 0, hi = np;
  while (lo < hi) {
    const long long mid = (lo + hi) / 2;
    if (pi[mid] < ki || (pi[mid] == ki && pj[mid] < kj))
      lo = mid + 1;
    else
      hi = mid;
  }
  return (lo < np && pi[lo] == ki && pj[lo] == kj) ? lo : -1;
}

/* Ascending insertion sort of v[s0, s1). */
__device__ __forceinline__ void sort_range(unsigned *v, unsigned s0, unsigned s1) {
  for (unsigned p = s0 + 1; p < s1; p++) {
    const unsigned x = v[p];
    unsigned q = p;
    while (q > s0 && v[q - 1] > x) {
      v[q] = v[q - 1];
      q--;
    }
    v[q] = x;
  }
}

/* The cell-linked list of a rebuild: each particle's bin (bin(i)) in bin_of,
 * the bins' starts in bstart and their members in bitems. A: DemArgs or
 * Dem3Args (dem3.cu), whose list fields have the same names. */
template <class A, class Team, typename Bin>
__device__ void fill_bins(const A &a, Team &t, long long nbins, Bin bin, unsigned *shu) {
  const long long n = a.n, r0 = t.rank(), rs = t.size();
  for (long long b = r0; b < nbins; b += rs) a.bcount[b] = 0;
  t.sync();
  for (long long i = r0; i < n; i += rs) {
    const unsigned b = bin(i);
    a.bin_of[i] = b;
    atomicAdd(&a.bcount[b], 1u);
  }
  t.sync();
  team_scan(t, a.bcount, a.bstart, nbins, shu);
  for (long long b = r0; b < nbins; b += rs) a.bcount[b] = 0;
  t.sync();
  for (long long i = r0; i < n; i += rs) {
    const unsigned b = a.bin_of[i];
    const unsigned k = atomicAdd(&a.bcount[b], 1u);
    a.bitems[a.bstart[b] + k] = unsigned(i);
  }
  t.sync();
}

/* Per particle p, the indices of the pairs (i, p) of the list pj[0, total),
 * ascending, in jlist[joff[p], joff[p + 1]) (A as fill_bins). */
template <class A, class Team>
__device__ void pairs_by_second(const A &a, Team &t, long long total, const unsigned *pj, unsigned *shu) {
  const long long n = a.n, r0 = t.rank(), rs = t.size();
  for (long long i = r0; i < n; i += rs) a.jcnt[i] = 0;
  t.sync();
  for (long long k = r0; k < total; k += rs) atomicAdd(&a.jcnt[pj[k]], 1u);
  t.sync();
  team_scan(t, a.jcnt, a.joff, n, shu);
  for (long long i = r0; i < n; i += rs) a.jcnt[i] = 0;
  t.sync();
  for (long long k = r0; k < total; k += rs) {
    const unsigned p = pj[k];
    const unsigned w = atomicAdd(&a.jcnt[p], 1u);
    a.jlist[a.joff[p] + w] = unsigned(k);
  }
  t.sync();
  for (long long i = r0; i < n; i += rs) sort_range(a.jlist, a.joff[i], a.joff[i + 1]);
  t.sync();
}

/* Rebuilds the pair list into buffer `nb` from the positions; histories of pairs
 * that persist are carried over from buffer `ob` (merge by binary search). */
template <class Team>
__device__ void rebuild(const DemArgs &a, Team &t, int nb, int ob, unsigned *shu) {
  const long long n = a.n, nbins = a.nbx * a.nby;
  const long long np_old = ctl(a, 1);
  const bool had_old = ctl(a, 2) != 0;
  const long long r0 = t.rank(), rs = t.size();
  fill_bins(a, t, nbins, [&](long long i) {
    const double xw = dem_wrap_x(a.x[2 * i], a);
    /* `as usize` saturates negative values and NaN to 0 */
    double fx = floor(xw / a.wbx), fy = floor(a.x[2 * i + 1] / a.wby);
    long long bx = (fx > 0.0) ? (long long)fmin(fx, 9.0e18) : 0;
    long long by = (fy > 0.0) ? (long long)fmin(fy, 9.0e18) : 0;
    if (bx > a.nbx - 1) bx = a.nbx - 1;
    if (by > a.nby - 1) by = a.nby - 1;
    return unsigned(by * a.nbx + bx);
  }, shu);
  /* count, scan, write, sort per particle */
  for (long long i = r0; i < n; i += rs) {
    unsigned c = 0;
    for_neighbours(a, i, [&](long long) { c++; });
    a.cnt[i] = c;
  }
  t.sync();
  team_scan(t, a.cnt, a.off, n, shu);
  const long long total = ((volatile unsigned *)a.off)[n];
  if (total > a.cap) {
    t.sync();
    if (t.leader()) {
      a.ctl[4] = total;
      a.ctl[1] = 0;
    }
    t.sync();
    return;
  }
  unsigned *pi = a.pi[nb], *pj = a.pj[nb];
  double *hist = a.hist[nb];
  for (long long i = r0; i < n; i += rs) {
    unsigned w = a.off[i];
    for_neighbours(a, i, [&](long long j) {
      pi[w] = unsigned(i);
      pj[w] = unsigned(j);
      w++;
    });
    sort_range(pj, a.off[i], a.off[i + 1]);
  }
  t.sync();
  /* histories carried over */
  const unsigned *opi = a.pi[ob], *opj = a.pj[ob];
  const double *oh = a.hist[ob];
  for (long long k = r0; k < total; k += rs) {
    double h = 0.0;
    if (had_old && np_old > 0) {
      const long long o = find_pair(opi, opj, np_old, pi[k], pj[k]);
      if (o >= 0) h = oh[o];
    }
    hist[k] = h;
    a.histj[k] = h;
  }
  t.sync();
  pairs_by_second(a, t, total, pj, shu);
  for (long long i = r0; i < n; i += rs) {
    a.xb[2 * i] = a.x[2 * i];
    a.xb[2 * i + 1] = a.x[2 * i + 1];
  }
  t.sync();
  if (t.leader()) {
    a.ctl[0] = nb;
    a.ctl[1] = total;
    a.ctl[2] = 1;
    a.ctl[3] = ctl(a, 3) + 1;
  }
  t.sync();
}

/* PairList::update: rebuild when not built or some particle moved more than
 * skin / 2; `disp2` is the team's largest squared displacement since the build
 * (max_disp2, or a force pass's). */
template <class Team>
__device__ void update(const DemArgs &a, Team &t, unsigned *shu, double disp2) {
  const bool built = ctl(a, 2) != 0;
  bool need = !built;
  if (built) {
    const double h = 0.5 * a.skin;
    need = !(disp2 <= h * h);
  }
  if (need) {
    const int cur = int(ctl(a, 0));
    t.sync();
    rebuild(a, t, built ? 1 - cur : cur, built ? cur : 1 - cur, shu);
  }
}

/* The particles' x, v, om: the arrays a force pass reads (DemArgs x, v, om,
 * or xn, vn, omn after an odd number of passes) or writes (the other three). */
struct DemState {
  double *x, *v, *om;
};

template <bool FLIP>
__device__ __forceinline__ DemState pass_state(const DemArgs &a) {
  return FLIP ? DemState{a.xn, a.vn, a.omn} : DemState{a.x, a.v, a.om};
}

/* One particle's state in a force pass. */
struct Body2 {
  double x, y, vx, vy, om;
};

__device__ __forceinline__ void store_body(const DemState &s, long long i, const Body2 &b) {
  s.x[2 * i] = b.x;
  s.x[2 * i + 1] = b.y;
  s.v[2 * i] = b.vx;
  s.v[2 * i + 1] = b.vy;
  s.om[i] = b.om;
}

/* What a contact reads of one of its two particles: its state in the pass,
 * its radius and, with the dashpot, its mass and whether it is free. A force
 * pass loads these for all of a batch of pairs before it computes any, so the
 * loads overlap instead of waiting on one another. */
struct Side {
  Body2 b;
  double r, m;
  bool free;
};

__device__ __forceinline__ Side load_side(const DemArgs &a, const DemState &s, long long i) {
  Side o;
  o.b = Body2{s.x[2 * i], s.x[2 * i + 1], s.v[2 * i], s.v[2 * i + 1], s.om[i]};
  o.r = a.rad[i];
  o.m = 0.0;
  o.free = false;
  if (a.cg > 0.0) {
    o.m = mass(a, i);
    o.free = a.motion[i] == MOTION_FREE;
  }
  return o;
}

/* A particle's words that do not change within the LBM step, for its kicks
 * and walls (read once a pass, before any of the pass's stores). */
struct Own {
  double r, m, inertia, body, hfx, hfy, ht;
  long long mo;
};

__device__ __forceinline__ Own load_own(const DemArgs &a, long long i) {
  Own o;
  o.r = a.rad[i];
  o.m = mass(a, i);
  o.inertia = 0.5 * o.m * o.r * o.r;
  o.body = a.buoyancy ? (a.dens[i] - 1.0) * M_PI * o.r * o.r : o.m;
  o.hfx = a.hforce[2 * i];
  o.hfy = a.hforce[2 * i + 1];
  o.ht = a.htorque[i];
  o.mo = a.motion[i];
  return o;
}

/* Dem::kick, with the contact force (cfx, cfy) and torque ct just summed */
__device__ __forceinline__ void kick(const DemArgs &a, const Own &o, double h, double cfx, double cfy, double ct,
                                     Body2 &b) {
  if (o.mo == MOTION_ROTATING) {
    b.om += h * (ct + o.ht) / o.inertia;
    return;
  }
  if (o.mo != MOTION_FREE) return;
  const double fx = cfx + o.hfx + o.body * a.gx;
  const double fy = cfy + o.hfy + o.body * a.gy;
  b.vx += h * fx / o.m;
  b.vy += h * fy / o.m;
  b.om += h * (ct + o.ht) / o.inertia;
}

/* Half kick, then the drift over a full sub-step (Dem::step_with's first half). */
__device__ __forceinline__ void kick_drift(const DemArgs &a, const Own &o, double dt, double cfx, double cfy,
                                           double ct, Body2 &b) {
  kick(a, o, 0.5 * dt, cfx, cfy, ct, b);
  if (o.mo == MOTION_FIXED || o.mo == MOTION_ROTATING) return;
  b.x = dem_wrap_x(b.x + dt * b.vx, a);
  b.y += dt * b.vy;
}

/* The contact of pair (i, j), i < j, of Dem::compute_forces: false when they do
 * not touch (the history xi zeroed); else the force on j (fx, fy) and its
 * tangential part ft, xi updated. The same operations whichever of the two
 * particles calls it, so both get the same bits. */
__device__ __forceinline__ bool pair_force(const DemArgs &a, const Side &i, const Side &j, double dt, double &xi,
                                           double &fx, double &fy, double &ft) {
  const double sx = min_image(j.b.x - i.b.x, a), sy = j.b.y - i.b.y;
  const double d2 = sx * sx + sy * sy;
  const double ri = i.r, rj = j.r;
  const double rs = ri + rj;
  if (!(d2 < rs * rs)) {
    xi = 0.0;
    return false;
  }
  const double dist = sqrt(d2);
  double nx = 1.0, ny = 0.0;
  if (dist > 0.0) {
    nx = sx / dist;
    ny = sy / dist;
  }
  const double tx = -ny, ty = nx;
  const double vrx = j.b.vx - i.b.vx, vry = j.b.vy - i.b.vy;
  const double vn = vrx * nx + vry * ny;
  const double k = a.stiffness;
  double f_n = k * (rs - dist);
  if (a.cg > 0.0) {
    const double mi = i.m, mj = j.m;
    const bool fi = i.free, fj = j.free;
    const double me = (fi && !fj) ? mi : ((!fi && fj) ? mj : mi * mj / (mi + mj));
    f_n -= a.cg * sqrt(me * k) * vn;
  }
  const double vt = vrx * tx + vry * ty - i.b.om * ri - j.b.om * rj;
  ft = tangential_force(a.kt, a.mu, f_n, xi, vt, dt);
  fx = f_n * nx + ft * tx;
  fy = f_n * ny + ft * ty;
  return true;
}

/* Pair q's contact as the pair pass stored it (DemArgs::pf): false when they
 * do not touch; else the force on j and its tangential part. */
__device__ __forceinline__ bool pass_pair(const DemArgs &a, unsigned q, double &fx, double &fy, double &ft) {
  const double *f = a.pf + 4 * q;
  fx = f[0];
  fy = f[1];
  ft = f[2];
  return f[3] != 0.0;
}

/* Pairs a batch of a force pass: their list entries, then both sides of each,
 * then the contacts in list order. */
#define DEM_BATCH 2

/* Particle p's contacts with the pairs s in [s0, s1) of one of its two lists,
 * summed in list order into (cfx, cfy, ct): with SECOND, the pairs (i, p) of
 * jlist (pair q = jlist[s], p second: its history copy in histj, the force on
 * p added), else the pairs (p, j) at q = s (the history in hist, the force on
 * p subtracted). Batches of DEM_BATCH: all loads of a batch are issued before
 * its first contact (nothing the batch loads is stored by another thread in
 * the pass, and this thread's stores go to other words). */
template <bool SECOND>
__device__ __forceinline__ void own_pairs(const DemArgs &a, const DemState &in, const Side &me, unsigned s0,
                                          unsigned s1, const unsigned *pi, const unsigned *pj, double *hist,
                                          double dt, double &cfx, double &cfy, double &ct) {
  for (unsigned sb = s0; sb < s1; sb += DEM_BATCH) {
    unsigned q[DEM_BATCH];
    Side o[DEM_BATCH];
    double xi[DEM_BATCH];
#pragma unroll
    for (int k = 0; k < DEM_BATCH; k++) q[k] = sb + k < s1 ? (SECOND ? a.jlist[sb + k] : sb + k) : 0u;
#pragma unroll
    for (int k = 0; k < DEM_BATCH; k++)
      if (sb + k < s1) {
        o[k] = load_side(a, in, SECOND ? pi[q[k]] : pj[q[k]]);
        xi[k] = SECOND ? a.histj[q[k]] : hist[q[k]];
      }
#pragma unroll
    for (int k = 0; k < DEM_BATCH; k++)
      if (sb + k < s1) {
        double fx, fy, ft;
        const bool touch = SECOND ? pair_force(a, o[k], me, dt, xi[k], fx, fy, ft)
                                  : pair_force(a, me, o[k], dt, xi[k], fx, fy, ft);
        if (SECOND)
          a.histj[q[k]] = xi[k];
        else
          hist[q[k]] = xi[k];
        if (!touch) continue;
        if (SECOND) {
          cfx += fx;
          cfy += fy;
        } else {
          cfx -= fx;
          cfy -= fy;
        }
        ct -= me.r * ft;
      }
  }
}

/* Dem::compute_forces and the kicks and drift after it, one pass ending in one
 * team barrier: each particle computes the contacts of its own pairs (each pair
 * twice, once by each particle, with the same bits: pair_force; the second
 * particle keeps its copy of the history in histj; in one block, the pairs
 * are computed once each in parallel first, into pf, then a barrier), sums them in list order
 * (pairs (i, p), then (p, j)), then its walls, then applies `after` to its state
 * read from x, v, om and writes it to xn, vn, omn (the other way round with
 * FLIP). A particle's own words are read first, in one round, then its pairs in
 * batches (own_pairs): the pass waits on memory a few times, not a few times a
 * pair. The barrier is the team max
 * of the squared displacements since the list's build (NaN: infinite), which
 * the caller's list update takes. */
template <bool FLIP, class Team, typename After>
__device__ double force_pass(const DemArgs &a, Team &t, double dt, double *shd, After after) {
  /* with the pair pass first nothing reads another particle's state after its
   * barrier: one block updates the state in place */
  const DemState in = pass_state<FLIP>(a), out = Team::pair_pass ? in : pass_state<!FLIP>(a);
  const long long n = a.n;
  const int cur = int(ctl(a, 0));
  const unsigned *pi = a.pi[cur], *pj = a.pj[cur];
  double *hist = a.hist[cur];
  const double k = a.stiffness;
  double m = 0.0;
  if (Team::pair_pass && a.contacts) {
    const long long np = ctl(a, 1);
    for (long long q = t.rank(); q < np; q += t.size()) {
      double xi = hist[q], fx = 0.0, fy = 0.0, ft = 0.0;
      const bool touch = pair_force(a, load_side(a, in, pi[q]), load_side(a, in, pj[q]), dt, xi, fx, fy, ft);
      hist[q] = xi;
      double *f = a.pf + 4 * q;
      f[0] = fx;
      f[1] = fy;
      f[2] = ft;
      f[3] = touch ? 1.0 : 0.0;
    }
    t.sync();
  }
  for (long long p = t.rank(); p < n; p += t.size()) {
    /* the particle's own words, in one round */
    const Side me = load_side(a, in, p);
    const Own own = load_own(a, p);
    const unsigned j0 = a.contacts ? a.joff[p] : 0u, j1 = a.contacts ? a.joff[p + 1] : 0u;
    const unsigned o0 = a.contacts ? a.off[p] : 0u, o1 = a.contacts ? a.off[p + 1] : 0u;
    const double xb0 = a.xb[2 * p], xb1 = a.xb[2 * p + 1];
    double wh[2] = {0.0, 0.0};
    if (a.walls) {
      wh[0] = a.wall_hist[2 * p];
      wh[1] = a.wall_hist[2 * p + 1];
    }
    double cfx = 0.0, cfy = 0.0, ct = 0.0;
    const double r = own.r;
    if (Team::pair_pass) {
      for (unsigned s = j0; s < j1; s++) {
        double fx, fy, ft;
        if (!pass_pair(a, a.jlist[s], fx, fy, ft)) continue;
        cfx += fx;
        cfy += fy;
        ct -= r * ft;
      }
      for (unsigned q = o0; q < o1; q++) {
        double fx, fy, ft;
        if (!pass_pair(a, q, fx, fy, ft)) continue;
        cfx -= fx;
        cfy -= fy;
        ct -= r * ft;
      }
    } else {
      own_pairs<true>(a, in, me, j0, j1, pi, pj, hist, dt, cfx, cfy, ct);
      own_pairs<false>(a, in, me, o0, o1, pi, pj, hist, dt, cfx, cfy, ct);
    }
    Body2 b = me.b;
    if (a.walls) {
      for (int w = 0; w < 2; w++) {
        const double y = b.y;
        const double delta = w == 0 ? r - y : r - (a.ny - y);
        const double nys = w == 0 ? 1.0 : -1.0;
        if (!(delta > 0.0)) {
          a.wall_hist[2 * p + w] = 0.0;
          continue;
        }
        const double vn = nys * b.vy;
        double f_n = k * delta;
        if (a.cg > 0.0) f_n -= a.cg * sqrt(own.m * k) * vn;
        const double vt = -nys * (b.vx - (w == 0 ? a.uw0 : a.uw1)) - b.om * r; /* relative to the moving wall */
        double xi = wh[w];
        const double f_t = tangential_force(a.kt, a.mu, f_n, xi, vt, dt);
        a.wall_hist[2 * p + w] = xi;
        cfx += -nys * f_t;
        cfy += nys * f_n;
        ct -= r * f_t;
      }
    }
    a.cf[2 * p] = cfx;
    a.cf[2 * p + 1] = cfy;
    a.ct[p] = ct;
    after(own, cfx, cfy, ct, b);
    store_body(out, p, b);
    /* the displacement since the build, as max_disp2 */
    const double d2 = moved2(a, xb0, xb1, b.x, b.y);
    if (isnan(d2))
      m = INFINITY;
    else if (d2 > m)
      m = d2;
  }
  return team_max(t, m, shd);
}

template <class Team>
__device__ void apply_pending(const DemArgs &a, Team &t) {
  const long long np = ctl(a, 5);
  if (np < 0) return;
  const int cur = int(ctl(a, 0));
  const long long npairs = ctl(a, 1);
  const unsigned *pi = a.pi[cur], *pj = a.pj[cur];
  double *hist = a.hist[cur];
  for (long long q = t.rank(); q < np; q += t.size()) {
    const unsigned ki = unsigned(a.pending[3 * q]), kj = unsigned(a.pending[3 * q + 1]);
    const long long o = find_pair(pi, pj, npairs, ki, kj);
    if (o >= 0) {
      hist[o] = a.pending[3 * q + 2];
      a.histj[o] = a.pending[3 * q + 2];
    }
  }
  t.sync();
  if (t.leader()) a.ctl[5] = -1;
  t.sync();
}

/* Largest particle count whose per-particle arrays the kernel stages in shared
 * memory (23 words each, dynamic shared memory below 48 KB with the static part). */
#define DEM_STAGE_MAX 200

/* One LBM step: velocity-Verlet sub-steps (Dem::step_with). The half kick ending
 * sub-step s and the half kick and drift starting s + 1 run in the force pass,
 * so a sub-step costs one team barrier (the pass's); the list's update takes
 * the pass's displacements. The state ends in a.x, a.v, a.om. */
template <class Team>
__device__ void dem_body(const DemArgs &a, Team &t, unsigned *shu, double *shd) {
  const long long n = a.n;
  const long long ns = a.substeps > 0 ? a.substeps : 1;
  const double dt = 1.0 / double(ns);
  for (long long i = t.rank(); i < n; i += t.size()) {
    const long long mo = a.motion[i];
    if (mo == MOTION_FIXED) {
      a.v[2 * i] = 0.0;
      a.v[2 * i + 1] = 0.0;
      a.om[i] = 0.0;
    } else if (mo == MOTION_PRESCRIBED) {
      a.v[2 * i] = a.presc[3 * i];
      a.v[2 * i + 1] = a.presc[3 * i + 1];
      a.om[i] = a.presc[3 * i + 2];
    } else if (mo == MOTION_ROTATING) {
      a.v[2 * i] = 0.0;
      a.v[2 * i + 1] = 0.0;
    }
    a.x[2 * i] = dem_wrap_x(a.x[2 * i], a);
  }
  if (t.leader() && a.red) a.red[0] = 0ull;
  t.sync();
  /* the state is in xn, vn, omn after an odd number of force passes (flip):
   * before a rebuild (which reads x) and at the end each particle's thread
   * copies it back */
  bool flip = false;
  auto unflip = [&]() {
    if (!flip) return;
    for (long long i = t.rank(); i < n; i += t.size()) {
      a.x[2 * i] = a.xn[2 * i];
      a.x[2 * i + 1] = a.xn[2 * i + 1];
      a.v[2 * i] = a.vn[2 * i];
      a.v[2 * i + 1] = a.vn[2 * i + 1];
      a.om[i] = a.omn[i];
    }
    flip = false;
  };
  /* one force pass; `first`: the one that starts the step (no kick before the drift) */
  auto pass = [&](double h, bool first, bool more) {
    auto after = [&](const Own &o, double cfx, double cfy, double ct, Body2 &b) {
      if (!first) kick(a, o, 0.5 * dt, cfx, cfy, ct, b);
      if (more) kick_drift(a, o, dt, cfx, cfy, ct, b);
    };
    const double d2 = flip ? force_pass<true>(a, t, h, shd, after) : force_pass<false>(a, t, h, shd, after);
    if (!Team::pair_pass) flip = !flip; /* one block updates in place */
    return d2;
  };
  /* PairList::update with the displacements d2 of the state in x (or xn) */
  auto list_update = [&](double d2) {
    const bool built = ctl(a, 2) != 0;
    const double hs = 0.5 * a.skin;
    if (built && d2 <= hs * hs) return;
    if (flip) {
      unflip();
      t.sync();
    }
    update(a, t, shu, d2);
  };
  list_update(ctl(a, 2) != 0 ? max_disp2(a, t, shd) : 0.0);
  if (ctl(a, 4) == 0) {
    apply_pending(a, t);
    double d2 = pass(0.0, true, true);
    for (long long k = 0; k < ns; k++) {
      list_update(d2);
      if (ctl(a, 4) != 0) break;
      d2 = pass(dt, false, k + 1 < ns);
    }
  }
  unflip();
}

__device__ void write_states(const DemArgs &a, long long r0, long long rs) {
  for (long long i = r0; i < a.n; i += rs) {
    ParticleState st;
    st.x = a.x[2 * i];
    st.y = a.x[2 * i + 1];
    st.vx = a.v[2 * i];
    st.vy = a.v[2 * i + 1];
    st.omega = a.om[i];
    st.radius = a.rad[i];
    a.state[i] = st;
  }
}

/* dem_body of one block, compiled once for dem_step's two paths (its register
 * allocation apart from the staging's) */
__device__ __noinline__ void dem_body_block(const DemArgs &a, unsigned *shu, double *shd) {
  BlockTeam t;
  dem_body(a, t, shu, shd);
}

/* Copies `len` words between global and shared memory, block-wide. */
template <typename W>
__device__ __forceinline__ void copy_words(W *dst, const W *src, long long len) {
  for (long long k = threadIdx.x; k < len; k += blockDim.x) dst[k] = src[k];
}

/* One LBM step of DEM sub-steps in one block. With `stage` (n <= DEM_STAGE_MAX,
 * dynamic shared memory of 23 n words), the per-particle arrays live in shared
 * memory during the step (the same code runs on them through generic pointers),
 * which removes the L2 round trips between the phases. */
extern "C" __global__ void __launch_bounds__(DEM_THREADS, 1) dem_step(const DemArgs a, int stage) {
  __shared__ unsigned shu[DEM_THREADS];
  __shared__ double shd[DEM_THREADS];
  DEM_DYNAMIC_SHARED(dyn);
  grid_dependency();
  const long long n = a.n;
  if (stage && n <= DEM_STAGE_MAX) {
    DemArgs b = a;
    double *w = dyn;
    double *x = w, *v = w + 2 * n, *om = w + 4 * n, *rad = w + 5 * n, *dens = w + 6 * n;
    long long *mot = reinterpret_cast<long long *>(w + 7 * n);
    double *hf = w + 8 * n, *ht = w + 10 * n, *cf = w + 11 * n, *ct = w + 13 * n, *wh = w + 14 * n,
           *xb = w + 16 * n, *xn = w + 18 * n, *vn = w + 20 * n, *omn = w + 22 * n;
    copy_words(x, a.x, 2 * n);
    copy_words(v, a.v, 2 * n);
    copy_words(om, a.om, n);
    copy_words(rad, a.rad, n);
    copy_words(dens, a.dens, n);
    copy_words(mot, a.motion, n);
    copy_words(hf, a.hforce, 2 * n);
    copy_words(ht, a.htorque, n);
    copy_words(cf, a.cf, 2 * n);
    copy_words(ct, a.ct, n);
    copy_words(wh, a.wall_hist, 2 * n);
    copy_words(xb, a.xb, 2 * n);
    __syncthreads();
    b.x = x;
    b.v = v;
    b.om = om;
    b.rad = rad;
    b.dens = dens;
    b.motion = mot;
    b.hforce = hf;
    b.htorque = ht;
    b.cf = cf;
    b.ct = ct;
    b.wall_hist = wh;
    b.xb = xb;
    b.xn = xn;
    b.vn = vn;
    b.omn = omn;
    b.red = nullptr;
    dem_body_block(b, shu, shd);
    __syncthreads();
    copy_words(a.x, x, 2 * n);
    copy_words(a.v, v, 2 * n);
    copy_words(a.om, om, n);
    copy_words(a.cf, cf, 2 * n);
    copy_words(a.ct, ct, n);
    copy_words(a.wall_hist, wh, 2 * n);
    copy_words(a.xb, xb, 2 * n);
  } else {
    DemArgs b = a;
    b.red = nullptr;
    dem_body_block(b, shu, shd);
  }
  __syncthreads();
  write_states(a, threadIdx.x, blockDim.x);
}

/* The same step on a cooperative grid of DEM_GRID_THREADS-thread blocks, all
 * resident (the host sizes the grid from the occupancy): at most 168 registers,
 * three blocks of 128 a multiprocessor, so that a card holds a thread a
 * particle up to about 50 000 particles. */
extern "C" __global__ void __launch_bounds__(DEM_GRID_THREADS, 3) dem_step_grid(const DemArgs a) {
  __shared__ unsigned shu[DEM_GRID_THREADS];
  __shared__ double shd[DEM_GRID_THREADS];
  GridTeam t{a.red, a.part, a.bar, 0};
  dem_body(a, t, shu, shd);
  t.sync();
  write_states(a, t.rank(), t.size());
}
