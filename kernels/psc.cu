/* Partially saturated cells (Noble & Torczynski 1998) on the GPU; CPU twins in
 * src/cpu/psc.rs and src/particles/geometry.rs.
 *
 * Mapping, one block per particle over its bounding box:
 *   psc_clear           zeroes the raw counts of the previous mapping's boxes,
 *                       only when no reduce_particle_forces did since (which
 *                       zeroes them as it goes: one launch less per step);
 *   map_solid_fraction  zeroes the final counts of the particle's previous box,
 *                       then the solid fraction of each box cell (exact, polygon or
 *                       supersample, as geometry::FractionEval::fraction) and a raw
 *                       slot claimed with an integer atomicAdd (order of arrival is
 *                       not deterministic; a third particle goes to an overflow list);
 *   psc_finalize        the particle with the lowest id among a cell's candidates
 *                       re-inserts them in id order with the CPU's rule (at most
 *                       PSC_SLOTS, a further one replaces the smallest fraction if
 *                       larger), so the final slots do not depend on arrival order;
 * then, each step, psc_collide (the cell's slot-0 particle's block redoes the cell
 * from f with the PSC operator, writing f_next and per-slot force and torque;
 * spheres: psc_collide3, a thread per covered cell of psc_finalize's list) and
 * reduce_particle_forces (box cells in row-major order, a fixed assignment to
 * threads and a fixed shared-memory tree: no float atomics, bit-reproducible).
 *
 * Arguments: one struct of buffers and scalars, PscArgs, declared in params.h
 * (mirrored by bindgen into src/params.rs); psc_collide and stream_collide_psc
 * take the fluid's LbmParams and buffers besides. */
#include "common.cuh"

#define PSC_MIN_FRACTION 1e-14
#define PSC_MAX_SIDES 128
#define PSC_CAND 8

/* ---- geometry (double precision, as src/particles/geometry.rs) ---- */

__device__ __forceinline__ double half_chord(double r, double x) { return sqrt(fmax((r - x) * (r + x), 0.0)); }

__device__ __forceinline__ double circle_strip_integral(double r, double a, double ha, double b, double hb) {
  double dtheta = atan2(b * ha - a * hb, ha * hb + a * b);
  if (dtheta < -0.5 * M_PI) dtheta += 2.0 * M_PI;
  return 0.5 * (b * hb - a * ha + r * r * fmax(dtheta, 0.0));
}

__device__ double circle_rect_area(double cx, double cy, double r, double x0, double y0, double x1, double y1) {
  if (isnan(r) || r <= 0.0 || x1 <= x0 || y1 <= y0) return 0.0;
  const double ya = y0 - cy, yb = y1 - cy;
  if (ya >= r || yb <= -r) return 0.0;
  const double lo = fmax(x0 - cx, -r);
  const double hi = fmin(x1 - cx, r);
  if (hi <= lo) return 0.0;
  double bp[6];
  int nb = 0;
  bp[nb++] = lo;
  const double ys[2] = {ya, yb};
  for (int q = 0; q < 2; q++) {
    const double y = ys[q];
    if (fabs(y) <= r) {
      const double s = half_chord(r, y);
      if (-s > lo && -s < hi) bp[nb++] = -s;
      if (s > lo && s < hi) bp[nb++] = s;
    }
  }
  bp[nb++] = hi;
  /* insertion sort (finite values: the order of total_cmp) */
  for (int a = 1; a < nb; a++) {
    const double v = bp[a];
    int b = a - 1;
    while (b >= 0 && bp[b] > v) {
      bp[b + 1] = bp[b];
      b--;
    }
    bp[b + 1] = v;
  }
  double area = 0.0;
  double h_prev = half_chord(r, bp[0]);
  for (int k = 1; k < nb; k++) {
    const double a = bp[k - 1], b = bp[k];
    const double hb = half_chord(r, b);
    const double ha = h_prev;
    h_prev = hb;
    if (b <= a) continue;
    const double m = 0.5 * (a + b);
    const double hm = half_chord(r, m);
    const bool top_is_circle = hm < yb;
    const bool bot_is_circle = -hm > ya;
    if (fmin(hm, yb) <= fmax(-hm, ya)) continue;
    const double w = b - a;
    if (!top_is_circle && !bot_is_circle)
      area += (yb - ya) * w;
    else if (top_is_circle && !bot_is_circle)
      area += circle_strip_integral(r, a, ha, b, hb) - ya * w;
    else if (!top_is_circle && bot_is_circle)
      area += yb * w + circle_strip_integral(r, a, ha, b, hb);
    else
      area += 2.0 * circle_strip_integral(r, a, ha, b, hb);
  }
  return fmax(area, 0.0);
}

/* One Sutherland-Hodgman pass (geometry::clip_half_plane). */
__device__ __forceinline__ int clip_half_plane(const double2 *src, int ns, double2 *dst, int axis, double bound,
                                               bool keep_below) {
  if (ns == 0) return 0;
  int nd = 0;
  double2 s = src[ns - 1];
#define PSC_COORD(p) (axis == 0 ? (p).x : (p).y)
#define PSC_INSIDE(p) (keep_below ? PSC_COORD(p) <= bound : PSC_COORD(p) >= bound)
  bool s_in = PSC_INSIDE(s);
  for (int k = 0; k < ns; k++) {
    const double2 e = src[k];
    const bool e_in = PSC_INSIDE(e);
    if (e_in != s_in) {
      const double t = (bound - PSC_COORD(s)) / (PSC_COORD(e) - PSC_COORD(s));
      double2 q;
      if (axis == 0) {
        q.x = bound;
        q.y = s.y + t * (e.y - s.y);
      } else {
        q.y = bound;
        q.x = s.x + t * (e.x - s.x);
      }
      dst[nd++] = q;
    }
    if (e_in) dst[nd++] = e;
    s = e;
    s_in = e_in;
  }
#undef PSC_INSIDE
#undef PSC_COORD
  return nd;
}

