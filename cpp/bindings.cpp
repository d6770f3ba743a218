// Python binding of the native core: the only file that includes pybind11.
// It converts arrays, releases the GIL around native work and reports failures as
// data; the Python layer turns them into exceptions and rich results.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <memory>
#include <string>
#include <vector>

#include "batch.hpp"
#include "engagement.hpp"
#include "metrics.hpp"
#include "model.hpp"

namespace py = pybind11;
using namespace clutchjudder;

namespace {

using Array = py::array_t<double, py::array::c_style | py::array::forcecast>;

std::vector<double> to_vector(const Array& a) {
  return std::vector<double>(a.data(), a.data() + a.size());
}

template <std::size_t N>
void fill(std::array<double, N>& dst, const Array& a, const char* name) {
  if (static_cast<std::size_t>(a.size()) != N)
    throw std::invalid_argument(std::string(name) + ": expected " + std::to_string(N) + " values");
  std::copy(a.data(), a.data() + N, dst.begin());
}

HermiteCurve curve(const Array& x, const Array& y, Extrapolation e, const char* name) {
  if (x.size() < 2 || x.size() != y.size())
    throw std::invalid_argument(std::string(name) + ": need >= 2 points of equal length");
  return make_pchip(to_vector(x), to_vector(y), e);
}

ModelData make_model(const Array& inertia, const Array& shaft_stiffness, const Array& damping,
                     const Array& damper_angles, const Array& damper_torques,
                     const Array& damper_stiffness, const Array& friction_coefficients,
                     const Array& friction_v, const Array& friction_mu, double mean_radius,
                     double friction_faces, double torque_cap, double band_speed,
                     double max_clamp_load, double plate_travel, double cushion_travel,
                     double release_time, const Array& cushion_x, const Array& cushion_g,
                     const Array& release_tau, const Array& release_h, bool exact_stick_slip) {
  ModelData m;
  fill(m.inertia, inertia, "inertia");
  fill(m.shaft_stiffness, shaft_stiffness, "shaft_stiffness");
  fill(m.damping, damping, "damping");
  const auto nb = damper_angles.size();
  if (nb > kMaxDamperBreaks || damper_torques.size() != nb || damper_stiffness.size() != nb + 1)
    throw std::invalid_argument("damper: need n <= 7 breaks, n torques and n + 1 stiffnesses");
  m.damper.n_breaks = static_cast<int>(nb);
  std::copy(damper_angles.data(), damper_angles.data() + nb, m.damper.angle.begin());
  std::copy(damper_torques.data(), damper_torques.data() + nb, m.damper.torque.begin());
  std::copy(damper_stiffness.data(), damper_stiffness.data() + nb + 1, m.damper.stiffness.begin());
  const auto nc = friction_coefficients.size();
  if (nc > kMaxPolyCoefficients) throw std::invalid_argument("friction: at most 12 coefficients");
  m.friction.n_coefficients = static_cast<int>(nc);
  std::copy(friction_coefficients.data(), friction_coefficients.data() + nc,
            m.friction.coefficients.begin());
  if (nc == 0) m.friction.table = curve(friction_v, friction_mu, Extrapolation::Linear, "friction table");
  m.mean_radius = mean_radius;
  m.friction_faces = friction_faces;
  m.torque_cap = torque_cap;
  m.band_speed = band_speed;
  m.max_clamp_load = max_clamp_load;
  m.plate_travel = plate_travel;
  m.cushion_travel = cushion_travel;
  m.release_time = release_time;
  m.exact_stick_slip = exact_stick_slip;
  m.cushion = curve(cushion_x, cushion_g, Extrapolation::Clamp, "cushion curve");
  m.release = curve(release_tau, release_h, Extrapolation::Clamp, "release profile");
  m.finalize();
  return m;
}

Mode to_mode(const py::tuple& t) {
  if (t.size() != 3) throw std::invalid_argument("mode: (friction_region, capped, damper_stage)");
  Mode m;
  m.friction = t[0].cast<int>();
  m.capped = t[1].cast<bool>();
  m.damper = t[2].cast<int>();
  return m;
}

const double* state_ptr(const Array& y) {
  if (y.size() != kStates) throw std::invalid_argument("state: expected 14 values");
  return y.data();
}

Engagement& thread_engagement() {
  // One CVODE workspace per thread, reused by every call made on that thread.
  thread_local std::unique_ptr<Engagement> e;
  if (!e) e = std::make_unique<Engagement>();
  return *e;
}

RunOptions run_options(double rtol, double atol, long max_steps, long max_events, double max_step,
                       int max_order, bool stability_limit_detection, int method) {
  if (method < MethodBdf || method > MethodImex) throw std::invalid_argument("method: 0 to 3");
  RunOptions opt;
  opt.method = method;
  opt.rtol = rtol;
  opt.atol = atol;
  opt.max_steps = max_steps;
  opt.max_events = max_events;
  opt.max_step = max_step;
  opt.max_order = max_order;
  opt.stability_limit_detection = stability_limit_detection;
  return opt;
}

py::dict run(const ModelData& model, const Array& y0_absolute, const Array& t_out, double rtol,
             double atol, long max_steps, long max_events, double max_step, int max_order,
             bool stability_limit_detection, int method) {
  if (y0_absolute.size() != 2 * kBodies)
    throw std::invalid_argument("initial state: expected 7 speeds then 7 angles");
  const State y0 = state_from_absolute(y0_absolute.data(), y0_absolute.data() + kBodies);
  const int n = static_cast<int>(t_out.size());
  py::array_t<double> out({std::max(n, 0), static_cast<int>(kColumns)});
  const RunOptions opt = run_options(rtol, atol, max_steps, max_events, max_step, max_order,
                                     stability_limit_detection, method);
  RunStatus st;
  {
    const double* t = t_out.data();
    double* o = out.mutable_data();
    py::gil_scoped_release nogil;
    st = thread_engagement().run(model, y0, opt, t, n, o);
  }
  py::array_t<double> events({static_cast<int>(st.events.size()), 3});
  auto ev = events.mutable_unchecked<2>();
  for (std::size_t i = 0; i < st.events.size(); ++i) {
    ev(i, 0) = st.events[i].t;
    ev(i, 1) = st.events[i].kind;
    ev(i, 2) = st.events[i].value;
  }
  const SolverStats& s = st.stats;
  py::dict stats;
  stats["steps"] = s.steps;
  stats["rhs_evals"] = s.rhs_evals;
  stats["jacobian_evals"] = s.jac_evals;
  stats["linear_setups"] = s.lin_setups;
  stats["error_test_failures"] = s.err_test_fails;
  stats["nonlinear_iterations"] = s.nonlin_iters;
  stats["nonlinear_convergence_failures"] = s.nonlin_conv_fails;
  stats["root_function_evals"] = s.root_evals;
  stats["restarts"] = s.restarts;
  stats["explicit_steps"] = s.explicit_steps;
  stats["exponential_steps"] = s.exponential_steps;
  stats["exponentials"] = s.exponentials;
  stats["last_step"] = s.last_step;
  py::dict r;
  r["flag"] = st.flag;
  r["flag_name"] = st.flag_name;
  r["message"] = st.message;
  r["t_reached"] = st.t_reached;
  r["rows"] = st.rows_filled;
  r["output"] = out;
  r["events"] = events;
  r["stats"] = stats;
  return r;
}

py::dict batch(const py::list& models, const Array& y0_absolute, const Array& t_out,
               const Array& travel_per_radian, double rtol, double atol, long max_steps,
               long max_events, double max_step, int max_order, bool stability_limit_detection,
               int method, int threads, int trace_stride) {
  const std::size_t n = models.size();
  if (static_cast<std::size_t>(y0_absolute.size()) != n * 2 * kBodies)
    throw std::invalid_argument("y0: expected one row of 7 speeds and 7 angles per model");
  if (static_cast<std::size_t>(travel_per_radian.size()) != n)
    throw std::invalid_argument("travel_per_radian: expected one value per model");
  std::vector<BatchSample> samples(n);
  for (std::size_t i = 0; i < n; ++i) {
    samples[i].model = &models[i].cast<const ModelData&>();  // kept alive by `models`
    const double* y = y0_absolute.data() + i * 2 * kBodies;
    samples[i].y0 = state_from_absolute(y, y + kBodies);
    samples[i].travel_per_radian = travel_per_radian.data()[i];
  }
  const std::vector<double> t(t_out.data(), t_out.data() + t_out.size());
  const RunOptions opt = run_options(rtol, atol, max_steps, max_events, max_step, max_order,
                                     stability_limit_detection, method);
  BatchOutput out;
  {
    py::gil_scoped_release nogil;
    out = run_batch(samples, opt, t, threads, trace_stride);
  }
  const auto ni = static_cast<py::ssize_t>(n);
  py::dict r;
  r["metrics"] = py::array_t<double>({ni, static_cast<py::ssize_t>(kMetrics)}, out.metrics.data());
  r["flag"] = py::array_t<int>(ni, out.flag.data());
  r["flag_name"] = out.flag_name;
  r["message"] = out.message;
  r["t_reached"] = py::array_t<double>(ni, out.t_reached.data());
  r["steps"] = py::array_t<long>(ni, out.steps.data());
  if (out.n_trace > 0)
    r["traces"] = py::array_t<double>(
        {ni, static_cast<py::ssize_t>(out.n_trace), static_cast<py::ssize_t>(kColumns)},
        out.traces.data());
  else
    r["traces"] = py::none();
  return r;
}

}  // namespace

