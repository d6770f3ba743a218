#include "batch.hpp"

#include <algorithm>
#include <atomic>
#include <exception>
#include <limits>
#include <mutex>
#include <stdexcept>
#include <thread>

namespace clutchjudder {

namespace {

// One sample on a thread's workspace: its rows into `rows` (n_out x kColumns), its metrics
// into `metrics` when it succeeds. Shared by both entry points so that they agree bit for bit.
RunStatus run_one(Engagement& engagement, std::vector<double>& rows, std::vector<double>& t_run,
                  const ModelData& model, const State& y0, double travel_per_radian,
                  const RunOptions& options, const std::vector<double>& t_out, bool metrics_only,
                  double* metrics) {
  const int n_out = static_cast<int>(t_out.size());
  // Metrics only: the rows before a quiescent contact are not written. The metrics read
  // none of them but the first (no load, no friction torque there), and the run from
  // contact on is the same. 4,222 of the paper's 5,001 rows: 0.1 ms a sample.
  const double* times = t_out.data();
  int n_times = n_out;
  if (metrics_only && n_out > 1 && quiescent(model, y0)) {
    const auto first = std::lower_bound(t_out.begin() + 1, t_out.end(), model.contact_time);
    t_run.assign(1, t_out[0]);
    t_run.insert(t_run.end(), first, t_out.end());
    times = t_run.data();
    n_times = static_cast<int>(t_run.size());
  }
  RunStatus st = engagement.run(model, y0, options, times, n_times, rows.data());
  if (st.flag == 0)
    compute_metrics(model, rows.data(), st.rows_filled, st.events.data(),
                    static_cast<int>(st.events.size()), travel_per_radian, metrics);
  return st;
}

// The base with the sample's overrides; `m` is a copy of the base that is overwritten.
void apply_overrides(const OverrideBase& base, const std::vector<int>& slots, const double* values,
                     std::size_t n, std::size_t i, ModelData& m, State& y0, double& travel) {
  m = *base.model;  // copy-assignment reuses the curves' storage: no allocation per sample
  double w0 = base.flywheel_speed, w1 = base.driven_speed;
  double r = base.wheel_radius, gbx = base.gearbox_ratio, dif = base.differential_ratio;
  for (std::size_t k = 0; k < slots.size(); ++k) {
    const double v = values[k * n + i];
    const int slot = slots[k];
    if (slot >= kSlotFrictionCoefficient) {
      // only a polynomial lining's existing coefficients (its degree is the base's)
      const int c = slot - kSlotFrictionCoefficient;
      if (c >= m.friction.n_coefficients)
        throw std::invalid_argument("override of a friction coefficient the base does not have");
      m.friction.coefficients[static_cast<std::size_t>(c)] = v;
    } else if (slot < kSlotShaftStiffness) m.inertia[slot - kSlotInertia] = v;
    else if (slot < kSlotDamping) m.shaft_stiffness[slot - kSlotShaftStiffness] = v;
    else if (slot < kSlotMeanRadius) m.damping[slot - kSlotDamping] = v;
    else switch (slot) {
      case kSlotMeanRadius: m.mean_radius = v; break;
      case kSlotFrictionFaces: m.friction_faces = v; break;
      case kSlotTorqueCap: m.torque_cap = v; break;
      case kSlotBandSpeed: m.band_speed = v; break;
      case kSlotMaxClampLoad: m.max_clamp_load = v; break;
      case kSlotPlateTravel: m.plate_travel = v; break;
      case kSlotCushionTravel: m.cushion_travel = v; break;
      case kSlotReleaseTime: m.release_time = v; break;
      case kSlotFlywheelSpeed: w0 = v; break;
      case kSlotDrivenSpeed: w1 = v; break;
      case kSlotWheelRadius: r = v; break;
      case kSlotGearboxRatio: gbx = v; break;
      case kSlotDifferentialRatio: dif = v; break;
      default: throw std::invalid_argument("override slot out of range");
    }
  }
  m.finalize();  // the derived numbers (contact time, reciprocals) of the sample's values
  std::array<double, kBodies> speeds, angles{};
  speeds.fill(w1);
  speeds[0] = w0;
  y0 = state_from_absolute(speeds.data(), angles.data());
  travel = r / (gbx * dif);  // as Vehicle.travel_per_input_radian, operation for operation
}

// Runs worker() on `threads` threads (the calling one among them, at most one per sample),
// each taking samples from `next` until it reaches n. The first exception stops the others
// (next = n) and is rethrown once all have joined.
template <class Worker>
void on_threads(std::size_t n, int threads, std::atomic<std::size_t>& next, Worker&& worker) {
  std::exception_ptr error;
  std::mutex error_lock;
  auto guarded = [&]() {
    try {
      worker();
    } catch (...) {
      std::lock_guard<std::mutex> guard(error_lock);
      if (!error) error = std::current_exception();
      next = n;
    }
  };
  const int n_threads = std::max(1, std::min<int>(threads, static_cast<int>(std::max<std::size_t>(n, 1))));
  std::vector<std::thread> pool;
  for (int k = 1; k < n_threads; ++k) pool.emplace_back(guarded);
  guarded();
  for (auto& th : pool) th.join();
  if (error) std::rethrow_exception(error);
}

}  // namespace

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
  on_threads(n, threads, next, [&]() {
    Engagement engagement;
    std::vector<double> rows(static_cast<std::size_t>(n_out) * kColumns);
    std::vector<double> t_run;
    t_run.reserve(t_out.size());
    for (std::size_t i = next++; i < n; i = next++) {
      const BatchSample& s = samples[i];
      RunStatus st = run_one(engagement, rows, t_run, *s.model, s.y0, s.travel_per_radian,
                             options, t_out, trace_stride == 0, out.metrics.data() + i * kMetrics);
      out.flag[i] = st.flag;
      out.flag_name[i] = st.flag_name;
      out.message[i] = st.message;
      out.t_reached[i] = st.t_reached;
      out.steps[i] = st.stats.steps;
      for (int r = 0; r < out.n_trace && r * trace_stride < st.rows_filled; ++r)
        std::copy_n(rows.data() + static_cast<std::size_t>(r) * trace_stride * kColumns, kColumns,
                    out.traces.data() + (i * out.n_trace + r) * kColumns);
    }
  });
  return out;
}

