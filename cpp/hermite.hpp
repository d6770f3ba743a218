// Monotone piecewise-cubic Hermite curves (PCHIP, Fritsch-Carlson slopes as in
// Fritsch & Butland 1984 / SciPy's PchipInterpolator).  Used for the cushion-spring
// clamp-load curve (MODEL.md 4), the pedal release profile and tabulated mu(v)
// linings.  Built once at set-up; evaluation allocates nothing.
#pragma once

#include <array>
#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

namespace clutchjudder {

enum class Extrapolation { Clamp, Linear };

struct HermiteCurve {
  std::vector<double> x, y, slope;
  Extrapolation outside = Extrapolation::Clamp;
  // Set by prepare(): each interval's cubic in powers of (u - x_i), and, for equally spaced
  // knots, 1 / spacing so the interval is found without a search. The right-hand side
  // evaluates two curves per call; this halves its cost.
  std::vector<std::array<double, 4>> power;
  double inv_spacing = 0.0;  // 0: knots not equally spaced

  bool empty() const { return x.empty(); }

  void prepare() {
    const std::size_t n = x.size();
    power.assign(n > 1 ? n - 1 : 0, {});
    for (std::size_t i = 0; i + 1 < n; ++i) {
      const double h = x[i + 1] - x[i], d = (y[i + 1] - y[i]) / h;
      power[i] = {y[i], slope[i], (3 * d - 2 * slope[i] - slope[i + 1]) / h,
                  (slope[i] + slope[i + 1] - 2 * d) / (h * h)};
    }
    inv_spacing = 0.0;
    if (n >= 2) {
      const double dx = (x[n - 1] - x[0]) / static_cast<double>(n - 1);
      bool uniform = true;
      for (std::size_t i = 0; i < n; ++i)
        uniform = uniform && std::fabs(x[i] - (x[0] + dx * static_cast<double>(i))) <= 1e-12 * dx;
      if (uniform) inv_spacing = 1.0 / dx;
    }
  }

  // Index i of the interval [x_i, x_{i+1}] that holds u (u inside the range).
  std::size_t interval(double u) const {
    const std::size_t last = x.size() - 2;
    if (last == 0) return 0;  // one interval (a linear release profile): no arithmetic at all
    if (inv_spacing > 0.0) {
      // Rounding may pick the neighbour of the interval that holds u when u is within an ulp
      // of a knot; the curve is C1 there, so either cubic gives the same value and slope.
      return std::min(last, static_cast<std::size_t>((u - x[0]) * inv_spacing));
    }
    std::size_t lo = 0, hi = x.size() - 1;
    while (hi - lo > 1) {
      const std::size_t mid = (lo + hi) / 2;
      if (u < x[mid]) hi = mid; else lo = mid;
    }
    return lo;
  }

  // Value and derivative at u.
  void eval(double u, double& value, double& deriv) const {
    const std::size_t n = x.size();
    if (u <= x[0] || u >= x[n - 1]) {
      const std::size_t e = (u <= x[0]) ? 0 : n - 1;
      if (outside == Extrapolation::Clamp) {
        value = y[e];
        deriv = 0.0;
      } else {
        value = y[e] + slope[e] * (u - x[e]);
        deriv = slope[e];
      }
      return;
    }
    const std::size_t i = interval(u);
    const std::array<double, 4>& c = power[i];
    const double s = u - x[i];
    value = c[0] + s * (c[1] + s * (c[2] + s * c[3]));
    deriv = c[1] + s * (2 * c[2] + s * 3 * c[3]);
  }

  double operator()(double u) const {
    double v, d;
    eval(u, v, d);
    return v;
  }
};

// PCHIP slopes: harmonic mean of neighbouring secants where they agree in sign,
// zero at a local extremum, and the shape-preserving three-point end formula.
inline std::vector<double> pchip_slopes(const std::vector<double>& x, const std::vector<double>& y) {
  const std::size_t n = x.size();
  if (n < 2 || y.size() != n) throw std::invalid_argument("pchip: need >= 2 points and equal lengths");
  std::vector<double> h(n - 1), del(n - 1), m(n, 0.0);
  for (std::size_t k = 0; k + 1 < n; ++k) {
    h[k] = x[k + 1] - x[k];
    if (!(h[k] > 0)) throw std::invalid_argument("pchip: x must be strictly increasing");
    del[k] = (y[k + 1] - y[k]) / h[k];
  }
  if (n == 2) {
    m[0] = m[1] = del[0];
    return m;
  }
  for (std::size_t k = 1; k + 1 < n; ++k) {
    if (del[k - 1] * del[k] > 0) {
      const double w1 = 2 * h[k] + h[k - 1], w2 = h[k] + 2 * h[k - 1];
      m[k] = (w1 + w2) / (w1 / del[k - 1] + w2 / del[k]);
    }
  }
  auto edge = [](double h0, double h1, double d0, double d1) {
    double d = ((2 * h0 + h1) * d0 - h0 * d1) / (h0 + h1);
    if (d * d0 <= 0) return 0.0;
    if (d0 * d1 <= 0 && std::fabs(d) > std::fabs(3 * d0)) return 3 * d0;
    return d;
  };
  m[0] = edge(h[0], h[1], del[0], del[1]);
  m[n - 1] = edge(h[n - 2], h[n - 3], del[n - 2], del[n - 3]);
  return m;
}

inline HermiteCurve make_pchip(std::vector<double> x, std::vector<double> y, Extrapolation outside) {
  HermiteCurve c;
  c.slope = pchip_slopes(x, y);
  c.x = std::move(x);
  c.y = std::move(y);
  c.outside = outside;
  c.prepare();
  return c;
}

}  // namespace clutchjudder
