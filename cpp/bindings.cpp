// Python binding of the native core: the only file that includes pybind11.
// It converts arrays, releases the GIL around native work and reports failures as
// data; the Python layer turns them into exceptions and rich results.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cstdint>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

#include "batch.hpp"
#include "driveline_engagement.hpp"
#include "driveline_model.hpp"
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

// What one run returns to Python: flag, message, rows, events and the solver's counters.
template <class Status>
py::dict run_dict(const Status& st, const py::array_t<double>& out, const py::array_t<double>& events) {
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
    st = thread_engagement().run(model, y0, opt, t, n, o);  // rows checked finite there
  }
  py::array_t<double> events({static_cast<int>(st.events.size()), 3});
  auto ev = events.mutable_unchecked<2>();
  for (std::size_t i = 0; i < st.events.size(); ++i) {
    ev(i, 0) = st.events[i].t;
    ev(i, 1) = st.events[i].kind;
    ev(i, 2) = st.events[i].value;
  }
  return run_dict(st, out, events);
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

// The vectorised batch: a base model, the slots (batch.hpp OverrideSlot) and a (k, n) array
// of their values; metrics, flags, times and steps into arrays allocated here, messages only
// for the samples that failed.
py::dict batch_overrides(const ModelData& model, const Array& base_numbers, const std::vector<int>& slots,
                         const Array& values, const Array& t_out, double rtol, double atol,
                         long max_steps, long max_events, double max_step, int max_order,
                         bool stability_limit_detection, int method, int threads) {
  if (base_numbers.size() != 5)
    throw std::invalid_argument("base_numbers: flywheel and driven speed, wheel radius, gearbox "
                                "and differential ratios");
  if (values.ndim() != 2 || static_cast<std::size_t>(values.shape(0)) != slots.size())
    throw std::invalid_argument("values: expected one row per slot");
  const auto n = static_cast<std::size_t>(values.shape(1));
  OverrideBase base;
  base.model = &model;
  const double* b = base_numbers.data();
  base.flywheel_speed = b[0];
  base.driven_speed = b[1];
  base.wheel_radius = b[2];
  base.gearbox_ratio = b[3];
  base.differential_ratio = b[4];
  const auto ni = static_cast<py::ssize_t>(n);
  py::array_t<double> metrics({ni, static_cast<py::ssize_t>(kMetrics)});
  py::array_t<int> flag(ni);
  py::array_t<double> t_reached(ni);
  py::array_t<long> steps(ni);
  OverrideOutput out;
  out.metrics = metrics.mutable_data();
  out.flag = flag.mutable_data();
  out.t_reached = t_reached.mutable_data();
  out.steps = steps.mutable_data();
  const std::vector<double> t(t_out.data(), t_out.data() + t_out.size());
  const RunOptions opt = run_options(rtol, atol, max_steps, max_events, max_step, max_order,
                                     stability_limit_detection, method);
  {
    py::gil_scoped_release nogil;
    run_batch_overrides(base, slots, values.data(), n, opt, t, threads, out);
  }
  py::list failures;
  for (const auto& f : out.failures)
    failures.append(py::make_tuple(f.index, f.flag_name, f.message));
  py::dict r;
  r["metrics"] = metrics;
  r["flag"] = flag;
  r["t_reached"] = t_reached;
  r["steps"] = steps;
  r["failures"] = failures;
  return r;
}

// ---- any driveline (driveline_model.hpp) from the spec dict of clutchjudder.driveline ----

// The native driveline and the names its rows are labelled with.
struct NativeDriveline {
  dl::Driveline d;
  std::string name;
  std::vector<std::string> bodies, compliances, clutches, sources, grounds;
  std::vector<std::vector<std::string>> thermal_nodes;  // per clutch
};

// An angle given as [[body, coefficient], ...] (1 or 2 pairs).
dl::AngleOf angle_spec(const py::handle& h, int n_bodies, const std::string& where) {
  const auto pairs = h.cast<std::vector<std::vector<double>>>();
  if (pairs.empty() || pairs.size() > 2) throw std::invalid_argument(where + ": an angle is 1 or 2 (body, coefficient) pairs");
  dl::AngleOf a;
  a.n = static_cast<int>(pairs.size());
  for (int k = 0; k < a.n; ++k) {
    const auto& p = pairs[static_cast<std::size_t>(k)];
    if (p.size() != 2) throw std::invalid_argument(where + ": an angle is (body, coefficient) pairs");
    const int b = static_cast<int>(p[0]);
    if (b < 0 || b >= n_bodies || static_cast<double>(b) != p[0])
      throw std::invalid_argument(where + ": angle body index out of range");
    a.body[k] = b;
    a.coeff[k] = p[1];
  }
  return a;
}