PYBIND11_MODULE(_core, mod) {
  mod.doc() = "clutchjudder native core: 7-DOF judder model integrated by SUNDIALS CVODES";
#ifdef CLUTCHJUDDER_VERSION
  mod.attr("__version__") = CLUTCHJUDDER_VERSION;
#endif
  mod.attr("SUNDIALS_VERSION") = sundials_version();
  py::list cols;
  for (const char* c : column_names()) cols.append(c);
  mod.attr("COLUMNS") = cols;
  py::dict kinds;
  kinds["lock_up"] = static_cast<int>(EventLockUp);
  kinds["slip"] = static_cast<int>(EventSlip);
  kinds["cap_on"] = static_cast<int>(EventCapOn);
  kinds["cap_off"] = static_cast<int>(EventCapOff);
  kinds["damper_stage"] = static_cast<int>(EventDamperStage);
  kinds["contact"] = static_cast<int>(EventContact);
  kinds["release_end"] = static_cast<int>(EventReleaseEnd);
  mod.attr("EVENT_KINDS") = kinds;

  py::list metric_list;
  for (const char* c : metric_names()) metric_list.append(c);
  mod.attr("METRIC_NAMES") = metric_list;
  mod.attr("JUDDER_BAND_HZ") = py::make_tuple(kJudderBandLow, kJudderBandHigh);
  mod.attr("MIN_SLIP_WINDOW_S") = kMinWindow;
  mod.attr("RESLIP_MIN_DURATION_S") = kReslipMinDuration;
  mod.attr("MIN_JUDDER_PERIODS") = kMinJudderPeriods;

  py::class_<ModelData>(mod, "Model", "Flattened model data (SI) as the native core uses it.")
      .def(py::init(&make_model), py::arg("inertia"), py::arg("shaft_stiffness"),
           py::arg("damping"), py::arg("damper_angles"), py::arg("damper_torques"),
           py::arg("damper_stiffness"), py::arg("friction_coefficients"), py::arg("friction_v"),
           py::arg("friction_mu"), py::arg("mean_radius"), py::arg("friction_faces"),
           py::arg("torque_cap"), py::arg("band_speed"), py::arg("max_clamp_load"),
           py::arg("plate_travel"), py::arg("cushion_travel"), py::arg("release_time"),
           py::arg("cushion_x"), py::arg("cushion_g"), py::arg("release_tau"),
           py::arg("release_h"), py::arg("exact_stick_slip") = false)
      .def_readonly("exact_stick_slip", &ModelData::exact_stick_slip)
      .def_readonly("contact_time", &ModelData::contact_time)
      .def_property_readonly("band_eigenvalue", &band_eigenvalue,
                             "largest |eigenvalue| of the Karnopp band coupling [1/s]")
      .def_property_readonly("fastest_spring_frequency", &fastest_spring_frequency,
                             "angular frequency of the stiffest spring on its two bodies [rad/s]")
      .def_property_readonly("band_is_stiff", &band_is_stiff,
                             "whether 'auto' takes the IMEX method in the Karnopp band")
      .def("clamp_load",
           [](const ModelData& m, double t) {
             double fn, dfn;
             clamp_load(m, t, fn, dfn);
             return py::make_tuple(fn, dfn);
           })
      .def("mu",
           [](const ModelData& m, double v) {
             double mu, d;
             m.friction.eval(v, mu, d);
             return py::make_tuple(mu, d);
           })
      .def("friction",
           [](const ModelData& m, const py::tuple& mode, double w, double fn) {
             const FrictionState f = friction_torque(m, to_mode(mode), w, fn);  // slipping/band
             return py::make_tuple(f.torque, f.dtorque, f.mu, f.capacity);
           })
      .def("damper_torque",
           [](const ModelData& m, double twist) {
             return m.damper.torque_in(m.damper.stage_of(twist), twist);
           })
      .def("rhs",
           [](const ModelData& m, double t, const Array& y, const py::tuple& mode) {
             py::array_t<double> dy(kStates);
             rhs(m, to_mode(mode), t, state_ptr(y), dy.mutable_data());
             return dy;
           })
      .def("jacobian",
           [](const ModelData& m, double t, const Array& y, const py::tuple& mode) {
             Jacobian J;
             jacobian(m, to_mode(mode), t, state_ptr(y), J);
             py::array_t<double> out({kStates, kStates});
             auto o = out.mutable_unchecked<2>();
             for (int i = 0; i < kStates; ++i)
               for (int j = 0; j < kStates; ++j) o(i, j) = J(i, j);
             return out;
           })
      .def("roots",
           [](const ModelData& m, double t, const Array& y, const py::tuple& mode) {
             py::array_t<double> g(root_count(m));
             roots(m, to_mode(mode), t, state_ptr(y), g.mutable_data());
             return g;
           },
           py::arg("t"), py::arg("y"), py::arg("mode") = py::make_tuple(1, false, 0))
      .def("mode_at", [](const ModelData& m, double t, const Array& y) {
        const Mode md = mode_at(m, t, state_ptr(y));
        return py::make_tuple(md.friction, md.capped, md.damper);
      });

  mod.def("state_from_absolute", [](const Array& y) {
    if (y.size() != 2 * kBodies) throw std::invalid_argument("expected 7 speeds then 7 angles");
    const State s = state_from_absolute(y.data(), y.data() + kBodies);
    return py::array_t<double>(kStates, s.data());
  });
  mod.def("pchip_slopes", [](const Array& x, const Array& y) {
    const auto m = pchip_slopes(to_vector(x), to_vector(y));
    return py::array_t<double>(m.size(), m.data());
  });
  mod.def(
      "compute_metrics",
      [](const ModelData& m, const Array& rows, const Array& events, double travel_per_radian) {
        if (rows.ndim() != 2 || rows.shape(1) != kColumns)
          throw std::invalid_argument("rows: expected an (n, 33) array of output rows");
        if (events.size() % 3 != 0) throw std::invalid_argument("events: expected (k, 3)");
        std::vector<Event> ev(events.size() / 3);
        for (std::size_t i = 0; i < ev.size(); ++i)
          ev[i] = {events.data()[3 * i], static_cast<int>(events.data()[3 * i + 1]),
                   static_cast<int>(events.data()[3 * i + 2])};
        std::array<double, kMetrics> out{};
        compute_metrics(m, rows.data(), static_cast<int>(rows.shape(0)), ev.data(),
                        static_cast<int>(ev.size()), travel_per_radian, out.data());
        return py::array_t<double>(kMetrics, out.data());
      },
      py::arg("model"), py::arg("rows"), py::arg("events"), py::arg("travel_per_radian"));
  mod.def(
      "dominant_frequency",
      [](const Array& t, const Array& x, double f_low, double f_high) {
        if (t.size() != x.size()) throw std::invalid_argument("t and x: equal lengths needed");
        return dominant_frequency(t.data(), x.data(), static_cast<int>(t.size()), f_low, f_high);
      },
      py::arg("t"), py::arg("x"), py::arg("f_low") = kJudderBandLow,
      py::arg("f_high") = kJudderBandHigh);
  mod.def(
      "oscillation",
      [](const Array& t, const Array& x, double period) {
        if (t.size() != x.size()) throw std::invalid_argument("t and x: equal lengths needed");
        const auto o = oscillation(t.data(), x.data(), static_cast<int>(t.size()), period);
        return py::array_t<double>(o.size(), o.data());
      },
      py::arg("t"), py::arg("x"), py::arg("period"));
  mod.def("run_batch", &batch, py::arg("models"), py::arg("y0"), py::arg("t_out"),
          py::arg("travel_per_radian"), py::arg("rtol"), py::arg("atol"), py::arg("max_steps"),
          py::arg("max_events"), py::arg("max_step"), py::arg("max_order"),
          py::arg("stability_limit_detection"), py::arg("method"), py::arg("threads"),
          py::arg("trace_stride") = 0,
          "Simulate many engagements on a pool of native threads (GIL released); returns the "
          "metrics of each sample, its flag and message, and optional decimated rows.");
  mod.def("run", &run, py::arg("model"), py::arg("y0"), py::arg("t_out"), py::arg("rtol"),
          py::arg("atol"), py::arg("max_steps"), py::arg("max_events"), py::arg("max_step"),
          py::arg("max_order") = 5, py::arg("stability_limit_detection") = false,
          py::arg("method") = static_cast<int>(MethodAuto),
          "Integrate one engagement; returns a dict with the output rows, events, stats and "
          "the CVODE flag. Releases the GIL.");
}