__device__ double clipped_polygon_area(const double2 *verts, int nv, double x0, double y0, double x1, double y1) {
  double2 a[PSC_MAX_SIDES + 8], b[PSC_MAX_SIDES + 8];
  int na = clip_half_plane(verts, nv, a, 0, x0, false);
  int nb = clip_half_plane(a, na, b, 0, x1, true);
  na = clip_half_plane(b, nb, a, 1, y0, false);
  nb = clip_half_plane(a, na, b, 1, y1, true);
  if (nb < 3) return 0.0;
  double twice = 0.0;
  for (int k = 0; k < nb; k++) {
    const double2 p = b[k];
    const double2 q = b[(k + 1) % nb];
    twice += p.x * q.y - q.x * p.y;
  }
  return fmax(0.5 * twice, 0.0);
}

__device__ double supersample_rect_area(double cx, double cy, double r, unsigned n, double x0, double y0, double x1,
                                        double y1) {
  if (isnan(r) || r <= 0.0 || x1 <= x0 || y1 <= y0) return 0.0;
  if (n < 1) n = 1;
  const double nf = double(n);
  const double hx = (x1 - x0) / nf, hy = (y1 - y0) / nf;
  const double r2 = r * r;
  unsigned long long count = 0;
  for (unsigned j = 0; j < n; j++) {
    const double dy = y0 + (double(j) + 0.5) * hy - cy;
    const double rem = r2 - dy * dy;
    if (rem < 0.0) continue;
    for (unsigned i = 0; i < n; i++) {
      const double dx = x0 + (double(i) + 0.5) * hx - cx;
      if (dx * dx <= rem) count++;
    }
  }
  return double(count) / (nf * nf) * ((x1 - x0) * (y1 - y0));
}

/* Liang-Barsky step: the segment's t range under the constraint pv * t <= qv,
 * with 1 / pv given (an empty range: t0 > t1). */
__device__ __forceinline__ void clip_range(double pv, double inv, double qv, double &t0, double &t1) {
  if (pv == 0.0) {
    if (qv < 0.0) t0 = 2.0;
  } else if (pv < 0.0) {
    t0 = fmax(t0, qv * inv);
  } else {
    t1 = fmin(t1, qv * inv);
  }
}

/* Polygon area of a cell, the fast way (FRACTION_POLYGON_SECTORS), in registers: Green's
 * theorem, area = 1/2 of the sum of a x b over the directed pieces (a -> b) of
 * the intersection's boundary, which are the polygon edges' pieces inside the
 * cell and the cell edges' pieces inside the polygon, each counter-clockwise
 * about its own region (a piece on both boundaries, the regions on the same
 * side, counts once, as a polygon edge). The convex polygon holds its centre, so a point in the
 * angular sector of edge k is inside it iff on the inner side of edge k: a cell
 * (relative to the centre) that does not hold the centre needs only the edges of
 * the sectors its corners span (widened by a thousandth of a sector on each side
 * for round-off; an extra edge changes nothing), a few instead of all of them. Equal to the CPU's
 * Sutherland-Hodgman clipping (clipped_polygon_area) up to round-off. The sector
 * indices come from single-precision angles: their error (~1e-6 rad) is far inside
 * the margin (1e-3 of 2 pi / nv); the areas themselves are double. `edge` holds
 * each edge's vector (ex, ey) and `inv` its reciprocals (1/ex, 1/ey). */
__device__ double polygon_cell_area(const double2 *verts, const double2 *edge, const double2 *inv, int nv, double x0,
                                    double y0, double x1, double y1) {
  int k0 = 0, k1 = nv - 1;
  if (!(x0 <= 0.0 && x1 >= 0.0 && y0 <= 0.0 && y1 >= 0.0)) {
    const float pi = 3.14159265358979f;
    const float dphi = 2.0f * pi / float(nv);
    const float tc = atan2f(float(0.5 * (y0 + y1)), float(0.5 * (x0 + x1)));
    float lo = 0.0f, hi = 0.0f;
    const double cxs[4] = {x0, x1, x1, x0}, cys[4] = {y0, y0, y1, y1};
#pragma unroll
    for (int c = 0; c < 4; c++) {
      float d = atan2f(float(cys[c]), float(cxs[c])) - tc;
      if (d > pi) d -= 2.0f * pi;
      if (d < -pi) d += 2.0f * pi;
      lo = fminf(lo, d);
      hi = fmaxf(hi, d);
    }
    /* a thousandth of a sector either side: the float angles err by about
     * 1e-6 rad (1e-5 of a sector at 128 sides), a sector is 2 pi / nv */
    const int a = int(floorf((tc + lo) / dphi - 1e-3f));
    const int b = int(floorf((tc + hi) / dphi + 1e-3f));
    if (b - a + 1 < nv) {
      k0 = a;
      k1 = b;
    }
  }
  const double w = x1 - x0, h = y1 - y0;
  /* the cell's edges, counter-clockwise: start, unit direction, length; the
   * range [lo, hi] of the length parameter inside the polygon */
  const double sx[4] = {x0, x1, x1, x0}, sy[4] = {y0, y0, y1, y1};
  const double dx[4] = {1.0, 0.0, -1.0, 0.0}, dy[4] = {0.0, 1.0, 0.0, -1.0};
  double rlo[4] = {0.0, 0.0, 0.0, 0.0}, rhi[4] = {w, h, w, h};
  double twice = 0.0;
  /* the edges k0 .. k1 modulo nv, the index kept in [0, nv) as it advances
   * (no division in the loop) */
  int k = ((k0 % nv) + nv) % nv;
  for (int kk = k0; kk <= k1; kk++, k = k + 1 == nv ? 0 : k + 1) {
    const double2 p = verts[k], e = edge[k], ie = inv[k];
    /* polygon edge p + t e, t in [0, 1], inside the closed cell */
    double t0 = 0.0, t1 = 1.0;
    clip_range(-e.x, -ie.x, p.x - x0, t0, t1);
    clip_range(e.x, ie.x, x1 - p.x, t0, t1);
    clip_range(-e.y, -ie.y, p.y - y0, t0, t1);
    clip_range(e.y, ie.y, y1 - p.y, t0, t1);
    if (t0 < t1) {
      const double ax = p.x + t0 * e.x, ay = p.y + t0 * e.y;
      const double bx = p.x + t1 * e.x, by = p.y + t1 * e.y;
      twice += ax * by - ay * bx;
    }
    /* cell edge s + u d inside the half-plane of edge k:
     * e x (s + u d - p) = s0 + u (e x d) > 0 */
#pragma unroll
    for (int m = 0; m < 4; m++) {
      const double s0 = e.x * (sy[m] - p.y) - e.y * (sx[m] - p.x);
      /* e x d, and its reciprocal, for d = (1,0), (0,1), (-1,0), (0,-1) */
      const double ds = m == 0 ? -e.y : m == 1 ? e.x : m == 2 ? e.y : -e.x;
      const double ids = m == 0 ? -ie.y : m == 1 ? ie.x : m == 2 ? ie.y : -ie.x;
      /* s0 + u ds >= 0 */
      if (ds == 0.0) {
        /* along the edge's line: outside, or on the boundary in the polygon
         * edge's direction (that piece is the polygon edge's); on it in the
         * opposite direction the two pieces cancel */
        const double de = m == 0 ? e.x : m == 1 ? e.y : m == 2 ? -e.x : -e.y;
        if (s0 < 0.0 || (s0 == 0.0 && de > 0.0)) rhi[m] = -1.0;
      } else if (ds > 0.0) {
        rlo[m] = fmax(rlo[m], -s0 * ids);
      } else {
        rhi[m] = fmin(rhi[m], -s0 * ids);
      }
    }
  }
#pragma unroll
  for (int m = 0; m < 4; m++) {
    if (rlo[m] < rhi[m]) {
      const double ax = sx[m] + rlo[m] * dx[m], ay = sy[m] + rlo[m] * dy[m];
      const double bx = sx[m] + rhi[m] * dx[m], by = sy[m] + rhi[m] * dy[m];
      twice += ax * by - ay * bx;
    }
  }
  return fmax(0.5 * twice, 0.0);
}