double number_of(const py::dict& d, const char* key, const std::string& where) {
  if (!d.contains(key)) throw std::invalid_argument(where + ": missing '" + key + "'");
  return d[key].cast<double>();
}

std::vector<double> numbers_of(const py::dict& d, const char* key, const std::string& where,
                               std::size_t max_size = 100000) {
  if (!d.contains(key)) throw std::invalid_argument(where + ": missing '" + key + "'");
  auto v = d[key].cast<std::vector<double>>();
  if (v.size() > max_size) throw std::invalid_argument(where + ": '" + key + "' too long");
  return v;
}

dl::Signal signal_of(const py::handle& terms, const std::string& where) {
  dl::Signal s;
  const auto list = terms.cast<py::list>();
  if (list.size() > static_cast<std::size_t>(dl::kMaxTerms))
    throw std::invalid_argument(where + ": at most 64 terms");
  for (const auto& item : list) {
    const auto t = item.cast<py::dict>();
    const auto kind = t["kind"].cast<std::string>();
    dl::Term term;
    if (kind == "constant") {
      term.kind = dl::TermConstant;
      term.p[0] = number_of(t, "value", where);
    } else if (kind == "step") {
      term.kind = dl::TermStep;
      term.p = {number_of(t, "time", where), number_of(t, "height", where), 0.0, 0.0};
    } else if (kind == "ramp") {
      term.kind = dl::TermRamp;
      term.p = {number_of(t, "start", where), number_of(t, "end", where), number_of(t, "height", where), 0.0};
      if (!(term.p[1] > term.p[0])) throw std::invalid_argument(where + ": a ramp must end after it starts");
    } else if (kind == "sine") {
      term.kind = dl::TermSine;
      term.p = {number_of(t, "amplitude", where), number_of(t, "frequency", where),
                t.contains("phase") ? t["phase"].cast<double>() : 0.0,
                t.contains("start") ? t["start"].cast<double>() : 0.0};
    } else if (kind == "table") {
      term.kind = dl::TermTable;
      term.time = numbers_of(t, "time", where);
      term.value = numbers_of(t, "value", where);
      if (term.time.empty() || term.time.size() != term.value.size())
        throw std::invalid_argument(where + ": a table needs equal, non-empty time and value lists");
      for (std::size_t i = 1; i < term.time.size(); ++i)
        if (!(term.time[i] > term.time[i - 1])) throw std::invalid_argument(where + ": table times must increase");
    } else {
      throw std::invalid_argument(where + ": unknown signal term '" + kind + "'");
    }
    s.terms.push_back(std::move(term));
  }
  return s;
}

FrictionLaw law_of(const py::dict& lining, const std::string& where) {
  FrictionLaw law;
  if (lining.contains("coefficients")) {
    const auto c = numbers_of(lining, "coefficients", where, kMaxPolyCoefficients);
    if (c.empty()) throw std::invalid_argument(where + ": no coefficients");
    law.n_coefficients = static_cast<int>(c.size());
    std::copy(c.begin(), c.end(), law.coefficients.begin());
  } else {
    law.n_coefficients = 0;
    const auto v = numbers_of(lining, "speed", where), mu = numbers_of(lining, "mu", where);
    if (v.size() < 2 || v.size() != mu.size()) throw std::invalid_argument(where + ": table needs >= 2 points");
    law.table = make_pchip(v, mu, Extrapolation::Linear);
  }
  return law;
}

HermiteCurve points_of(const py::handle& pts, Extrapolation e, const std::string& where) {
  const auto rows = pts.cast<std::vector<std::vector<double>>>();
  std::vector<double> x, y;
  for (const auto& r : rows) {
    if (r.size() != 2) throw std::invalid_argument(where + ": points are (x, y) pairs");
    x.push_back(r[0]);
    y.push_back(r[1]);
  }
  if (x.size() < 2) throw std::invalid_argument(where + ": need >= 2 points");
  return make_pchip(x, y, e);
}

