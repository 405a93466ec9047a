/* One-way coupling on the GPU: `drag_force` (disks) and `drag_force3`
 * (spheres), one thread per particle, the drag law at the fluid velocity and
 * density interpolated bi- or trilinearly to the particle's centre, written as
 * its hydrodynamic force (torque zero). CPU reference: src/particles/drag.rs
 * (`interpolate`, `drag`, `drag_forces`; `interpolate3`, `drag3`,
 * `drag_forces3`); host side: src/cuda/drag.rs. */
#include "common.cuh"

template <typename F>
__device__ void interpolate(const F *field, int comps, long long nx, long long ny, bool periodic, double x, double y,
                            double *out) {
  const double gx = x - 0.5;
  const double gy = fmin(fmax(y - 0.5, 0.0), double(ny - 1));
  long long x0;
  double tx;
  if (periodic) {
    const double fl = floor(gx);
    x0 = (long long)fl;
    tx = gx - fl;
  } else {
    const double g = fmin(fmax(gx, 0.0), double(nx - 1));
    const double fl = fmin(floor(g), double((nx > 2 ? nx : 2) - 2));
    x0 = (long long)fl;
    tx = g - fl;
  }
  const double y0f = fmin(floor(gy), double((ny > 2 ? ny : 2) - 2));
  const double ty = gy - y0f;
  const long long y0 = (long long)y0f;
  const long long y1 = y0 + 1 < ny - 1 ? y0 + 1 : ny - 1;
  auto wrap = [&](long long xi) -> long long {
    if (periodic) return ((xi % nx) + nx) % nx;
    return xi < 0 ? 0 : (xi > nx - 1 ? nx - 1 : xi);
  };
  const long long xa = wrap(x0), xb = wrap(x0 + 1);
  for (int c = 0; c < comps; c++) {
    const double v00 = double(field[(y0 * nx + xa) * comps + c]);
    const double v10 = double(field[(y0 * nx + xb) * comps + c]);
    const double v01 = double(field[(y1 * nx + xa) * comps + c]);
    const double v11 = double(field[(y1 * nx + xb) * comps + c]);
    out[c] = (1.0 - ty) * ((1.0 - tx) * v00 + tx * v10) + ty * ((1.0 - tx) * v01 + tx * v11);
  }
}

/* law: 0 constant, 1 Stokes, 2 Schiller-Naumann */
template <typename F>
__device__ void drag_force_impl(const DragArgs &a) {
  const long long k = (long long)blockIdx.x * blockDim.x + threadIdx.x;
  if (k >= a.np) return;
  const F *u = (const F *)a.u, *rho = (const F *)a.rho;
  const double *x = a.x, *v = a.v, *rad = a.rad;
  const long long nx = a.nx, ny = a.ny;
  const int law = a.law;
  const double nu = a.nu;
  double uf[2], rf[1];
  interpolate<F>(u, 2, nx, ny, a.periodic != 0, x[2 * k], x[2 * k + 1], uf);
  interpolate<F>(rho, 1, nx, ny, a.periodic != 0, x[2 * k], x[2 * k + 1], rf);
  const double d = 2.0 * rad[k];
  const double vx = uf[0] - v[2 * k], vy = uf[1] - v[2 * k + 1];
  const double speed = sqrt(vx * vx + vy * vy);
  double fx = 0.0, fy = 0.0;
  if (speed != 0.0) {
    const double re = speed * d / nu;
    double cd = a.cd;
    if (law == DRAG_STOKES)
      cd = 24.0 / fmax(re, 1e-300);
    else if (law == DRAG_SCHILLER_NAUMANN)
      cd = 24.0 / fmax(re, 1e-300) * (1.0 + 0.15 * pow(re, 0.687));
    const double kk = 0.5 * cd * d * rf[0] * speed;
    fx = kk * vx;
    fy = kk * vy;
  }
  a.force[2 * k] = fx;
  a.force[2 * k + 1] = fy;
  a.torque[k] = 0.0;
}