/* geometry::FractionEval::fraction for the unit cell with lower-left corner
 * (x0, y0) is cell_trivial, then cell_area where that is -1.
 * The fraction of the cell [x0, x0 + 1] x [y0, y0 + 1] where it needs no area:
 * 0 wholly outside the disk, 1 wholly inside the shape's inscribed circle
 * (`inner`, 0 for none); -1 where cell_area must compute it. */
__device__ __forceinline__ double cell_trivial(double inner, double cx, double cy, double r, double x0, double y0) {
  if (isnan(r) || r <= 0.0) return 0.0;
  const double x1 = x0 + 1.0, y1 = y0 + 1.0;
  const double nxd = fabs(cx - fmin(fmax(cx, x0), x1));
  const double nyd = fabs(cy - fmin(fmax(cy, y0), y1));
  if (nxd * nxd + nyd * nyd >= r * r) return 0.0;
  const double fxd = fmax(fabs(cx - x0), fabs(cx - x1));
  const double fyd = fmax(fabs(cy - y0), fabs(cy - y1));
  if (inner > 0.0 && fxd * fxd + fyd * fyd <= inner * inner) return 1.0;
  return -1.0;
}

/* The fraction of a cell that cell_trivial could not decide (-1): its area. */
__device__ double cell_area(int method, unsigned arg, const double2 *verts, const double2 *edge, const double2 *inv,
                            int nv, double cx, double cy, double r, double x0, double y0) {
  const double x1 = x0 + 1.0, y1 = y0 + 1.0;
  double a;
  if (method == FRACTION_EXACT)
    a = circle_rect_area(cx, cy, r, x0, y0, x1, y1);
  else if (method == FRACTION_POLYGON)
    a = clipped_polygon_area(verts, nv, x0 - cx, y0 - cy, x1 - cx, y1 - cy);
  else if (method == FRACTION_POLYGON_SECTORS)
    a = polygon_cell_area(verts, edge, inv, nv, x0 - cx, y0 - cy, x1 - cx, y1 - cy);
  else
    a = supersample_rect_area(cx, cy, r, arg, x0, y0, x1, y1);
  return fmin(fmax(a, 0.0), 1.0);
}

/* A particle's box of cells: lower corner (x0, y0, z0), unwrapped along a
 * periodic axis, and its extent (w, h, d); a disk's has z0 = 0, d = 1. Stored
 * as two int4 per particle in PscArgs::bbox ((x0, y0, z0, w), (h, d, 0, 0)).
 * Its cells are visited x fastest, then y, then z, as the CPU's mapping visits
 * them. */
struct PscBox {
  int x0, y0, z0, w, h, d;
};

__device__ __forceinline__ PscBox load_box(const PscArgs &a, int p) {
  const int4 u = a.bbox[2 * p], v = a.bbox[2 * p + 1];
  PscBox b = {u.x, u.y, u.z, u.w, v.x, v.y};
  return b;
}

__device__ __forceinline__ void store_box(const PscArgs &a, int p, const PscBox &b) {
  a.bbox[2 * p] = make_int4(b.x0, b.y0, b.z0, b.w);
  a.bbox[2 * p + 1] = make_int4(b.h, b.d, 0, 0);
}

__device__ __forceinline__ int box_cells(const PscBox &b) { return b.w * b.h * b.d; }

__device__ __forceinline__ int wrap_axis(int v, int n) {
  int w = v % n;
  return w < 0 ? w + n : w;
}

/* the lattice index of the box's k-th cell (wrapped: a no-op on a clipped axis) */
__device__ __forceinline__ size_t box_cell(const PscBox &b, const PscArgs &a, int k) {
  const int x = wrap_axis(b.x0 + k % b.w, a.nx);
  const int nz = a.nz > 1 ? a.nz : 1;
  const int y = wrap_axis(b.y0 + (k / b.w) % b.h, a.ny);
  const int z = wrap_axis(b.z0 + k / (b.w * b.h), nz);
  return (size_t(z) * a.ny + y) * a.nx + x;
}

/* Bounding box of a disk as geometry::covered_cells visits it: x unwrapped (x0..x0+w-1,
 * clipped to the lattice when x is not periodic), rows clipped to [0, ny). */
__device__ __forceinline__ PscBox disk_box(const ParticleState &s, int nx, int ny, int periodic) {
  PscBox b = {0, 0, 0, 0, 0, 1};
  if (isnan(s.radius) || s.radius <= 0.0 || !isfinite(s.x) || !isfinite(s.y)) return b;
  long long xa = (long long)floor(s.x - s.radius);
  long long xb = (long long)ceil(s.x + s.radius) - 1;
  long long ya = (long long)floor(s.y - s.radius);
  long long yb = (long long)ceil(s.y + s.radius) - 1;
  if (ya < 0) ya = 0;
  if (yb > ny - 1) yb = ny - 1;
  if (!periodic) {
    if (xa < 0) xa = 0;
    if (xb > nx - 1) xb = nx - 1;
  }
  if (xb < xa || yb < ya) return b;
  b.x0 = int(xa);
  b.y0 = int(ya);
  b.w = int(xb - xa + 1);
  b.h = int(yb - ya + 1);
  return b;
}