std::unique_ptr<NativeDriveline> make_driveline(const py::dict& spec) {
  auto out = std::make_unique<NativeDriveline>();
  dl::Driveline& d = out->d;
  out->name = spec.contains("name") ? spec["name"].cast<std::string>() : "driveline";
  const auto bodies = spec["bodies"].cast<py::list>();
  if (bodies.size() < 2 || bodies.size() > static_cast<std::size_t>(dl::kMaxBodies))
    throw std::invalid_argument("bodies: between 2 and 32 are allowed");
  d.n_bodies = static_cast<int>(bodies.size());
  for (int b = 0; b < d.n_bodies; ++b) {
    const auto body = bodies[static_cast<std::size_t>(b)].cast<py::dict>();
    const std::string where = "bodies[" + std::to_string(b) + "]";
    out->bodies.push_back(body["name"].cast<std::string>());
    d.inertia[b] = number_of(body, "inertia", where);
    d.ground_damping[b] = body.contains("ground_damping") ? body["ground_damping"].cast<double>() : 0.0;
    d.initial_speed[b] = body.contains("initial_speed") ? body["initial_speed"].cast<double>() : 0.0;
  }
  auto body_index = [&](const py::dict& e, const char* key, const std::string& where) {
    const int i = e[key].cast<int>();
    if (i < 0 || i >= d.n_bodies) throw std::invalid_argument(where + ": body index out of range");
    return i;
  };
  const auto comps = spec.contains("compliances") ? spec["compliances"].cast<py::list>() : py::list();
  if (comps.size() > static_cast<std::size_t>(dl::kMaxCompliances))
    throw std::invalid_argument("compliances: at most 64");
  for (std::size_t j = 0; j < comps.size(); ++j) {
    const auto c = comps[j].cast<py::dict>();
    const std::string where = "compliances[" + std::to_string(j) + "]";
    dl::Compliance k;
    k.a = body_index(c, "first", where);
    k.b = body_index(c, "second", where);
    k.ratio = c.contains("ratio") ? c["ratio"].cast<double>() : 1.0;
    k.scale = c.contains("scale") ? c["scale"].cast<double>() : 1.0;
    const auto angles = numbers_of(c, "angles", where), torques = numbers_of(c, "torques", where),
               stiff = numbers_of(c, "stiffness", where);
    if (angles.size() > static_cast<std::size_t>(kMaxDamperBreaks) || torques.size() != angles.size() ||
        stiff.size() != angles.size() + 1)
      throw std::invalid_argument(where + ": need n <= 7 break angles, n torques and n + 1 stiffnesses");
    k.spring.n_breaks = static_cast<int>(angles.size());
    std::copy(angles.begin(), angles.end(), k.spring.angle.begin());
    std::copy(torques.begin(), torques.end(), k.spring.torque.begin());
    std::copy(stiff.begin(), stiff.end(), k.spring.stiffness.begin());
    k.damping = c.contains("damping") ? c["damping"].cast<double>() : 0.0;
    k.hysteresis = c.contains("hysteresis") ? c["hysteresis"].cast<double>() : 0.0;
    d.compliances.push_back(k);
    d.initial_twist.push_back(c.contains("initial_twist") ? c["initial_twist"].cast<double>() : 0.0);
    out->compliances.push_back(c["name"].cast<std::string>());
  }
  const auto clutches = spec.contains("clutches") ? spec["clutches"].cast<py::list>() : py::list();
  if (clutches.size() > static_cast<std::size_t>(dl::kMaxClutches))
    throw std::invalid_argument("clutches: at most 8");
  d.n_clutches = static_cast<int>(clutches.size());
  for (std::size_t i = 0; i < clutches.size(); ++i) {
    const auto c = clutches[i].cast<py::dict>();
    const std::string where = "clutches[" + std::to_string(i) + "]";
    dl::Friction f;
    f.a = body_index(c, "first", where);
    f.b = body_index(c, "second", where);
    f.ratio = c.contains("ratio") ? c["ratio"].cast<double>() : 1.0;
    f.scale = c.contains("scale") ? c["scale"].cast<double>() : 1.0;
    f.law = law_of(c["lining"].cast<py::dict>(), where + ".lining");
    f.radius = number_of(c, "radius", where);
    f.faces = number_of(c, "faces", where);
    const auto model = c["model"].cast<std::string>();
    if (model != "karnopp" && model != "stick-slip")
      throw std::invalid_argument(where + ": model must be 'karnopp' or 'stick-slip'");
    f.exact = model == "stick-slip";
    f.band_speed = number_of(c, "band_speed", where);
    f.static_peak = c.contains("static_peak") ? c["static_peak"].cast<double>() : 1.0;
    f.torque_cap = c.contains("torque_cap") && !c["torque_cap"].is_none() ? c["torque_cap"].cast<double>()
                                                                          : std::numeric_limits<double>::infinity();
    const auto nf = c["normal_force"].cast<py::dict>();
    const auto kind = nf["kind"].cast<std::string>();
    if (kind == "cushion") {
      f.normal = dl::NormalCushion;
      f.max_clamp_load = number_of(nf, "max_clamp_load", where);
      f.plate_travel = number_of(nf, "plate_travel", where);
      f.cushion_travel = number_of(nf, "cushion_travel", where);
      f.release_time = number_of(nf, "release_time", where);
      f.cushion = points_of(nf["cushion"], Extrapolation::Clamp, where + ".cushion");
      f.release = points_of(nf["release"], Extrapolation::Clamp, where + ".release");
    } else if (kind == "signal") {
      f.normal = dl::NormalSignal;
      f.signal = signal_of(nf["terms"], where + ".normal_force");
    } else {
      throw std::invalid_argument(where + ": normal_force kind must be 'cushion' or 'signal'");
    }
    out->thermal_nodes.emplace_back();
    if (c.contains("thermal") && !c["thermal"].is_none()) {
      const auto th = c["thermal"].cast<py::dict>();
      const std::string w = where + ".thermal";
      dl::ThermalNetwork& net = f.thermal;
      const auto nodes = th["nodes"].cast<py::list>();
      if (nodes.empty() || nodes.size() > static_cast<std::size_t>(dl::kMaxThermalNodes))
        throw std::invalid_argument(w + ": 1 to 8 nodes");
      net.n = static_cast<int>(nodes.size());
      for (int k = 0; k < net.n; ++k) {
        const auto nd = nodes[static_cast<std::size_t>(k)].cast<py::dict>();
        const std::string wn = w + ".nodes[" + std::to_string(k) + "]";
        out->thermal_nodes.back().push_back(nd["name"].cast<std::string>());
        net.capacity[k] = number_of(nd, "capacity", wn);
        net.split[k] = number_of(nd, "split", wn);
        net.weight[k] = number_of(nd, "weight", wn);
        net.initial[k] = number_of(nd, "initial", wn);
        net.h0[k] = number_of(nd, "h0", wn);
        net.h1[k] = number_of(nd, "h1", wn);
        net.convection_body[k] = nd.contains("convection_body") ? nd["convection_body"].cast<int>() : -1;
        net.convection_factor[k] = nd.contains("convection_factor") ? nd["convection_factor"].cast<double>() : 1.0;
      }
      const auto links = th.contains("links") ? th["links"].cast<py::list>() : py::list();
      if (links.size() > static_cast<std::size_t>(dl::kMaxThermalLinks))
        throw std::invalid_argument(w + ": at most 16 links");
      net.n_links = static_cast<int>(links.size());
      for (int l = 0; l < net.n_links; ++l) {
        const auto lk = links[static_cast<std::size_t>(l)].cast<py::dict>();
        net.link_a[l] = lk["a"].cast<int>();
        net.link_b[l] = lk["b"].cast<int>();
        net.conductance[l] = number_of(lk, "conductance", w + ".links");
      }
      net.ambient = number_of(th, "ambient", w);
      net.reference_speed = number_of(th, "reference_speed", w);
      net.exponent = number_of(th, "exponent", w);
      if (th.contains("laws")) {
        for (const auto& item : th["laws"].cast<py::list>()) {
          const auto lw = item.cast<py::dict>();
          f.law_temperature.push_back(number_of(lw, "temperature", w + ".laws"));
          f.laws.push_back(law_of(lw["lining"].cast<py::dict>(), w + ".laws.lining"));
        }
      }
    }
    if (c.contains("excitations")) {
      const auto ex = c["excitations"].cast<py::list>();
      if (ex.size() > static_cast<std::size_t>(dl::kMaxHarmonics))
        throw std::invalid_argument(where + ": at most 16 excitation terms");
      for (std::size_t k = 0; k < ex.size(); ++k) {
        const auto h = ex[k].cast<py::dict>();
        const std::string w = where + ".excitations[" + std::to_string(k) + "]";
        dl::Harmonic hh;
        const auto kind = h["kind"].cast<std::string>();
        if (kind == "load") hh.kind = dl::HarmonicLoad;
        else if (kind == "runout") hh.kind = dl::HarmonicRunout;
        else if (kind == "radius") hh.kind = dl::HarmonicRadius;
        else throw std::invalid_argument(w + ": kind must be 'load', 'runout' or 'radius'");
        hh.order = number_of(h, "order", w);
        hh.amplitude = number_of(h, "amplitude", w);
        hh.phase = number_of(h, "phase", w);
        hh.angle = angle_spec(h["angle"], d.n_bodies, w + ".angle");
        f.harmonics.push_back(hh);
      }
    }
    if (!(f.radius > 0 && f.faces > 0 && f.band_speed > 0 && f.static_peak >= 1.0 && f.torque_cap > 0))
      throw std::invalid_argument(where + ": radius, faces, band_speed, torque_cap > 0 and static_peak >= 1 needed");
    d.friction.push_back(f);
    out->clutches.push_back(c["name"].cast<std::string>());
  }
  const auto sources = spec.contains("sources") ? spec["sources"].cast<py::list>() : py::list();
  if (sources.size() > 32) throw std::invalid_argument("sources: at most 32");
  for (std::size_t i = 0; i < sources.size(); ++i) {
    const auto s = sources[i].cast<py::dict>();
    const std::string where = "sources[" + std::to_string(i) + "]";
    dl::Source src;
    src.body = body_index(s, "body", where);
    src.factor = s.contains("factor") ? s["factor"].cast<double>() : 1.0;
    const auto tq = s["torque"].cast<py::dict>();
    const auto kind = tq["kind"].cast<std::string>();
    if (kind == "signal") {
      src.kind = dl::SourceSignal;
      src.torque = signal_of(tq["terms"], where);
    } else if (kind == "map") {
      src.kind = dl::SourceMap;
      src.speed = numbers_of(tq, "speed", where, 1000);
      src.throttle = numbers_of(tq, "throttle", where, 1000);
      const auto rows = tq["torque"].cast<std::vector<std::vector<double>>>();
      if (src.speed.empty() || src.throttle.empty() || rows.size() != src.speed.size())
        throw std::invalid_argument(where + ": the map needs one torque row per speed");
      for (const auto& r : rows) {
        if (r.size() != src.throttle.size()) throw std::invalid_argument(where + ": one torque per throttle");
        src.table.insert(src.table.end(), r.begin(), r.end());
      }
      src.throttle_signal = signal_of(tq["throttle_signal"], where + ".throttle_signal");
    } else if (kind == "drag") {
      src.kind = dl::SourceDrag;
      src.drag = number_of(tq, "coefficient", where);
      if (!(src.drag >= 0.0)) throw std::invalid_argument(where + ": drag coefficient must be >= 0");
    } else {
      throw std::invalid_argument(where + ": torque kind must be 'signal', 'map' or 'drag'");
    }
    if (s.contains("governor") && !s["governor"].is_none()) {
      const auto g = s["governor"].cast<py::dict>();
      const std::string w = where + ".governor";
      src.governed = true;
      src.governor.idle_speed = number_of(g, "idle_speed", w);
      src.governor.kp = number_of(g, "kp", w);
      src.governor.ki = number_of(g, "ki", w);
      src.governor.torque_min = number_of(g, "torque_min", w);
      src.governor.torque_max = number_of(g, "torque_max", w);
      src.governor.tracking = number_of(g, "tracking", w);
      src.governor.initial_integral = g.contains("initial_integral") ? g["initial_integral"].cast<double>() : 0.0;
    }
    if (s.contains("pulses")) {
      const auto ps = s["pulses"].cast<py::list>();
      if (ps.size() > static_cast<std::size_t>(dl::kMaxPulses)) throw std::invalid_argument(where + ": at most 8 pulses");
      for (std::size_t k = 0; k < ps.size(); ++k) {
        const auto p = ps[k].cast<py::dict>();
        const std::string w = where + ".pulses[" + std::to_string(k) + "]";
        src.pulses.push_back({number_of(p, "order", w), number_of(p, "amplitude", w), number_of(p, "ratio", w),
                              number_of(p, "phase", w)});
      }
    }
    out->sources.push_back(s.contains("name") ? s["name"].cast<std::string>() : "source" + std::to_string(i));
    d.sources.push_back(std::move(src));
  }
  const auto grounds = spec.contains("ground") ? spec["ground"].cast<py::list>() : py::list();
  if (grounds.size() > static_cast<std::size_t>(dl::kMaxGround))
    throw std::invalid_argument("ground: at most 8 ground friction elements");
  for (std::size_t i = 0; i < grounds.size(); ++i) {
    const auto g = grounds[i].cast<py::dict>();
    const std::string where = "ground[" + std::to_string(i) + "]";
    dl::Friction f;
    f.a = body_index(g, "body", where);
    f.b = f.a;
    f.scale = g.contains("scale") ? g["scale"].cast<double>() : 1.0;
    f.signal = signal_of(g["capacity"], where + ".capacity");
    d.ground.push_back(f);
    out->grounds.push_back(g["name"].cast<std::string>());
  }
  d.finalize();
  return out;
}

