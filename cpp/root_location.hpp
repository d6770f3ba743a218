// Locating a switching function's sign change on a bracket, shared by the Runge-Kutta
// integrator (on its dense output) and the exact linear phases (on the exact solution).
#pragma once

#include <algorithm>
#include <limits>

namespace clutchjudder {

// Did g go from ga to gb across zero? A function exactly zero at the earlier point is
// inactive there, as in CVODE.
inline bool crossed(double ga, double gb) {
  return ga != 0.0 && ((ga < 0.0) != (gb < 0.0) || gb == 0.0);
}

// At a restart the mode says on which side of each switching surface the state is (side[r] =
// +1, -1, or 0 for no side). A function exactly zero there (the root just located, or a damper
// break the twist starts on), or on the other side, is given the mode's side (a state really
// on the other side is then found at the first point looked at, as a switch back):
// CVODE's rule, a function zero at the earlier point is inactive, would miss the surface being
// crossed back before the next point looked at, and the integrator would then keep a mode the
// state has left (a damper stage 0.16 ms long, missed, kept the wrong stiffness for 0.7 s).
inline void side_with_mode(const int* side, int n, double* g) {
  for (int r = 0; r < n; ++r)
    if (side[r] != 0 && (g[r] == 0.0 || (g[r] > 0.0) != (side[r] > 0)))
      g[r] = side[r] > 0 ? std::numeric_limits<double>::min() : -std::numeric_limits<double>::min();
}

// Illinois regula falsi on [lo, hi], with g(lo) = g_lo on one side and g(hi) = g_hi across
// (or zero), shrunk to t_tol. Returns the end past the root, where the sign has changed.
template <class Function>
double bracket_root(double lo, double hi, double g_lo, double g_hi, double t_tol, Function&& g) {
  const bool negative = g_lo < 0.0;
  int side = 0;
  for (int it = 0; it < 100 && hi - lo > t_tol && g_hi != 0.0; ++it) {
    double t_mid = (g_lo * hi - g_hi * lo) / (g_lo - g_hi);
    t_mid = std::clamp(t_mid, lo + 0.5 * t_tol, hi - 0.5 * t_tol);
    const double g_mid = g(t_mid);
    if ((g_mid < 0.0) == negative && g_mid != 0.0) {
      lo = t_mid;
      g_lo = g_mid;
      if (side == -1) g_hi *= 0.5;
      side = -1;
    } else {
      hi = t_mid;
      g_hi = g_mid;
      if (side == 1) g_lo *= 0.5;
      side = 1;
    }
  }
  return hi;
}

}  // namespace clutchjudder
