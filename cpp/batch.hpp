// Many engagements on a pool of threads: one reusable CVODE workspace and one row buffer
// per thread, only the metrics (and, when asked, decimated rows) kept per sample, so
// memory does not grow with the sample count beyond the results themselves.
#pragma once

#include <string>
#include <vector>

#include "engagement.hpp"
#include "metrics.hpp"

namespace clutchjudder {

struct BatchSample {
  const ModelData* model = nullptr;
  State y0;
  double travel_per_radian = 0.0;  // r / (i_gbx i_dif) for the vehicle metric [m/rad]
};

struct BatchOutput {
  std::vector<double> metrics;        // n x kMetrics, NaN where a sample failed
  std::vector<int> flag;              // 0 ok, else the run's flag
  std::vector<std::string> flag_name;
  std::vector<std::string> message;
  std::vector<double> t_reached;      // [s]
  std::vector<long> steps;
  std::vector<double> traces;         // n x n_trace x kColumns when trace_stride > 0
  int n_trace = 0;
};

// Results do not depend on the number of threads: each sample runs alone in a workspace
// that is fully re-initialised, and lands in its own slot.
BatchOutput run_batch(const std::vector<BatchSample>& samples, const RunOptions& options,
                      const std::vector<double>& t_out, int threads, int trace_stride);

}  // namespace clutchjudder