dl::Engagement& thread_driveline_engagement() {
  thread_local std::unique_ptr<dl::Engagement> e;
  if (!e) e = std::make_unique<dl::Engagement>();
  return *e;
}

py::dict run_driveline(const NativeDriveline& nd, const Array& y0, const Array& t_out, double rtol,
                       double atol, long max_steps, long max_events, double max_step, int max_order,
                       bool stability_limit_detection, int method) {
  const dl::Driveline& d = nd.d;
  if (y0.size() != d.n_states) throw std::invalid_argument("initial state: expected n_states values");
  const int n = static_cast<int>(t_out.size());
  const int cols = dl::column_count(d);
  py::array_t<double> out({std::max(n, 0), cols});
  const RunOptions opt = run_options(rtol, atol, max_steps, max_events, max_step, max_order,
                                     stability_limit_detection, method);
  dl::Status st;
  {
    const double* t = t_out.data();
    const double* y = y0.data();
    double* o = out.mutable_data();
    py::gil_scoped_release nogil;
    st = thread_driveline_engagement().run(d, y, opt, t, n, o);
  }
  py::array_t<double> events({static_cast<int>(st.events.size()), 4});
  auto ev = events.mutable_unchecked<2>();
  for (std::size_t i = 0; i < st.events.size(); ++i) {
    ev(i, 0) = st.events[i].t;
    ev(i, 1) = st.events[i].kind;
    ev(i, 2) = st.events[i].element;
    ev(i, 3) = st.events[i].value;
  }
  return run_dict(st, out, events);
}