void run_batch_overrides(const OverrideBase& base, const std::vector<int>& slots,
                         const double* values, std::size_t n, const RunOptions& options,
                         const std::vector<double>& t_out, int threads, OverrideOutput& out) {
  for (int slot : slots)
    if (slot < 0 || slot >= kSlotCount) throw std::invalid_argument("override slot out of range");
  std::fill_n(out.metrics, n * kMetrics, std::numeric_limits<double>::quiet_NaN());
  // Samples are handed out in blocks: one atomic increment per block, and each sample still
  // lands in its own slot, so the thread count cannot change a result.
  constexpr std::size_t kBlock = 16;
  std::atomic<std::size_t> next{0};
  std::mutex failures_lock;
  on_threads(n, threads, next, [&]() {
    Engagement engagement;
    ModelData model;
    State y0;
    double travel = 0.0;
    std::vector<double> rows(t_out.size() * kColumns);
    std::vector<double> t_run;
    t_run.reserve(t_out.size());
    for (std::size_t b = next.fetch_add(kBlock); b < n; b = next.fetch_add(kBlock)) {
      for (std::size_t i = b; i < std::min(n, b + kBlock); ++i) {
        apply_overrides(base, slots, values, n, i, model, y0, travel);
        RunStatus st = run_one(engagement, rows, t_run, model, y0, travel, options, t_out, true,
                               out.metrics + i * kMetrics);
        out.flag[i] = st.flag;
        out.t_reached[i] = st.t_reached;
        out.steps[i] = st.stats.steps;
        if (st.flag != 0) {
          std::lock_guard<std::mutex> guard(failures_lock);
          out.failures.push_back({i, st.flag_name, st.message});
        }
      }
    }
  });
  std::sort(out.failures.begin(), out.failures.end(),
            [](const OverrideOutput::Failure& a, const OverrideOutput::Failure& b) {
              return a.index < b.index;
            });
}

}  // namespace clutchjudder
