/* DEM of spheres on the GPU: one LBM step of velocity-Verlet sub-steps with the
 * pair list of Nishiura & Sakaguchi (2011), contacts with spheres and walls,
 * mirroring src/particles/dem3.rs expression for expression and in the same
 * accumulation order (CPU twin: particles::dem3::Dem3::step). The structure is
 * dem.cu's (a team of threads, its barrier, scans and maxima from there), on
 * one block (dem3_step): a sphere's three-component state, a vector
 * tangential history per contact and four walls.
 *
 * Deterministic: integer atomics only for counts and bin filling, every list
 * whose filling order is not deterministic is sorted before use, and each
 * sphere sums its contacts in the CPU's order: the pairs (i, p), i < p, then
 * (p, j), in the sorted list's order, then the walls y = 0, y = ny, z = 0,
 * z = nz. Arguments: Dem3Args (params.h). */

__device__ __forceinline__ long long ctl3(const Dem3Args &a, int k) { return ((volatile long long *)a.ctl)[k]; }

__device__ __forceinline__ double dot3(const double a[3], const double b[3]) {
  return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

/* dem3::cross */
__device__ __forceinline__ void cross3(const double a[3], const double b[3], double out[3]) {
  out[0] = a[1] * b[2] - a[2] * b[1];
  out[1] = a[2] * b[0] - a[0] * b[2];
  out[2] = a[0] * b[1] - a[1] * b[0];
}

/* Domain3::separation: b - a, to the nearest image along periodic axes */
__device__ __forceinline__ void separation3(const Dem3Args &a, const double *x, long long i, long long j,
                                            double r[3]) {
  for (int k = 0; k < 3; k++) {
    const double d = x[3 * j + k] - x[3 * i + k];
    r[k] = a.periodic[k] ? d - a.len[k] * round(d / a.len[k]) : d;
  }
}

/* Domain3::wrap of one coordinate */
__device__ __forceinline__ double wrap3(const Dem3Args &a, double x, int k) {
  if (!a.periodic[k]) return x;
  double w = fmod(x, a.len[k]);
  if (w < 0.0) w += a.len[k];
  return w >= a.len[k] ? 0.0 : w;
}

/* Spheres::mass, inertia */
__device__ __forceinline__ double mass3(const Dem3Args &a, long long i) {
  const double r = a.rad[i];
  return a.dens[i] * 4.0 / 3.0 * M_PI * (r * r * r);
}
__device__ __forceinline__ double inertia3(const Dem3Args &a, long long i) {
  return 0.4 * mass3(a, i) * a.rad[i] * a.rad[i];
}

/* dem3::tangential: re-projects xi onto the plane normal to n (length kept),
 * advances it by vt dt, returns the force truncated to mu max(f_n, 0) */
__device__ void tangential3(double kt, double mu, double f_n, double xi[3], const double n[3], const double vt[3],
                            double dt, double ft[3]) {
  if (kt == 0.0) {
    ft[0] = ft[1] = ft[2] = 0.0;
    return;
  }
  const double len = sqrt(dot3(xi, xi));
  double p[3] = {xi[0], xi[1], xi[2]};
  const double pn = dot3(p, n);
  for (int k = 0; k < 3; k++) p[k] += -pn * n[k];
  const double plen = sqrt(dot3(p, p));
  for (int k = 0; k < 3; k++) xi[k] = plen > 0.0 ? p[k] * len / plen : 0.0;
  for (int k = 0; k < 3; k++) xi[k] += dt * vt[k];
  for (int k = 0; k < 3; k++) ft[k] = -kt * xi[k];
  const double lim = mu * fmax(f_n, 0.0);
  const double fl = sqrt(dot3(ft, ft));
  if (fl > lim) {
    for (int k = 0; k < 3; k++) ft[k] = fl > 0.0 ? ft[k] * lim / fl : 0.0;
    for (int k = 0; k < 3; k++) xi[k] = -ft[k] / kt;
  }
}

/* dem3::contact_force: the force on body j (f) and its tangential part (ft) */
__device__ void contact_force3(const Dem3Args &a, double delta, const double vrel[3], const double n[3], double m_eff,
                               double xi[3], double dt, double f[3], double ft[3]) {
  const double vn = dot3(vrel, n);
  const double gamma = (a.cg > 0.0 && isfinite(m_eff)) ? a.cg * sqrt(m_eff * a.stiffness) : 0.0;
  const double f_n = a.stiffness * delta - gamma * vn;
  double vt[3] = {vrel[0], vrel[1], vrel[2]};
  for (int k = 0; k < 3; k++) vt[k] += -vn * n[k];
  tangential3(a.kt, a.mu, f_n, xi, n, vt, dt, ft);
  for (int k = 0; k < 3; k++) f[k] = n[k] * f_n;
  for (int k = 0; k < 3; k++) f[k] += 1.0 * ft[k];
}

/* ---- pair list ---- */

/* The squared displacement of sphere i, now at x, since the list's build. */
__device__ __forceinline__ double moved2_3(const Dem3Args &a, long long i, const double x[3]) {
  double d[3];
  for (int k = 0; k < 3; k++) {
    const double dd = x[k] - a.xb[3 * i + k];
    d[k] = a.periodic[k] ? dd - a.len[k] * round(dd / a.len[k]) : dd;
  }
  return dot3(d, d);
}

template <class Team>
__device__ double max_disp2_3(const Dem3Args &a, Team &t, double *shd) {
  /* infinity when some sphere moved more than skin / 2 (or is NaN): Dem3's test
   * !(d2 <= h^2); else the largest d2 */
  const double h = 0.5 * a.skin;
  double m = 0.0;
  for (long long i = t.rank(); i < a.n; i += t.size()) {
    const double d2 = moved2_3(a, i, a.x + 3 * i);
    /* !(d2 <= h^2): a NaN counts as moved */
    if (!(d2 <= h * h))
      m = INFINITY;
    else if (d2 > m)
      m = d2;
  }
  return team_max(t, m, shd);
}

/* PairList3::rebuild's bin of a (wrapped) position */
__device__ __forceinline__ unsigned bin3(const Dem3Args &a, long long i) {
  long long b[3];
  for (int k = 0; k < 3; k++) {
    const double x = wrap3(a, a.x[3 * i + k], k);
    const double f = floor(x / a.len[k] * double(a.nb[k]));
    long long c = f > 0.0 ? (long long)fmin(f, 9.0e18) : 0; /* `as usize` saturates */
    if (c > a.nb[k] - 1) c = a.nb[k] - 1;
    b[k] = c;
  }
  return unsigned((b[2] * a.nb[1] + b[1]) * a.nb[0] + b[0]);
}

/* The bins around bin b along axis k (all of them with fewer than three) */
__device__ __forceinline__ int around3(const Dem3Args &a, long long b, int k, long long out[3]) {
  const long long n = a.nb[k];
  if (n < 3) {
    for (long long q = 0; q < n; q++) out[q] = q;
    return int(n);
  }
  int m = 0;
  for (int o = -1; o <= 1; o++) {
    const long long v = b + o;
    if (a.periodic[k])
      out[m++] = ((v % n) + n) % n;
    else if (v >= 0 && v < n)
      out[m++] = v;
  }
  return m;
}

/* Visits every j > i within reach (r_i + r_j + skin) in the bins around i's. */
template <typename F>
__device__ __forceinline__ void for_neighbours3(const Dem3Args &a, long long i, F fn) {
  const long long b = a.bin_of[i];
  const long long bx = b % a.nb[0], by = (b / a.nb[0]) % a.nb[1], bz = b / (a.nb[0] * a.nb[1]);
  long long xs[3], ys[3], zs[3];
  const int nx = around3(a, bx, 0, xs), ny = around3(a, by, 1, ys), nz = around3(a, bz, 2, zs);
  for (int qz = 0; qz < nz; qz++)
    for (int qy = 0; qy < ny; qy++)
      for (int qx = 0; qx < nx; qx++) {
        const long long bb = (zs[qz] * a.nb[1] + ys[qy]) * a.nb[0] + xs[qx];
        for (unsigned k = a.bstart[bb]; k < a.bstart[bb + 1]; k++) {
          const long long j = a.bitems[k];
          if (j <= i) continue;
          double r[3];
          separation3(a, a.x, i, j, r);
          const double lim = a.rad[i] + a.rad[j] + a.skin;
          if (dot3(r, r) < lim * lim) fn(j);
        }
      }
}

/* Rebuilds the pair list into buffer nb, histories carried over from ob. */
template <class Team>
__device__ void rebuild3(const Dem3Args &a, Team &t, int nb, int ob, unsigned *shu) {
  const long long n = a.n, nbins = a.nb[0] * a.nb[1] * a.nb[2];
  const long long np_old = ctl3(a, 1);
  const bool had_old = ctl3(a, 2) != 0;
  const long long r0 = t.rank(), rs = t.size();
  fill_bins(a, t, nbins, [&](long long i) { return bin3(a, i); }, shu);
  /* count, scan, write, sort per sphere */
  for (long long i = r0; i < n; i += rs) {
    unsigned c = 0;
    for_neighbours3(a, i, [&](long long) { c++; });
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
    for_neighbours3(a, i, [&](long long j) {
      pi[w] = unsigned(i);
      pj[w] = unsigned(j);
      w++;
    });
    sort_range(pj, a.off[i], a.off[i + 1]);
  }
  t.sync();
  const unsigned *opi = a.pi[ob], *opj = a.pj[ob];
  const double *oh = a.hist[ob];
  for (long long k = r0; k < total; k += rs) {
    double h[3] = {0.0, 0.0, 0.0};
    if (had_old && np_old > 0) {
      const long long o = find_pair(opi, opj, np_old, pi[k], pj[k]);
      if (o >= 0)
        for (int d = 0; d < 3; d++) h[d] = oh[3 * o + d];
    }
    for (int d = 0; d < 3; d++) {
      hist[3 * k + d] = h[d];
      a.histj[3 * k + d] = h[d];
    }
  }
  t.sync();
  pairs_by_second(a, t, total, pj, shu);
  for (long long i = r0; i < n; i += rs) {
    for (int d = 0; d < 3; d++) a.xb[3 * i + d] = a.x[3 * i + d];
  }
  t.sync();
  if (t.leader()) {
    a.ctl[0] = nb;
    a.ctl[1] = total;
    a.ctl[2] = 1;
    a.ctl[3] = ctl3(a, 3) + 1;
  }
  t.sync();
}

/* PairList3::update: rebuild when not built or some sphere moved more than
 * skin / 2; disp2: max_disp2_3's or a force pass's team value */
template <class Team>
__device__ void update3(const Dem3Args &a, Team &t, unsigned *shu, double disp2) {
  const bool built = ctl3(a, 2) != 0;
  bool need = !built;
  if (built) need = isinf(disp2); /* some sphere beyond skin / 2 (or NaN) */
  if (need) {
    const int cur = int(ctl3(a, 0));
    t.sync();
    rebuild3(a, t, built ? 1 - cur : cur, built ? cur : 1 - cur, shu);
  }
}

/* ---- integration ---- */

/* The spheres' x, v, om that a force pass reads or writes (dem.cu's DemState) */
template <bool FLIP>
__device__ __forceinline__ DemState pass_state3(const Dem3Args &a) {
  return FLIP ? DemState{a.xn, a.vn, a.omn} : DemState{a.x, a.v, a.om};
}

/* One sphere's state in a force pass. */
struct Body3 {
  double x[3], v[3], om[3];
};

__device__ __forceinline__ Body3 load_body3(const DemState &s, long long i) {
  Body3 b;
  for (int k = 0; k < 3; k++) {
    b.x[k] = s.x[3 * i + k];
    b.v[k] = s.v[3 * i + k];
    b.om[k] = s.om[3 * i + k];
  }
  return b;
}

__device__ __forceinline__ void store_body3(const DemState &s, long long i, const Body3 &b) {
  for (int k = 0; k < 3; k++) {
    s.x[3 * i + k] = b.x[k];
    s.v[3 * i + k] = b.v[k];
    s.om[3 * i + k] = b.om[k];
  }
}

/* Dem3::accel and half_kick of sphere i, with its contact force cf and torque ct */
__device__ __forceinline__ void kick3(const Dem3Args &a, long long i, double h, const double cf[3],
                                      const double ct[3], Body3 &b) {
  const long long mo = a.motion[i];
  const double m = mass3(a, i), in = inertia3(a, i);
  const double body = a.buoyancy ? (a.dens[i] - 1.0) / a.dens[i] : 1.0;
  if (mo == MOTION_FREE)
    for (int k = 0; k < 3; k++) {
      const double acc = (cf[k] + a.hforce[3 * i + k]) / m + body * a.g[k];
      b.v[k] += h * acc;
    }
  if (mo == MOTION_FREE || mo == MOTION_ROTATING)
    for (int k = 0; k < 3; k++) {
      const double al = (ct[k] + a.htorque[3 * i + k]) / in;
      b.om[k] += h * al;
    }
}

/* The drift of a sub-step, then the wrap (every sphere: held ones have v = 0) */
__device__ __forceinline__ void drift3(const Dem3Args &a, double dt, Body3 &b) {
  for (int k = 0; k < 3; k++) {
    b.x[k] += dt * b.v[k];
    b.x[k] = wrap3(a, b.x[k], k);
  }
}

/* The contact of pair (i, j), i < j, of Dem3::forces: false when they do not
 * touch (the history xi zeroed); else the force on j (f), the torques on i (ti)
 * and j (tj), xi updated. The same operations whichever sphere calls it. */
__device__ bool pair_force3(const Dem3Args &a, const DemState &st, long long i, long long j, double dt, double xi[3],
                            double f[3], double ti[3], double tj[3]) {
  double r[3];
  separation3(a, st.x, i, j, r);
  const double dist = sqrt(dot3(r, r));
  const double delta = a.rad[i] + a.rad[j] - dist;
  if (delta <= 0.0 || dist == 0.0) {
    for (int d = 0; d < 3; d++) xi[d] = 0.0;
    return false;
  }
  double nv[3];
  for (int d = 0; d < 3; d++) nv[d] = r[d] / dist;
  const bool fi = a.motion[i] == MOTION_FREE, fj = a.motion[j] == MOTION_FREE;
  const double mi = fi ? mass3(a, i) : INFINITY, mj = fj ? mass3(a, j) : INFINITY;
  const double m_eff = isinf(mi) ? mj : (isinf(mj) ? mi : mi * mj / (mi + mj));
  double vrel[3], ri_n[3], rj_n[3], ci[3], cj[3];
  for (int d = 0; d < 3; d++) {
    vrel[d] = st.v[3 * j + d];
    ri_n[d] = nv[d] * a.rad[i];
    rj_n[d] = -nv[d] * a.rad[j];
  }
  for (int d = 0; d < 3; d++) vrel[d] += -1.0 * st.v[3 * i + d];
  cross3(st.om + 3 * i, ri_n, ci);
  cross3(st.om + 3 * j, rj_n, cj);
  for (int d = 0; d < 3; d++) vrel[d] += 1.0 * cj[d];
  for (int d = 0; d < 3; d++) vrel[d] += -1.0 * ci[d];
  double ft[3], mft[3];
  contact_force3(a, delta, vrel, nv, m_eff, xi, dt, f, ft);
  for (int d = 0; d < 3; d++) mft[d] = -ft[d];
  cross3(ri_n, mft, ti);
  cross3(rj_n, ft, tj);
  return true;
}

/* Dem3::forces and the kicks and drift after it in one pass ending in one team
 * barrier, as dem.cu's force_pass: each sphere computes its own pairs
 * (pair_force3; the second sphere's history copy in histj), sums them in the
 * CPU's order, then its walls, applies `after` to its state and writes it to
 * xn, vn, omn (the other way round with FLIP). Returns the team's largest squared displacement since the build,
 * infinite when some sphere moved more than skin / 2 (as max_disp2_3). */
template <bool FLIP, class Team, typename After>
__device__ double force_pass3(const Dem3Args &a, Team &t, double dt, double *shd, After after) {
  const DemState in = pass_state3<FLIP>(a), out = pass_state3<!FLIP>(a);
  const long long n = a.n;
  const int cur = int(ctl3(a, 0));
  const unsigned *pi = a.pi[cur], *pj = a.pj[cur];
  double *hist = a.hist[cur];
  const double h = 0.5 * a.skin;
  double m = 0.0;
  for (long long p = t.rank(); p < n; p += t.size()) {
    double cf[3] = {0.0, 0.0, 0.0}, ct[3] = {0.0, 0.0, 0.0};
    if (a.contacts) {
      /* (i, p): p is body j */
      for (unsigned s = a.joff[p]; s < a.joff[p + 1]; s++) {
        const unsigned q = a.jlist[s];
        double *xj = a.histj + 3 * q;
        double xi[3] = {xj[0], xj[1], xj[2]}, f[3], ti[3], tj[3];
        const bool touch = pair_force3(a, in, pi[q], p, dt, xi, f, ti, tj);
        for (int d = 0; d < 3; d++) xj[d] = xi[d];
        if (!touch) continue;
        for (int d = 0; d < 3; d++) cf[d] += 1.0 * f[d];
        for (int d = 0; d < 3; d++) ct[d] += 1.0 * tj[d];
      }
      /* (p, j): p is body i */
      for (unsigned q = a.off[p]; q < a.off[p + 1]; q++) {
        double *xh = hist + 3 * q;
        double xi[3] = {xh[0], xh[1], xh[2]}, f[3], ti[3], tj[3];
        const bool touch = pair_force3(a, in, p, pj[q], dt, xi, f, ti, tj);
        for (int d = 0; d < 3; d++) xh[d] = xi[d];
        if (!touch) continue;
        for (int d = 0; d < 3; d++) cf[d] += -1.0 * f[d];
        for (int d = 0; d < 3; d++) ct[d] += 1.0 * ti[d];
      }
    }
    Body3 b = load_body3(in, p);
    /* walls [y = 0, y = ny, z = 0, z = nz]: the sphere as body i, the wall as j */
    const double r = a.rad[p];
    for (int w = 0; w < 4; w++) {
      const int axis = w < 2 ? 1 : 2;
      if (a.periodic[axis] || !a.walls) continue;
      const double at = (w % 2 == 0) ? 0.0 : a.len[axis];
      const double normal = (w % 2 == 0) ? -1.0 : 1.0;
      double *xi = a.wall_hist + 12 * p + 3 * w;
      const double gap = normal * (at - b.x[axis]);
      const double delta = r - gap;
      if (delta <= 0.0) {
        xi[0] = xi[1] = xi[2] = 0.0;
        continue;
      }
      double nv[3] = {0.0, 0.0, 0.0}, vrel[3] = {0.0, 0.0, 0.0}, rn[3], c[3];
      nv[axis] = normal;
      if (axis == 1) vrel[0] = w == 0 ? a.uw0 : a.uw1;
      for (int d = 0; d < 3; d++) vrel[d] += -1.0 * b.v[d];
      for (int d = 0; d < 3; d++) rn[d] = nv[d] * r;
      cross3(b.om, rn, c);
      for (int d = 0; d < 3; d++) vrel[d] += -1.0 * c[d];
      const double m_eff = a.motion[p] == MOTION_FREE ? mass3(a, p) : INFINITY;
      double x3[3] = {xi[0], xi[1], xi[2]};
      double fw[3], ft[3], mft[3], tw[3];
      contact_force3(a, delta, vrel, nv, m_eff, x3, dt, fw, ft);
      for (int d = 0; d < 3; d++) {
        xi[d] = x3[d];
        mft[d] = -ft[d];
      }
      for (int d = 0; d < 3; d++) cf[d] += -1.0 * fw[d];
      cross3(rn, mft, tw);
      for (int d = 0; d < 3; d++) ct[d] += 1.0 * tw[d];
    }
    for (int d = 0; d < 3; d++) {
      a.cf[3 * p + d] = cf[d];
      a.ct[3 * p + d] = ct[d];
    }
    after(p, cf, ct, b);
    store_body3(out, p, b);
    /* the displacement since the build, as max_disp2_3 */
    const double d2 = moved2_3(a, p, b.x);
    if (!(d2 <= h * h))
      m = INFINITY;
    else if (d2 > m)
      m = d2;
  }
  return team_max(t, m, shd);
}

/* Dem3::apply_pending_history: a restart's pair histories into the list just
 * built (the walls' were uploaded with the state) */
template <class Team>
__device__ void apply_pending3(const Dem3Args &a, Team &t) {
  const long long np = ctl3(a, 5);
  if (np < 0) return;
  const int cur = int(ctl3(a, 0));
  const long long npairs = ctl3(a, 1);
  const unsigned *pi = a.pi[cur], *pj = a.pj[cur];
  double *hist = a.hist[cur];
  for (long long q = t.rank(); q < np; q += t.size()) {
    const double *e = a.pending + 5 * q;
    const long long o = find_pair(pi, pj, npairs, unsigned(e[0]), unsigned(e[1]));
    if (o >= 0)
      for (int d = 0; d < 3; d++) {
        hist[3 * o + d] = e[2 + d];
        a.histj[3 * o + d] = e[2 + d];
      }
  }
  t.sync();
  if (t.leader()) a.ctl[5] = -1;
  t.sync();
}

/* Dem3::step: the motions, the list, the forces, then the sub-steps (half kick,
 * drift, list, forces, half kick) */
template <class Team>
__device__ void dem3_body(const Dem3Args &a, Team &t, unsigned *shu, double *shd) {
  const long long n = a.n;
  const long long ns = a.substeps > 0 ? a.substeps : 1;
  const double dt = 1.0 / double(ns);
  if (t.leader() && a.red) a.red[0] = 0ull;
  for (long long i = t.rank(); i < n; i += t.size()) {
    const long long mo = a.motion[i];
    for (int k = 0; k < 3; k++) {
      if (mo == MOTION_FIXED) {
        a.v[3 * i + k] = 0.0;
        a.om[3 * i + k] = 0.0;
      } else if (mo == MOTION_PRESCRIBED) {
        a.v[3 * i + k] = a.presc[6 * i + k];
        a.om[3 * i + k] = a.presc[6 * i + 3 + k];
      } else if (mo == MOTION_ROTATING) {
        a.v[3 * i + k] = 0.0;
      }
    }
  }
  t.sync();
  /* the state is in xn, vn, omn after an odd number of force passes (flip):
   * copied back before a rebuild (which reads x) and at the end */
  bool flip = false;
  auto unflip = [&]() {
    if (!flip) return;
    for (long long i = t.rank(); i < n; i += t.size())
      for (int k = 0; k < 3; k++) {
        a.x[3 * i + k] = a.xn[3 * i + k];
        a.v[3 * i + k] = a.vn[3 * i + k];
        a.om[3 * i + k] = a.omn[3 * i + k];
      }
    flip = false;
  };
  /* one force pass; `first`: the one that starts the step (no kick before the drift) */
  auto pass = [&](double h, bool first, bool more) {
    auto after = [&](long long p, const double cf[3], const double ct[3], Body3 &b) {
      if (!first) kick3(a, p, 0.5 * dt, cf, ct, b);
      if (more) {
        kick3(a, p, 0.5 * dt, cf, ct, b);
        drift3(a, dt, b);
      }
    };
    const double d2 = flip ? force_pass3<true>(a, t, h, shd, after) : force_pass3<false>(a, t, h, shd, after);
    flip = !flip;
    return d2;
  };
  auto list_update = [&](double d2) {
    if (ctl3(a, 2) != 0 && !isinf(d2)) return;
    if (flip) {
      unflip();
      t.sync();
    }
    update3(a, t, shu, d2);
  };
  list_update(ctl3(a, 2) != 0 ? max_disp2_3(a, t, shd) : 0.0);
  if (ctl3(a, 4) == 0) {
    apply_pending3(a, t);
    double d2 = pass(0.0, true, true);
    for (long long k = 0; k < ns; k++) {
      list_update(d2);
      if (ctl3(a, 4) != 0) break;
      d2 = pass(dt, false, k + 1 < ns);
    }
  }
  unflip();
}

/* The states the sphere PSC kernels read (spheres r0, r0 + rs, ...). */
__device__ void write_states3(const Dem3Args &a, long long r0, long long rs) {
  for (long long i = r0; i < a.n; i += rs) {
    SphereState st;
    st.x = a.x[3 * i];
    st.y = a.x[3 * i + 1];
    st.z = a.x[3 * i + 2];
    st.vx = a.v[3 * i];
    st.vy = a.v[3 * i + 1];
    st.vz = a.v[3 * i + 2];
    st.omega_x = a.om[3 * i];
    st.omega_y = a.om[3 * i + 1];
    st.omega_z = a.om[3 * i + 2];
    st.radius = a.rad[i];
    a.state[i] = st;
  }
}

/* One LBM step of sphere DEM in one block; the states for the PSC kernels at the end. */
extern "C" __global__ void __launch_bounds__(DEM_THREADS, 1) dem3_step(const Dem3Args a) {
  __shared__ unsigned shu[DEM_THREADS];
  __shared__ double shd[DEM_THREADS];
  BlockTeam t;
  dem3_body(a, t, shu, shd);
  __syncthreads();
  write_states3(a, threadIdx.x, blockDim.x);
}

/* The same on a cooperative grid (every block resident, dem.cu's grid team) for
 * thousands of spheres: the same operations in the same order, the same bits. */
extern "C" __global__ void __launch_bounds__(DEM_GRID_THREADS) dem3_step_grid(const Dem3Args a) {
  __shared__ unsigned shu[DEM_GRID_THREADS];
  __shared__ double shd[DEM_GRID_THREADS];
  GridTeam t{a.red, a.part, a.bar, 0};
  dem3_body(a, t, shu, shd);
  t.sync();
  write_states3(a, t.rank(), t.size());
}