/* ---- mapping ---- */

/* The arrays of PscArgs in the lattice precision T: declared void in params.h
 * (one struct for both precisions), filled by the host from buffers of the T of
 * the kernel's suffix. */
template <typename T>
struct PscReal {
  T *raw_eps, *ovf_eps, *eps, *slot_force;
  __device__ __forceinline__ explicit PscReal(const PscArgs &a)
      : raw_eps(static_cast<T *>(a.raw_eps)), ovf_eps(static_cast<T *>(a.ovf_eps)), eps(static_cast<T *>(a.eps)),
        slot_force(static_cast<T *>(a.slot_force)) {}
};

extern "C" __global__ void psc_clear(const PscArgs a) {
  grid_dependency();
  const int p = blockIdx.x;
  if (p >= a.np) return;
  if (p == 0 && threadIdx.x == 0) *a.ovf_n = 0;
  const PscBox b = load_box(a, p);
  const int cells = box_cells(b);
  for (int k = threadIdx.x; k < cells; k += blockDim.x) {
    const size_t c = box_cell(b, a, k);
    a.raw_count[c] = 0;
    a.count[c] = 0;
  }
}

/* A candidate (particle p, fraction e) of cell c: a raw slot claimed with an
 * integer atomicAdd, or the overflow list beyond PSC_SLOTS. */
template <typename T>
__device__ __forceinline__ void add_raw_slot(const PscArgs &a, const PscReal<T> &r, size_t c, int p, double e) {
  const unsigned slot = atomicAdd(&a.raw_count[c], 1u);
  if (slot < PSC_SLOTS) {
    a.raw_pid[PSC_SLOTS * c + slot] = unsigned(p);
    r.raw_eps[PSC_SLOTS * c + slot] = T(e);
  } else {
    const unsigned o = atomicAdd(a.ovf_n, 1u);
    if (o < a.ovf_cap) {
      a.ovf_cell[o] = unsigned(c);
      a.ovf_pid[o] = unsigned(p);
      r.ovf_eps[o] = T(e);
    }
  }
}

template <typename T>
__device__ void map_solid_fraction_impl(const PscArgs &a) {
  __shared__ double2 verts[PSC_MAX_SIDES], edge[PSC_MAX_SIDES], inv[PSC_MAX_SIDES];
  const PscReal<T> r(a);
  const int p = blockIdx.x;
  if (p >= a.np) return;
  /* psc_finalize_cells counts the covered cells */
  if (p == 0 && threadIdx.x == 0) a.ovf_n[2] = 0;
  /* the final counts of the previous box (psc_finalize, next, writes only the
   * covered cells'; psc_finalize_cells writes every cell's) */
  if (a.list_covered < 2) {
    const PscBox ob = load_box(a, p);
    for (int k = threadIdx.x; k < box_cells(ob); k += blockDim.x) a.count[box_cell(ob, a, k)] = 0;
    __syncthreads();
  }
  const ParticleState s = a.state[p];
  const PscBox b = disk_box(s, a.nx, a.ny, a.periodic);
  if (threadIdx.x == 0) store_box(a, p, b);
  int nv = 0;
  double inner = 0.0;
  if (a.method == FRACTION_POLYGON || a.method == FRACTION_POLYGON_SECTORS) {
    nv = int(a.method_arg < 3 ? 3 : a.method_arg);
    /* r times the host's (cos, sin): geometry::polygon_vertices to the bit */
    for (int k = threadIdx.x; k < nv; k += blockDim.x)
      verts[k] = make_double2(s.radius * a.poly[2 * k], s.radius * a.poly[2 * k + 1]);
    inner = s.radius * a.poly_inner;
    __syncthreads();
    if (a.method == FRACTION_POLYGON_SECTORS) {
      for (int k = threadIdx.x; k < nv; k += blockDim.x) {
        const double2 v = verts[k], w = verts[(k + 1) % nv];
        edge[k] = make_double2(w.x - v.x, w.y - v.y);
        inv[k] = make_double2(1.0 / (w.x - v.x), 1.0 / (w.y - v.y));
      }
      __syncthreads();
    }
  } else if (a.method == FRACTION_EXACT) {
    inner = s.radius;
  }
  /* The cells wholly outside or inside take no area; those on the rim are
   * queued in shared memory, then computed by the first threads of the block
   * once the box is done or the queue could not take another round, so that
   * the rim's costly areas run on full warps (a cell's fraction and its slot
   * do not depend on the order; the finalize sorts a cell's slots). */
  __shared__ int rim[PART_THREADS];
  __shared__ unsigned n_rim;
  if (threadIdx.x == 0) n_rim = 0;
  __syncthreads();
  const int cells = box_cells(b);
  /* the cells queued at most since the queue was last emptied */
  unsigned queued = 0;
  for (int base = 0; base < cells; base += blockDim.x) {
    const int k = base + int(threadIdx.x);
    if (k < cells) {
      const double e = cell_trivial(inner, s.x, s.y, s.radius, double(b.x0 + k % b.w), double(b.y0 + k / b.w));
      if (e < 0.0)
        rim[atomicAdd(&n_rim, 1u)] = k;
      else if (e >= PSC_MIN_FRACTION)
        add_raw_slot<T>(a, r, box_cell(b, a, k), p, e);
    }
    __syncthreads();
    queued += blockDim.x;
    if (base + int(blockDim.x) < cells && queued + blockDim.x <= PART_THREADS) continue;
    for (unsigned j = threadIdx.x; j < n_rim; j += blockDim.x) {
      const int kr = rim[j];
      /* cell_trivial found it on the rim: its area */
      const double e = cell_area(a.method, a.method_arg, verts, edge, inv, nv, s.x, s.y, s.radius,
                                 double(b.x0 + kr % b.w), double(b.y0 + kr / b.w));
      if (e >= PSC_MIN_FRACTION) add_raw_slot<T>(a, r, box_cell(b, a, kr), p, e);
    }
    __syncthreads();
    if (threadIdx.x == 0) n_rim = 0;
    __syncthreads();
    queued = 0;
  }
}

