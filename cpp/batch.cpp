#include "batch.hpp"

#include <algorithm>
#include <atomic>
#include <exception>
#include <limits>
#include <mutex>
#include <thread>

namespace clutchjudder {

BatchOutput run_batch(const std::vector<BatchSample>& samples, const RunOptions& options,
                      const std::vector<double>& t_out, int threads, int trace_stride) {
  const std::size_t n = samples.size();
  const int n_out = static_cast<int>(t_out.size());
  BatchOutput out;
  out.metrics.assign(n * kMetrics, std::numeric_limits<double>::quiet_NaN());
  out.flag.assign(n, 0);
  out.flag_name.assign(n, "SUCCESS");
  out.message.assign(n, "");
  out.t_reached.assign(n, 0.0);
  out.steps.assign(n, 0);
  out.n_trace = trace_stride > 0 ? (n_out + trace_stride - 1) / trace_stride : 0;
  out.traces.assign(n * out.n_trace * kColumns, std::numeric_limits<double>::quiet_NaN());

  std::atomic<std::size_t> next{0};
  std::exception_ptr error;
  std::mutex error_lock;
  auto worker = [&]() {
    try {
      Engagement engagement;
      std::vector<double> rows(static_cast<std::size_t>(n_out) * kColumns);
      std::vector<double> t_run;
      t_run.reserve(t_out.size());
      for (std::size_t i = next++; i < n; i = next++) {
        const BatchSample& s = samples[i];
        // Without traces, the rows before a quiescent contact are not written: the metrics
        // read none of them but the first (no load, no friction torque there), and the run
        // from contact on is the same. 4,222 of the paper's 5,001 rows: 0.1 ms a sample.
        const double* times = t_out.data();
        int n_times = n_out;
        if (trace_stride == 0 && n_out > 1 && quiescent(*s.model, s.y0)) {
          const auto first = std::lower_bound(t_out.begin() + 1, t_out.end(), s.model->contact_time);
          t_run.assign(1, t_out[0]);
          t_run.insert(t_run.end(), first, t_out.end());
          times = t_run.data();
          n_times = static_cast<int>(t_run.size());
        }
        RunStatus st = engagement.run(*s.model, s.y0, options, times, n_times, rows.data());
        out.flag[i] = st.flag;
        out.flag_name[i] = st.flag_name;
        out.message[i] = st.message;
        out.t_reached[i] = st.t_reached;
        out.steps[i] = st.stats.steps;
        for (int r = 0; r < out.n_trace && r * trace_stride < st.rows_filled; ++r)
          std::copy_n(rows.data() + static_cast<std::size_t>(r) * trace_stride * kColumns, kColumns,
                      out.traces.data() + (i * out.n_trace + r) * kColumns);
        if (st.flag == 0)
          compute_metrics(*s.model, rows.data(), st.rows_filled, st.events.data(),
                          static_cast<int>(st.events.size()), s.travel_per_radian,
                          out.metrics.data() + i * kMetrics);
      }
    } catch (...) {
      std::lock_guard<std::mutex> guard(error_lock);
      if (!error) error = std::current_exception();
      next = n;  // stop the others
    }
  };
  const int n_threads = std::max(1, std::min<int>(threads, static_cast<int>(std::max<std::size_t>(n, 1))));
  std::vector<std::thread> pool;
  for (int k = 1; k < n_threads; ++k) pool.emplace_back(worker);
  worker();
  for (auto& th : pool) th.join();
  if (error) std::rethrow_exception(error);
  return out;
}

}  // namespace clutchjudder