dl::Mode dl_mode(const NativeDriveline& nd, const py::tuple& m) {
  const dl::Driveline& d = nd.d;
  if (m.size() != 3) throw std::invalid_argument("mode: (regions, capped, stages)");
  const auto region = m[0].cast<std::vector<int>>();
  const auto capped = m[1].cast<std::vector<bool>>();
  const auto stage = m[2].cast<std::vector<int>>();
  if (region.size() != static_cast<std::size_t>(d.n_friction) || capped.size() != region.size() ||
      stage.size() != static_cast<std::size_t>(d.n_compliances))
    throw std::invalid_argument("mode: one region and cap per friction element, one stage per compliance");
  dl::Mode mode;
  for (std::size_t e = 0; e < region.size(); ++e) {
    mode.region[e] = static_cast<signed char>(region[e]);
    mode.capped[e] = capped[e];
  }
  for (std::size_t j = 0; j < stage.size(); ++j) {
    if (stage[j] < 0 || stage[j] > d.compliances[j].spring.n_breaks)
      throw std::invalid_argument("mode: stage " + std::to_string(stage[j]) + " of compliance " +
                                  std::to_string(j) + " is not one of its stages 0.." +
                                  std::to_string(d.compliances[j].spring.n_breaks));
    mode.stage[j] = static_cast<signed char>(stage[j]);
  }
  for (std::size_t e = 0; e < region.size(); ++e)
    if (region[e] < -1 || region[e] > 2) throw std::invalid_argument("mode: regions are -1, 0, 1 or 2");
  return mode;
}