/* The final slots of cell c (raw_count rc > 0): the candidates sorted by id,
 * inserted with cpu::psc::map_solid_fraction's rule; their count (at least 1),
 * which the caller stores. With p >= 0 only if particle p is the cell's
 * lowest-id candidate (psc_finalize: a block per particle), -1 otherwise. */
template <typename T>
__device__ int finalize_slots(const PscArgs &a, const PscReal<T> &r, size_t c, unsigned rc, unsigned no, int p) {
  if (rc <= PSC_SLOTS) {
    /* all of them fit (most cells have one): sorted by id in registers, the
     * empty slots (id 0xffffffff) last, as the general rule below leaves them */
    unsigned qp[PSC_SLOTS];
    T qe[PSC_SLOTS];
#pragma unroll
    for (int s = 0; s < PSC_SLOTS; s++) {
      const bool has = unsigned(s) < rc;
      qp[s] = has ? a.raw_pid[PSC_SLOTS * c + s] : 0xffffffffu;
      qe[s] = has ? r.raw_eps[PSC_SLOTS * c + s] : T(0);
    }
#pragma unroll
    for (int i = 0; i + 1 < PSC_SLOTS; i++)
#pragma unroll
      for (int j = 0; j + 1 < PSC_SLOTS - i; j++)
        if (qp[j] > qp[j + 1]) {
          const unsigned tp = qp[j];
          qp[j] = qp[j + 1];
          qp[j + 1] = tp;
          const T te = qe[j];
          qe[j] = qe[j + 1];
          qe[j + 1] = te;
        }
    if (p >= 0 && qp[0] != unsigned(p)) return -1;
#pragma unroll
    for (int s = 0; s < PSC_SLOTS; s++) {
      a.pid[PSC_SLOTS * c + s] = qp[s];
      r.eps[PSC_SLOTS * c + s] = qe[s];
    }
    return int(rc);
  }
  unsigned cp[PSC_CAND];
  T ce[PSC_CAND];
  int nc = 0;
  for (unsigned s = 0; s < min(rc, unsigned(PSC_SLOTS)); s++) {
    cp[nc] = a.raw_pid[PSC_SLOTS * c + s];
    ce[nc] = r.raw_eps[PSC_SLOTS * c + s];
    nc++;
  }
  if (rc > PSC_SLOTS) {
    for (unsigned o = 0; o < no && nc < PSC_CAND; o++) {
      if (a.ovf_cell[o] == unsigned(c)) {
        cp[nc] = a.ovf_pid[o];
        ce[nc] = r.ovf_eps[o];
        nc++;
      }
    }
  }
  unsigned lowest = 0xffffffffu;
  for (int i = 0; i < nc; i++) lowest = min(lowest, cp[i]);
  if (p >= 0 && lowest != unsigned(p)) return -1;
  /* sort by id */
  for (int i = 1; i < nc; i++) {
    const unsigned vp = cp[i];
    const T ve = ce[i];
    int q = i - 1;
    while (q >= 0 && cp[q] > vp) {
      cp[q + 1] = cp[q];
      ce[q + 1] = ce[q];
      q--;
    }
    cp[q + 1] = vp;
    ce[q + 1] = ve;
  }
  unsigned sp[PSC_SLOTS];
  T se[PSC_SLOTS];
  int ns = 0;
  for (int i = 0; i < nc; i++) {
    if (ns < PSC_SLOTS) {
      sp[ns] = cp[i];
      se[ns] = ce[i];
      ns++;
    } else {
      int smin = 0;
      T emin = se[0];
      for (int s = 1; s < PSC_SLOTS; s++)
        if (se[s] < emin) {
          smin = s;
          emin = se[s];
        }
      if (ce[i] > emin) {
        for (int s = smin; s < PSC_SLOTS - 1; s++) {
          sp[s] = sp[s + 1];
          se[s] = se[s + 1];
        }
        sp[PSC_SLOTS - 1] = cp[i];
        se[PSC_SLOTS - 1] = ce[i];
      }
    }
  }
  for (int s = 0; s < PSC_SLOTS; s++) {
    a.pid[PSC_SLOTS * c + s] = s < ns ? sp[s] : 0xffffffffu;
    r.eps[PSC_SLOTS * c + s] = s < ns ? se[s] : T(0);
  }
  return ns;
}

/* Final slots of each covered cell, written by the block of the cell's lowest-id
 * candidate (finalize_slots); with list_covered = 1 (spheres) the block also appends
 * the cell to psc_collide3's list: in rounds of blockDim.x cells, a block's
 * covered cells get their places by one integer atomicAdd (the order of the
 * list decides nothing). */
template <typename T>
__device__ void psc_finalize_impl(const PscArgs &a) {
  __shared__ unsigned cov[PART_THREADS], ncov, cov_base;
  const PscReal<T> r(a);
  const int p = blockIdx.x;
  if (p >= a.np) return;
  const PscBox b = load_box(a, p);
  const int cells = box_cells(b);
  const unsigned no = min(a.ovf_n[0], a.ovf_cap);
  /* the entry count of this mapping, for the host's overflow check (ovf_n[0] is
   * zeroed by the reduction or psc_clear before the next mapping) */
  if (p == 0 && threadIdx.x == 0) a.ovf_n[1] = a.ovf_n[0];
  for (int k0 = 0; k0 < cells; k0 += blockDim.x) {
    if (threadIdx.x == 0) ncov = 0;
    __syncthreads();
    const int k = k0 + int(threadIdx.x);
    if (k < cells) {
      const size_t c = box_cell(b, a, k);
      const unsigned rc = a.raw_count[c];
      if (rc > 0) {
        const int ns = finalize_slots<T>(a, r, c, rc, no, p);
        if (ns > 0) {
          a.count[c] = (unsigned char)ns;
          if (a.list_covered == 1) cov[atomicAdd(&ncov, 1u)] = unsigned(c);
        }
      }
    }
    __syncthreads();
    if (a.list_covered != 1) continue;
    if (threadIdx.x == 0 && ncov > 0) cov_base = atomicAdd(&a.ovf_n[2], ncov);
    __syncthreads();
    for (unsigned q = threadIdx.x; q < ncov; q += blockDim.x) a.covered[cov_base + q] = cov[q];
    __syncthreads();
  }
}

/* ---- collision ---- */

