// No wrong answer marked ok: a run whose output rows hold an infinite or NaN value fails
// (NON_FINITE_OUTPUT, the flag simulate() raises). Each row is checked as it is written, while
// it is in the L1 cache; a second pass over the whole output (5,001 x 33 doubles in the paper's
// run, beyond the L2 cache) cost more.
#pragma once

#include <cstdint>
#include <cstring>

namespace clutchjudder {

// Does v[0 .. n) hold an inf or a NaN? An exponent of all ones is one of them; the integer
// test vectorises.
inline bool has_non_finite(const double* v, int n) {
  constexpr std::uint64_t kExponent = 0x7ff0000000000000ULL;
  std::uint64_t non_finite = 0;
  for (int i = 0; i < n; ++i) {
    std::uint64_t bits;
    std::memcpy(&bits, v + i, sizeof bits);
    non_finite |= static_cast<std::uint64_t>((bits & kExponent) == kExponent);
  }
  return non_finite != 0;
}

// Mark a finished run's status failed when one of its rows was not finite; t_last: the time
// of its last row.
template <class Status>
void flag_non_finite(Status& st, bool non_finite, double t_last) {
  if (!non_finite) return;
  st.flag = -1;
  st.flag_name = "NON_FINITE_OUTPUT";
  st.message = "the solution holds non-finite values";
  st.t_reached = t_last;
}

}  // namespace clutchjudder