/* One axis of the trilinear interpolation (drag::interpolate3): the two
 * cells and the weight of the second; a periodic axis wraps, a closed one
 * clamps to its first and last cells. */
struct Axis3 {
  long long i0, i1;
  double t;
};

__device__ __forceinline__ Axis3 interp_axis(double x, long long n, bool periodic) {
  const double g = x - 0.5;
  Axis3 a;
  if (periodic) {
    const double fl = floor(g);
    const long long i = (long long)fl;
    a.i0 = ((i % n) + n) % n;
    a.i1 = (((i + 1) % n) + n) % n;
    a.t = g - fl;
  } else {
    const double gc = fmin(fmax(g, 0.0), double(n - 1));
    const double fl = fmin(floor(gc), double((n > 2 ? n : 2) - 2));
    const long long i = (long long)fl;
    a.i0 = i;
    a.i1 = i + 1 < n - 1 ? i + 1 : n - 1;
    a.t = gc - fl;
  }
  return a;
}

template <typename F>
__device__ void interpolate3(const F *field, int comps, const DragArgs &a, const double *x, double *out) {
  const Axis3 ax = interp_axis(x[0], a.nx, a.periodic != 0);
  const Axis3 ay = interp_axis(x[1], a.ny, a.periodic_y != 0);
  const Axis3 az = interp_axis(x[2], a.nz, a.periodic_z != 0);
  for (int c = 0; c < comps; c++) {
    auto v = [&](long long xi, long long yi, long long zi) {
      return double(field[((zi * a.ny + yi) * a.nx + xi) * comps + c]);
    };
    auto plane = [&](long long zi) {
      return (1.0 - ay.t) * ((1.0 - ax.t) * v(ax.i0, ay.i0, zi) + ax.t * v(ax.i1, ay.i0, zi)) +
             ay.t * ((1.0 - ax.t) * v(ax.i0, ay.i1, zi) + ax.t * v(ax.i1, ay.i1, zi));
    };
    out[c] = (1.0 - az.t) * plane(az.i0) + az.t * plane(az.i1);
  }
}

/* drag::drag3: F = 1/2 C_D (pi d^2 / 4) rho |v| v, v = u_f - v_p */
template <typename F>
__device__ void drag_force3_impl(const DragArgs &a) {
  const long long k = (long long)blockIdx.x * blockDim.x + threadIdx.x;
  if (k >= a.np) return;
  const F *u = (const F *)a.u, *rho = (const F *)a.rho;
  double uf[3], rf[1];
  interpolate3<F>(u, 3, a, a.x + 3 * k, uf);
  interpolate3<F>(rho, 1, a, a.x + 3 * k, rf);
  const double d = 2.0 * a.rad[k];
  const double v[3] = {uf[0] - a.v[3 * k], uf[1] - a.v[3 * k + 1], uf[2] - a.v[3 * k + 2]};
  const double speed = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
  double kk = 0.0;
  if (speed != 0.0) {
    const double re = speed * d / a.nu;
    double cd = a.cd;
    if (a.law == DRAG_STOKES)
      cd = 24.0 / fmax(re, 1e-300);
    else if (a.law == DRAG_SCHILLER_NAUMANN)
      cd = 24.0 / fmax(re, 1e-300) * (1.0 + 0.15 * pow(re, 0.687));
    kk = 0.5 * cd * 0.25 * M_PI * d * d * rf[0] * speed;
  }
  for (int c = 0; c < 3; c++) {
    a.force[3 * k + c] = kk * v[c];
    a.torque[3 * k + c] = 0.0;
  }
}

#define DRAG(SUF, F)                                                                 \
  extern "C" __global__ void drag_force_##SUF(DragArgs a) { drag_force_impl<F>(a); } \
  extern "C" __global__ void drag_force3_##SUF(DragArgs a) { drag_force3_impl<F>(a); }
DRAG(f32, float)
DRAG(f64, double)