template <typename T>
__device__ __forceinline__ T psc_weight(int weight, T tau, T e) {
  if (weight == PSC_WEIGHT_EPS) return e;
  const T t = tau - T(0.5);
  return e * t / ((T(1) - e) + t);
}

template <typename T, bool FORCE>
__device__ void psc_node(const Lp<T> &p, T tau, int weight, int op, const T fi[Q], int x, int y, int k,
                         const unsigned *__restrict__ sp, const T *__restrict__ se,
                         const ParticleState *__restrict__ st, int periodic, T out[Q], T *__restrict__ sf) {
  T drho, rho, ux, uy;
  macroscopic(p, fi, drho, rho, ux, uy);
  /* few values live across the slots (registers decide the fused pass's
   * occupancy): a slot's weight is recomputed from its fraction, the fluid's
   * non-equilibrium kept instead of its equilibrium, each slot's force stored
   * as it is found; the same operations, in the same order, as before */
  T btot = T(0);
  for (int s = 0; s < k; s++) btot += psc_weight<T>(weight, tau, __ldg(&se[s]));
  const T scale = btot > T(1) ? T(1) / btot : T(1);
  const T bb = btot * scale;
  /* the fluid collision's weight: 1 - B, or 1 in the paper's printed form */
  const T wf = op == PSC_OPERATOR_PRINTED ? T(1) : T(1) - bb;
  T neq[Q];
  {
    T delta[Q];
    collision_delta<T, FORCE>(p, fi, drho, rho, ux, uy, delta);
#pragma unroll
    for (int i = 0; i < Q; i++) {
      out[i] = fi[i] + wf * delta[i];
      neq[i] = fi[i] - seq<T>(i, drho, rho, ux, uy);
    }
  }
  const double xc = double(x) + 0.5, yc = double(y) + 0.5;
  for (int s = 0; s < k; s++) {
    const T b = psc_weight<T>(weight, tau, __ldg(&se[s])) * scale;
    const ParticleState q = st[__ldg(&sp[s])];
    double rxd = xc - q.x;
    if (periodic) rxd -= double(p.nx) * round(rxd / double(p.nx));
    const double ryd = yc - q.y;
    const T vx = T(q.vx - q.omega * ryd), vy = T(q.vy + q.omega * rxd);
    const T rx = T(rxd), ry = T(ryd);
    T fx = T(0), fy = T(0);
#pragma unroll
    for (int i = 0; i < Q; i++) {
      const int j = OPP(i);
      const T om = neq[j] - (fi[i] - seq<T>(i, drho, rho, vx, vy)); /* centred: the w_i cancel */
      const T d = b * om;
      out[i] += d;
      fx -= d * T(CX(i));
      fy -= d * T(CY(i));
    }
    if (FORCE) { /* B_s F: the body force on the solid part of the cell (cpu::psc::psc_node) */
      fx += b * p.fx;
      fy += b * p.fy;
    }
    sf[3 * s] = fx;
    sf[3 * s + 1] = fy;
    sf[3 * s + 2] = rx * fy - ry * fx;
  }
}

/* One covered cell c = (x, y) with kc slots: pulled from f into fi, collided by
 * psc_node (its slot forces written as found), written to g (psc_collide and
 * stream_collide_psc). */
template <typename T, typename I>
__device__ __forceinline__ void psc_cell(const Lp<T> &p, const LbmParams &prm, const T *__restrict__ f,
                                         T *__restrict__ g, const PscArgs &a, int x, int y, I c, int kc, T fi[Q]) {
  const PscReal<T> r(a);
  const I n = I(p.nx) * I(p.ny);
  pull_node<T, I>(p, f, x, y, fi);
  const unsigned *sp = a.pid + PSC_SLOTS * c;
  const T *se = r.eps + PSC_SLOTS * c;
  T *sf = r.slot_force + PSC_SLOTS * c * 3;
  T out[Q];
  if (p.force)
    psc_node<T, true>(p, T(prm.tau), prm.psc_weight, prm.psc_operator, fi, x, y, kc, sp, se, a.state, a.periodic,
                      out, sf);
  else
    psc_node<T, false>(p, T(prm.tau), prm.psc_weight, prm.psc_operator, fi, x, y, kc, sp, se, a.state, a.periodic,
                       out, sf);
#pragma unroll
  for (int i = 0; i < Q; i++) g[I(i) * n + c] = out[i];
}

/* The block of a cell's slot-0 particle redoes the cell from f with the PSC
 * operator into g, with its slot forces (a block per particle over its box). */
template <typename T>
__device__ void psc_collide_impl(const LbmParams &prm, const T *__restrict__ f, T *__restrict__ g,
                                 const PscArgs &a) {
  const Lp<T> p(prm);
  const int q = blockIdx.x;
  if (q >= a.np) return;
  const PscBox b = load_box(a, q);
  const int cells = box_cells(b);
  for (int k = threadIdx.x; k < cells; k += blockDim.x) {
    const int y = b.y0 + k / b.w;
    const int x = wrap_axis(b.x0 + k % b.w, p.nx);
    const uint64_t c = uint64_t(y) * p.nx + x;
    const int kc = a.count[c];
    if (kc == 0 || a.pid[PSC_SLOTS * c] != unsigned(q)) continue;
    T fi[Q];
    psc_cell<T, uint64_t>(p, prm, f, g, a, x, y, c, kc, fi);
  }
}

/* psc_collide over the covered cells in lattice order (psc_finalize_cells,
 * PscArgs::list_covered = 2): a thread per listed cell, grid-stride. */
template <typename T>
__device__ void psc_collide_cells_impl(const LbmParams &prm, const T *__restrict__ f, T *__restrict__ g,
                                       const PscArgs &a) {
  const Lp<T> p(prm);
  const unsigned ncov = a.ovf_n[2];
  for (unsigned i = blockIdx.x * blockDim.x + threadIdx.x; i < ncov; i += gridDim.x * blockDim.x) {
    const uint64_t c = a.covered[i];
    const int kc = a.count[c];
    const int x = int(c % uint64_t(p.nx)), y = int(c / uint64_t(p.nx));
    T fi[Q];
    psc_cell<T, uint64_t>(p, prm, f, g, a, x, y, c, kc, fi);
  }
}

