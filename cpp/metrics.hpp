// Judder metrics of one engagement (MODEL.md 7), computed from the output rows and
// the switching events of a run. One implementation serves single runs and batches;
// python/clutchjudder/metrics.py documents the definitions.
#pragma once

#include <array>
#include <vector>

#include "engagement.hpp"

namespace clutchjudder {

enum Metric : int {
  MetricContactTime = 0,    // [s]
  MetricLockupTime,         // [s], NaN without lock-up
  MetricLockedUp,           // 0 / 1
  MetricReslips,            // count
  MetricFlywheelDrop,       // [%]
  MetricJudderFrequency,    // [Hz]
  MetricJudderTorquePP,     // [N m]
  MetricGearboxSpeedPP,     // [rpm]
  MetricVehicleAccelPP,     // [m/s^2]
  MetricEnergyDissipated,   // [J]
  MetricMaxFrictionTorque,  // [N m]
  MetricFinalSpeed,         // [rpm]
  MetricJudderFrequencyReliable,  // 0 / 1: the slip window holds >= kMinJudderPeriods periods
  kMetrics
};

const std::array<const char*, kMetrics>& metric_names();

// Search band of the judder frequency: the judder range (5-20 Hz, paper Sec. 1) with
// margin, below the higher driveline modes. The one definition: exported as
// _core.JUDDER_BAND_HZ, the default band of the Python wrapper metrics.dominant_frequency.
constexpr double kJudderBandLow = 1.0;    // [Hz]
constexpr double kJudderBandHigh = 50.0;  // [Hz]
constexpr double kMinWindow = 0.25;       // shortest slip window for a frequency [s]
// judder_frequency_reliable: the slip window [s] times the judder frequency [Hz] is at least
// this many periods (with fewer, the spectral peak is too broad to separate nearby modes).
constexpr double kMinJudderPeriods = 3.0;

// Re-slips after lock-up: an interval out of the Karnopp band (exact stick-slip: out of the
// stuck state), from a slip event to the next lock-up event or the end of the run, is a re-slip
// when it lasts at least kReslipMinDuration; a return to the band shorter than that does not
// end it (the intervals either side are one). A grazing exit, where the solver's error decides
// whether the slip crosses +-omega0 at all, lasts a small fraction of it; the break-aways of a
// stick-slip train last 1-7 ms. Event times only: the count does not depend on the output rate.
// python/clutchjudder/metrics.py documents it (and what it measured).
constexpr double kReslipMinDuration = 1e-3;  // [s]

// The re-slips after t_lock among events[0..n) for a run that ends at t_end.
int count_reslips(const Event* events, int n_events, double t_lock, double t_end);

// Frequency [Hz] of the largest peak of the Hann-windowed, linearly detrended amplitude
// spectrum of x(t) in [f_low, f_high], located on a grid of 1/(8T) and refined by Newton's
// method on the continuous spectrum (golden section where it is not concave). NaN if the
// record is too short.
double dominant_frequency(const double* t, const double* x, int n, double f_low, double f_high);

// x less its centred moving average over one period [s] (n - m + 1 values, m = samples
// per period); a cubic least-squares trend when the period is not finite or too long.
std::vector<double> oscillation(const double* t, const double* x, int n, double period);

// All metrics of a run: rows as written by Engagement::run (n_rows x kColumns).
// travel_per_radian = r / (i_gbx i_dif) [m/rad] turns body 6's rotation into vehicle travel.
void compute_metrics(const ModelData& m, const double* rows, int n_rows, const Event* events,
                     int n_events, double travel_per_radian, double* out);

}  // namespace clutchjudder