py::tuple dl_mode_tuple(const dl::Driveline& d, const dl::Mode& m) {
  py::list region, capped, stage;
  for (int e = 0; e < d.n_friction; ++e) {
    region.append(static_cast<int>(m.region[e]));
    capped.append(static_cast<bool>(m.capped[e]));
  }
  for (int j = 0; j < d.n_compliances; ++j) stage.append(static_cast<int>(m.stage[j]));
  return py::make_tuple(region, capped, stage);
}

const double* dl_state(const dl::Driveline& d, const Array& y) {
  if (y.size() != d.n_states) throw std::invalid_argument("state: expected n_states values");
  return y.data();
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
  mod.def("run_batch_overrides", &batch_overrides, py::arg("model"), py::arg("base_numbers"),
          py::arg("slots"), py::arg("values"), py::arg("t_out"), py::arg("rtol"), py::arg("atol"),
          py::arg("max_steps"), py::arg("max_events"), py::arg("max_step"), py::arg("max_order"),
          py::arg("stability_limit_detection"), py::arg("method"), py::arg("threads"),
          "Simulate a base model with per-sample overrides of its plain numbers, each sample's "
          "model built in the worker threads (GIL released); metrics, flags, times, steps and "
          "the (index, flag name, message) of the failures.");
  mod.attr("OVERRIDE_SLOTS") = py::dict(
      py::arg("inertia") = static_cast<int>(kSlotInertia),
      py::arg("shaft_stiffness") = static_cast<int>(kSlotShaftStiffness),
      py::arg("damping") = static_cast<int>(kSlotDamping),
      py::arg("mean_radius") = static_cast<int>(kSlotMeanRadius),
      py::arg("friction_faces") = static_cast<int>(kSlotFrictionFaces),
      py::arg("torque_cap") = static_cast<int>(kSlotTorqueCap),
      py::arg("band_speed") = static_cast<int>(kSlotBandSpeed),
      py::arg("max_clamp_load") = static_cast<int>(kSlotMaxClampLoad),
      py::arg("plate_travel") = static_cast<int>(kSlotPlateTravel),
      py::arg("cushion_travel") = static_cast<int>(kSlotCushionTravel),
      py::arg("release_time") = static_cast<int>(kSlotReleaseTime),
      py::arg("flywheel_speed") = static_cast<int>(kSlotFlywheelSpeed),
      py::arg("driven_speed") = static_cast<int>(kSlotDrivenSpeed),
      py::arg("wheel_radius") = static_cast<int>(kSlotWheelRadius),
      py::arg("gearbox_ratio") = static_cast<int>(kSlotGearboxRatio),
      py::arg("differential_ratio") = static_cast<int>(kSlotDifferentialRatio),
      py::arg("friction_coefficient") = static_cast<int>(kSlotFrictionCoefficient));
  mod.def("run", &run, py::arg("model"), py::arg("y0"), py::arg("t_out"), py::arg("rtol"),
          py::arg("atol"), py::arg("max_steps"), py::arg("max_events"), py::arg("max_step"),
          py::arg("max_order") = 5, py::arg("stability_limit_detection") = false,
          py::arg("method") = static_cast<int>(MethodAuto),
          "Integrate one engagement; returns a dict with the output rows, events, stats and "
          "the CVODE flag. Releases the GIL.");

  py::dict dl_kinds;
  dl_kinds["lock_up"] = static_cast<int>(dl::EventLockUp);
  dl_kinds["slip"] = static_cast<int>(dl::EventSlip);
  dl_kinds["cap_on"] = static_cast<int>(dl::EventCapOn);
  dl_kinds["cap_off"] = static_cast<int>(dl::EventCapOff);
  dl_kinds["stage"] = static_cast<int>(dl::EventStage);
  dl_kinds["contact"] = static_cast<int>(dl::EventContact);
  dl_kinds["release_end"] = static_cast<int>(dl::EventReleaseEnd);
  dl_kinds["law_change"] = static_cast<int>(dl::EventLawChange);
  dl_kinds["washer_stick"] = static_cast<int>(dl::EventWasherStick);
  dl_kinds["washer_slip"] = static_cast<int>(dl::EventWasherSlip);
  dl_kinds["ground_stick"] = static_cast<int>(dl::EventGroundStick);
  dl_kinds["ground_slip"] = static_cast<int>(dl::EventGroundSlip);
  mod.attr("DRIVELINE_EVENT_KINDS") = dl_kinds;
  mod.attr("DRIVELINE_LIMITS") = py::dict(
      py::arg("bodies") = dl::kMaxBodies, py::arg("compliances") = dl::kMaxCompliances,
      py::arg("clutches") = dl::kMaxClutches, py::arg("washers") = dl::kMaxWashers,
      py::arg("states") = dl::kMaxStates, py::arg("roots") = dl::kMaxRoots,
      py::arg("signal_terms") = dl::kMaxTerms, py::arg("breaks") = kMaxDamperBreaks);

  py::class_<NativeDriveline>(mod, "DrivelineModel",
                              "Any driveline (reduced bodies, compliances, clutches, sources) as "
                              "the native core uses it; built from Driveline.native_spec().")
      .def(py::init(&make_driveline), py::arg("spec"))
      .def_property_readonly("name", [](const NativeDriveline& nd) { return nd.name; })
      .def_property_readonly("n_states", [](const NativeDriveline& nd) { return nd.d.n_states; })
      .def_property_readonly("n_bodies", [](const NativeDriveline& nd) { return nd.d.n_bodies; })
      .def_property_readonly("n_friction", [](const NativeDriveline& nd) { return nd.d.n_friction; })
      .def_property_readonly("n_roots", [](const NativeDriveline& nd) { return nd.d.n_roots; })
      .def_property_readonly("stops", [](const NativeDriveline& nd) { return nd.d.stops; })
      .def_property_readonly("columns", [](const NativeDriveline& nd) {
        return dl::column_names(nd.d, nd.bodies, nd.compliances, nd.clutches, nd.sources, nd.thermal_nodes);
      })
      .def("initial_state", [](const NativeDriveline& nd) {
        const auto y = dl::initial_state(nd.d);
        return py::array_t<double>(y.size(), y.data());
      })
      .def("load", [](const NativeDriveline& nd, int e, double t) {
        if (e < 0 || e >= nd.d.n_friction) throw std::invalid_argument("friction element out of range");
        return nd.d.friction[static_cast<std::size_t>(e)].load(t);
      }, py::arg("element"), py::arg("t"))
      .def("load_at", [](const NativeDriveline& nd, int e, double t, const Array& y) {
        if (e < 0 || e >= nd.d.n_friction) throw std::invalid_argument("friction element out of range");
        double rho = 1.0;
        const double fn = dl::clutch_load(nd.d, nd.d.friction[static_cast<std::size_t>(e)], t, dl_state(nd.d, y),
                                          std::numeric_limits<double>::quiet_NaN(), &rho);
        return py::make_tuple(fn, rho);
      }, py::arg("element"), py::arg("t"), py::arg("y"),
         "(normal force [N], friction-radius factor) with the geometric excitations at (t, y)")
      .def_property_readonly("n_controls", [](const NativeDriveline& nd) { return nd.d.n_controls; })
      .def_property_readonly("n_thermal", [](const NativeDriveline& nd) { return nd.d.n_thermal; })
      .def("mode_at", [](const NativeDriveline& nd, double t, const Array& y) {
        dl::Constraints c;
        return dl_mode_tuple(nd.d, dl::mode_at(nd.d, t, dl_state(nd.d, y), c));
      }, py::arg("t"), py::arg("y"))
      .def("rhs", [](const NativeDriveline& nd, const py::tuple& mode, double t, const Array& y) {
        const dl::Mode m = dl_mode(nd, mode);
        dl::Constraints c;
        dl::build_constraints(nd.d, m, c);
        std::vector<double> dy(static_cast<std::size_t>(nd.d.n_states));
        double p[dl::kEnergies];
        dl::rhs(nd.d, m, c, t, dl_state(nd.d, y), dy.data(), p);
        return py::make_tuple(py::array_t<double>(dy.size(), dy.data()),
                              py::array_t<double>(dl::kEnergies, p));
      }, py::arg("mode"), py::arg("t"), py::arg("y"), "(dy/dt, dissipated powers) in a mode")
      .def("linearise", [](const NativeDriveline& nd, const py::tuple& mode, double t, const Array& y) {
        const dl::Mode m = dl_mode(nd, mode);
        dl::Constraints c;
        dl::build_constraints(nd.d, m, c);
        dl::Mat A;
        dl::Vec b;
        dl::linearise(nd.d, m, c, t, dl_state(nd.d, y), -1, A, b);
        const auto n = static_cast<py::ssize_t>(nd.d.n_states);
        py::array_t<double> Aout({n, n});
        auto a = Aout.mutable_unchecked<2>();
        for (py::ssize_t i = 0; i < n; ++i)
          for (py::ssize_t j = 0; j < n; ++j) a(i, j) = A(i, j);
        return py::make_tuple(Aout, py::array_t<double>(n, b.data()));
      }, py::arg("mode"), py::arg("t"), py::arg("y"), "(A, b): y' ~ A y + b about y")
      .def("roots", [](const NativeDriveline& nd, const py::tuple& mode, double t, const Array& y) {
        const dl::Mode m = dl_mode(nd, mode);
        dl::Constraints c;
        dl::build_constraints(nd.d, m, c);
        std::vector<double> g(static_cast<std::size_t>(nd.d.n_roots));
        dl::roots(nd.d, m, c, t, dl_state(nd.d, y), g.data());
        return py::array_t<double>(g.size(), g.data());
      }, py::arg("mode"), py::arg("t"), py::arg("y"));
  mod.def("run_driveline", &run_driveline, py::arg("model"), py::arg("y0"), py::arg("t_out"),
          py::arg("rtol"), py::arg("atol"), py::arg("max_steps"), py::arg("max_events"),
          py::arg("max_step"), py::arg("max_order") = 5, py::arg("stability_limit_detection") = false,
          py::arg("method") = static_cast<int>(MethodAuto),
          "Integrate one engagement of any driveline; returns a dict with the output rows, events "
          "(t, kind, element, value), stats and the flag. Releases the GIL.");
}