/* The fluid step and the PSC pass in one kernel (stream_collide_psc, the
 * engine's `fused_psc` option): a thread per cell as stream_collide, which
 * collides an uncovered cell as stream_collide does and a covered one as
 * psc_collide does (same pull, same psc_node), writing its slot forces. One pass
 * over f instead of a second, scattered one over the covered cells; the
 * mapping of the step must be complete before it starts. */
template <typename T, typename I, bool FORCE>
__device__ __forceinline__ void stream_collide_psc_row(const Lp<T> &p, const LbmParams &prm, const T *__restrict__ f,
                                                       T *__restrict__ g, T *__restrict__ rho_out,
                                                       T *__restrict__ u_out, const PscArgs &a, int x, int y) {
  const I c = I(y) * I(p.nx) + I(x);
  const int kc = a.count[c];
  if (kc == 0) {
    stream_collide_row<T, I, FORCE, false>(p, f, g, rho_out, u_out, x, y);
    return;
  }
  T fi[Q];
  psc_cell<T, I>(p, prm, f, g, a, x, y, c, kc, fi);
  if (p.write_macro) {
    /* as stream_collide writes them: the fluid's rho and u from the same pull */
    T drho, rho, ux, uy;
    macroscopic(p, fi, drho, rho, ux, uy);
    rho_out[c] = rho;
    u_out[2 * c] = ux;
    u_out[2 * c + 1] = uy;
  }
}

template <typename T, typename I>
__device__ void stream_collide_psc_impl(const LbmParams &prm, const T *__restrict__ f, T *__restrict__ g,
                                        T *__restrict__ rho_out, T *__restrict__ u_out, const PscArgs &a) {
  const Lp<T> p(prm);
  const int x = blockIdx.x * blockDim.x + threadIdx.x;
  if (x >= p.nx) return;
  for (int y = blockIdx.y; y < p.ny; y += gridDim.y) {
    if (p.force)
      stream_collide_psc_row<T, I, true>(p, prm, f, g, rho_out, u_out, a, x, y);
    else
      stream_collide_psc_row<T, I, false>(p, prm, f, g, rho_out, u_out, a, x, y);
  }
}

/* ---- the covered cells in lattice order ---- */

/* The final slots of every cell, in lattice order (PscArgs::list_covered = 2,
 * after map_solid_fraction or map_solid_fraction3; psc_finalize's work, and no
 * box is cleared): a block takes chunks of LIST_ROUNDS rounds of blockDim.x
 * consecutive cells, a thread a cell a round. It finalizes a cell with
 * candidates (finalize_slots, psc_finalize's rule), clears its raw count for
 * the next mapping and stores every cell's count (0 for none: the last
 * mapping's are overwritten); the chunk's covered cells go to `covered` in
 * lattice order (ovf_n[2] of them, zeroed by the mapping), at a place claimed
 * with one integer atomicAdd, each cell's rank in the chunk from the warps'
 * ballots (the order of the chunks decides nothing: every covered cell is
 * listed once), for a thread per covered cell (psc_collide_cells,
 * psc_collide3). */
/* The raw counts of a chunk's LIST_ROUNDS rounds from c0 (0 beyond n), all
 * loaded before any is finalized. */
__device__ __forceinline__ void load_raw_counts(const PscArgs &a, uint64_t c0, uint64_t n, unsigned rc[LIST_ROUNDS]) {
#pragma unroll
  for (int q = 0; q < LIST_ROUNDS; q++) {
    const uint64_t c = c0 + uint64_t(q) * blockDim.x + threadIdx.x;
    rc[q] = c < n ? a.raw_count[c] : 0u;
  }
}

/* Cell c (< n unless rc = 0) of rc raw candidates: its final slots and count,
 * its raw count cleared; a cell without candidates gets the count 0. */
template <typename T>
__device__ __forceinline__ void finalize_cell(const PscArgs &a, const PscReal<T> &r, uint64_t c, uint64_t n, unsigned rc,
                                              unsigned no) {
  if (rc != 0) {
    a.raw_count[c] = 0;
    a.count[c] = (unsigned char)finalize_slots<T>(a, r, c, rc, no, -1);
  } else if (c < n) {
    a.count[c] = 0;
  }
}

/* PscArgs::list_covered = 3 (the fused pass, which reads every cell's count
 * and needs no list): psc_finalize_cells's slots and counts in its chunks,
 * without the ballots, the barriers and the list. */
template <typename T>
__device__ void finalize_unlisted(const PscArgs &a, const PscReal<T> &r, uint64_t n, unsigned no) {
  const uint64_t chunk = uint64_t(blockDim.x) * LIST_ROUNDS;
  for (uint64_t c0 = uint64_t(blockIdx.x) * chunk; c0 < n; c0 += uint64_t(gridDim.x) * chunk) {
    unsigned rc[LIST_ROUNDS];
    load_raw_counts(a, c0, n, rc);
    for (int q = 0; q < LIST_ROUNDS; q++)
      finalize_cell<T>(a, r, c0 + uint64_t(q) * blockDim.x + threadIdx.x, n, rc[q], no);
  }
}

template <typename T>
__device__ void psc_finalize_cells_impl(const PscArgs &a) {
  __shared__ unsigned before[LIST_ROUNDS][LIST_THREADS / 32], base;
  const PscReal<T> r(a);
  const uint64_t n = uint64_t(a.nx) * uint64_t(a.ny) * uint64_t(a.nz > 1 ? a.nz : 1);
  const unsigned no = min(a.ovf_n[0], a.ovf_cap);
  /* the entry count of this mapping, for the host's overflow check (ovf_n[0] is
   * zeroed by the reduction or psc_clear before the next mapping) */
  if (blockIdx.x == 0 && threadIdx.x == 0) a.ovf_n[1] = a.ovf_n[0];
  if (a.list_covered == 3) {
    finalize_unlisted<T>(a, r, n, no);
    return;
  }
  const unsigned lane = threadIdx.x % 32, warp = threadIdx.x / 32, warps = (blockDim.x + 31) / 32;
  const uint64_t chunk = uint64_t(blockDim.x) * LIST_ROUNDS;
  for (uint64_t c0 = uint64_t(blockIdx.x) * chunk; c0 < n; c0 += uint64_t(gridDim.x) * chunk) {
    unsigned rc[LIST_ROUNDS], vote[LIST_ROUNDS];
    load_raw_counts(a, c0, n, rc);
    for (int q = 0; q < LIST_ROUNDS; q++) {
      finalize_cell<T>(a, r, c0 + uint64_t(q) * blockDim.x + threadIdx.x, n, rc[q], no);
      vote[q] = __ballot_sync(0xffffffffu, rc[q] != 0);
      if (lane == 0) before[q][warp] = __popc(vote[q]);
    }
    __syncthreads();
    /* the chunk's covered cells before each (round, warp), in lattice order */
    if (threadIdx.x == 0) {
      unsigned sum = 0;
      for (int q = 0; q < LIST_ROUNDS; q++)
        for (unsigned w = 0; w < warps; w++) {
          const unsigned m = before[q][w];
          before[q][w] = sum;
          sum += m;
        }
      base = atomicAdd(&a.ovf_n[2], sum);
    }
    __syncthreads();
    const unsigned below = (1u << lane) - 1u;
    for (int q = 0; q < LIST_ROUNDS; q++)
      if (rc[q] != 0)
        a.covered[base + before[q][warp] + __popc(vote[q] & below)] =
            unsigned(c0 + uint64_t(q) * blockDim.x + threadIdx.x);
    __syncthreads();
  }
}

/* ---- per-particle sums ---- */

/* at most PART_THREADS threads per block, a power of two (the tree below) */
/* K values a slot: (fx, fy, torque) in 2D, force and torque vectors in 3D
 * (psc3.cu); the sums go to force (2 or 3 per particle) and torque (1 or 3). */
template <typename T, int K>
__device__ void reduce_particle_forces_impl(const PscArgs &a) {
  __shared__ double sh[K][PART_THREADS];
  const PscReal<T> r(a);
  const int q = blockIdx.x;
  if (q >= a.np) return;
  const PscBox b = load_box(a, q);
  const int cells = box_cells(b);
  /* the raw slots were consumed by psc_finalize: clear them for the next mapping
   * (psc_finalize_cells cleared them itself) */
  if (q == 0 && threadIdx.x == 0) a.ovf_n[0] = 0; /* psc_finalize published it in ovf_n[1] */
  double v[K];
  for (int d = 0; d < K; d++) v[d] = 0.0;
  for (int k = threadIdx.x; k < cells; k += blockDim.x) {
    const size_t c = box_cell(b, a, k);
    if (a.list_covered < 2) a.raw_count[c] = 0;
    const int kc = a.count[c];
    for (int s = 0; s < kc; s++) {
      if (a.pid[PSC_SLOTS * c + s] == unsigned(q)) {
        const size_t o = (PSC_SLOTS * c + s) * K;
        for (int d = 0; d < K; d++) v[d] += double(r.slot_force[o + d]);
      }
    }
  }
  /* the tree: v of thread t += that of t + w, w = blockDim.x / 2, ..., 1; in
   * shared memory down to the last warp, then by shuffles (the same pairs) */
  for (int d = 0; d < K; d++) sh[d][threadIdx.x] = v[d];
  __syncthreads();
  unsigned w = blockDim.x / 2;
  for (; w >= 32; w >>= 1) {
    if (threadIdx.x < w)
      for (int d = 0; d < K; d++) sh[d][threadIdx.x] += sh[d][threadIdx.x + w];
    __syncthreads();
  }
  if (threadIdx.x >= 2 * w && threadIdx.x > 0) return;
  const unsigned lanes = 2 * w >= 32 ? 0xffffffffu : (1u << (2 * w)) - 1u;
  for (int d = 0; d < K; d++) v[d] = sh[d][threadIdx.x];
  for (; w > 0; w >>= 1)
    for (int d = 0; d < K; d++) v[d] += __shfl_down_sync(lanes, v[d], w);
  if (threadIdx.x == 0) {
    /* 2D: force (2 np), torque (np); 3D: force (3 np), torque (3 np) */
    const int nf = K == 3 ? 2 : 3, nt = K - nf;
    for (int d = 0; d < nf; d++) a.force[nf * q + d] = v[d];
    for (int d = 0; d < nt; d++) a.torque[nt * q + d] = v[nf + d];
  }
}

#define PSC_KERNELS(SUF, T)                                                                                         \
  /* at most 64 registers (four blocks of 256 a multiprocessor): 84 without the \
   * bound, 30 % occupancy; 11 % faster with it on the H100 */                 \
  extern "C" __global__ void __launch_bounds__(PART_THREADS, 4)                                                   \
      map_solid_fraction_##SUF(const PscArgs a) {                                                                   \
    grid_dependency();                                                                                              \
    map_solid_fraction_impl<T>(a);                                                                                  \
  }                                                                                                                 \
  extern "C" __global__ void psc_finalize_##SUF(const PscArgs a) {                                                 \
    grid_dependency();                                                                                              \
    psc_finalize_impl<T>(a);                                                                                        \
  }                                                                                                                 \
  extern "C" __global__ void __launch_bounds__(LIST_THREADS) psc_finalize_cells_##SUF(const PscArgs a) {            \
    grid_dependency();                                                                                              \
    psc_finalize_cells_impl<T>(a);                                                                                  \
  }                                                                                                                 \
  extern "C" __global__ void psc_collide_##SUF(const LbmParams p, const T *f, T *g, const PscArgs a) {              \
    grid_dependency();                                                                                              \
    psc_collide_impl<T>(p, f, g, a);                                                                                \
  }                                                                                                                 \
  extern "C" __global__ void psc_collide_cells_##SUF(const LbmParams p, const T *f, T *g, const PscArgs a) {        \
    grid_dependency();                                                                                              \
    psc_collide_cells_impl<T>(p, f, g, a);                                                                          \
  }                                                                                                                 \
  extern "C" __global__ void __launch_bounds__(256, 3)                                                              \
      stream_collide_psc_##SUF(const LbmParams p, const T *f, T *g, T *rho_out, T *u_out, const PscArgs a) {        \
    grid_dependency();                                                                                              \
    stream_collide_psc_impl<T, uint32_t>(p, f, g, rho_out, u_out, a);                                               \
  }                                                                                                                 \
  extern "C" __global__ void __launch_bounds__(PART_THREADS) reduce_particle_forces_##SUF(const PscArgs a) {      \
    grid_dependency();                                                                                              \
    reduce_particle_forces_impl<T, 3>(a);                                                                              \
  }
PSC_KERNELS(f32, float)
PSC_KERNELS(f64, double)
