// ClosedLoop: samples k0..k1 of ocr.sim.simulate's loop in one call, for a controller period
// (ControlPeriod: the optimal controller's or the PID's) on the compiled nominal plant
// (PlantRK4). Per sample k, as the Python loop: t = k dt, the measurement (exact, or the encoder
// of set_encoder: ocr.sim.simulate._measure, its noise drawn beforehand in Python), the period
// at it and the target row k (sampled beforehand), the log row k (t, q, v, the task
// position at q on the log's model, e, edot, tau, tau_task, tau_o, saturated, cost), then, unless
// k is the run's last sample, the plant over one period and the state check (finite, every
// |v_i| < max_velocity).
//
// The Gauss-Newton guard (ocr.control.updates.guard_step) runs here on the period's cost when
// guard_window > 0; a sample whose period asks for Python (period.hpp), whose guard trips, or
// (guarded) whose next state is not finite ends the call before its log row: the Python loop
// reruns it (the library's error, or the hand-back of ocr.control.period._handed_back).
//
// run() returns (0, k1), (1, k) for that hand-over at sample k, or (2, k + 1) when the state
// after sample k failed the check (its row is logged; q, v hold the failed state).
//
// An orientation or pose task (set_tracked): the period's targets are the task kind's arrays of
// task_kinematics.hpp (value_size and rate_size doubles per sample, in x_d and xd_d), and the
// log row's x is the frame's placement at q on the log's model (translation (3), rotation (9,
// row-major): 12 per sample), from which ocr.sim.compiled_log derives the rotational columns
// (ocr.sim.task_paths.TaskLog, the task's error) with the Python loop's own numpy calls. These
// three arrays are the chunk's own (row k - k0 for sample k), not the run's.

#include "period.hpp"
#include "plant.hpp"

#include <nanobind/stl/pair.h>
#include <nanobind/stl/vector.h>

#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/spatial/explog.hpp>

#include <algorithm>
#include <cmath>
#include <memory>
#include <string>
#include <utility>
#include <vector>

namespace ocr_native {

namespace {

using Vec = nb::ndarray<double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using CVec = nb::ndarray<const double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using Bools = nb::ndarray<bool, nb::ndim<1>, nb::c_contig, nb::device::cpu>;

bool all_finite(const double *x, long size) {
  for (long i = 0; i < size; ++i)
    if (!std::isfinite(x[i])) return false;
  return true;
}

void need(const char *name, std::size_t got, long want) {
  if (static_cast<long>(got) < want)
    throw nb::value_error((std::string(name) + " has " + std::to_string(got) +
                           " entries, needs " + std::to_string(want)).c_str());
}

}  // namespace

class ClosedLoop {
public:
  // guard: window (samples; <= 0: no guard), fast window (samples; <= 0: none), growth, rises
  // (ocr.control.constants).
  ClosedLoop(nb::object period, nb::object plant, nb::object log_model, long frame_id,
             std::vector<int> axes, double dt, double max_velocity, long window,
             long fast_window, double growth, long rises)
      : period_obj_(period), plant_obj_(plant), log_obj_(log_model),
        period_(nb::cast<ControlPeriod &>(period)), plant_(nb::cast<PlantRK4 &>(plant)),
        log_model_(model_from_python(log_model)), log_data_(log_model_),
        frame_(static_cast<pinocchio::FrameIndex>(frame_id)), axes_(axes), dt_(dt),
        max_velocity_(max_velocity), window_(window), fast_window_(fast_window),
        growth_(growth), rises_(rises) {
    nq_ = plant_.nq();
    n_ = plant_.nv();
    m_ = static_cast<long>(axes_.size());
    if (log_model_.nq != nq_ || log_model_.nv != n_)
      throw nb::value_error("the log's model and the plant's differ in size");
    if (frame_id < 0 || frame_id >= static_cast<long>(log_model_.nframes))
      throw nb::value_error("frame_id out of range");
    for (int a : axes_)
      if (a < 0 || a > 2) throw nb::value_error("axes are world axes 0, 1, 2");
    state_size_ = period_.state_size();
    signal_size_ = period_.signal_size();
    if (signal_size_ < 3 * m_ + 3 * n_ + 1)
      throw nb::value_error("the period's signals are smaller than the common layout");
    next_.assign(static_cast<std::size_t>(state_size_), 0.0);
    sig_.assign(static_cast<std::size_t>(signal_size_), 0.0);
    sat_.reset(new bool[static_cast<std::size_t>(n_)]);
    value_size_ = rate_size_ = x_size_ = m_;
  }

  // An orientation or pose task of m axes whose targets are value_size, rate_size doubles per
  // sample; x logs the frame's placement (12 per sample).
  void set_tracked(long m, long value_size, long rate_size) {
    if (m < 1 || m > 6) throw nb::value_error("a task has 1 to 6 axes");
    if (value_size < 1 || rate_size < 1) throw nb::value_error("bad target sizes");
    if (signal_size_ < 3 * m + 3 * n_ + 1)
      throw nb::value_error("the period's signals are smaller than the common layout");
    m_ = m;
    value_size_ = value_size;
    rate_size_ = rate_size;
    x_size_ = 12;
    tracked_ = true;
  }

  // The encoder of ocr.sim.simulate._measure on the plant's model: the neutral configuration,
  // the count step [rad] (0: none), whether position / velocity noise is added (drawn in Python,
  // passed to run()), and whether v is the difference of measured positions.
  void set_encoder(nb::object model, std::vector<double> neutral, double step,
                   bool position_noise, bool velocity_noise, bool from_positions) {
    enc_obj_ = model;
    enc_model_ = &model_from_python(model);
    if (enc_model_->nq != nq_ || enc_model_->nv != n_)
      throw nb::value_error("the encoder's model and the plant's differ in size");
    check_size("neutral", neutral.size(), nq_);
    neutral_ = Eigen::Map<const Eigen::VectorXd>(neutral.data(), nq_);
    step_ = step;
    position_noise_ = position_noise;
    velocity_noise_ = velocity_noise;
    from_positions_ = from_positions;
    angles_ = Eigen::VectorXd::Zero(n_);
    qm_ = Eigen::VectorXd::Zero(nq_);
    vm_ = Eigen::VectorXd::Zero(n_);
    diff_ = Eigen::VectorXd::Zero(n_);
    prev_ = Eigen::VectorXd::Zero(nq_);
    qv_ = Eigen::VectorXd::Zero(nq_);
  }

  // Samples k0..k1 of a run of `steps`; q, v, state, guard (9) are read and updated in place,
  // previous (state_size) and last_signals (signal_size) receive the state and the signals of
  // the last sample run; the logs are the flattened (K, .) arrays of ocr.sim.simulate.
  std::pair<int, long> run(long k0, long k1, long steps, long samples, Vec q, Vec v, Vec state,
                           Vec previous, Vec guard, Vec last_signals, CVec x_d, CVec xd_d,
                           Vec t_log, Vec q_log, Vec v_log, Vec x_log, Vec e_log,
                           Vec edot_log, Vec tau_log, Vec task_log, Vec tau_o_log,
                           Bools sat_log, Vec cost_log, CVec position_noise,
                           CVec velocity_noise, Vec measured) {
    const long n = n_, m = m_, nq = nq_;
    check_size("q", q.shape(0), nq);
    check_size("v", v.shape(0), n);
    check_size("state", state.shape(0), state_size_);
    check_size("previous", previous.shape(0), state_size_);
    check_size("guard", guard.shape(0), 9);
    check_size("last_signals", last_signals.shape(0), signal_size_);
    if (k0 < 0 || k1 < k0 || k1 > steps) throw nb::value_error("bad sample range");
    const long vs = value_size_, rs = rate_size_, xs = x_size_;
    const long base = tracked_ ? k0 : 0;  // the sample of row 0 of x_d, xd_d and x
    need("x_d", x_d.shape(0), (k1 - base) * vs);
    need("xd_d", xd_d.shape(0), (k1 - base) * rs);
    need("t", t_log.shape(0), k1);
    need("q log", q_log.shape(0), k1 * nq);
    need("v log", v_log.shape(0), k1 * n);
    need("x log", x_log.shape(0), (k1 - base) * xs);
    need("e log", e_log.shape(0), k1 * m);
    need("edot log", edot_log.shape(0), k1 * m);
    need("tau log", tau_log.shape(0), k1 * n);
    need("tau_task log", task_log.shape(0), k1 * n);
    need("tau_o log", tau_o_log.shape(0), k1 * n);
    need("saturated log", sat_log.shape(0), k1 * n);
    need("cost log", cost_log.shape(0), k1);
    const bool encoded = enc_model_ != nullptr;
    if (encoded) {
      check_size("measured", measured.shape(0), nq + 1);
      if (position_noise_) need("position noise", position_noise.shape(0), (k1 - k0) * n);
      if (velocity_noise_) need("velocity noise", velocity_noise.shape(0), (k1 - k0) * n);
    }
    double *qp = q.data(), *vp = v.data(), *st = state.data(), *g = guard.data();
    const double *sg = sig_.data();
    const long S = state_size_;
    for (long k = k0; k < k1; ++k) {
      const double *qs = qp, *vms = vp;
      if (encoded) {
        measure(qp, vp, measured.data(), position_noise.data() + (k - k0) * n,
                velocity_noise.data() + (k - k0) * n);
        qs = qm_.data();
        vms = vm_.data();
      }
      if (period_.advance(qs, vms, x_d.data() + (k - base) * vs, xd_d.data() + (k - base) * rs,
                          st, samples,
                          next_.data(), sig_.data(), sat_.get()))
        return {1, k};
      const double cost = sg[3 * m + 3 * n];
      double gn[9];
      std::copy(g, g + 9, gn);
      if (window_ > 0) {
        guard_step(gn, cost, samples);
        if (gn[8] != 0.0 || !all_finite(next_.data(), S)) return {1, k};
      }
      t_log.data()[k] = static_cast<double>(k) * dt_;
      std::copy(qp, qp + nq, q_log.data() + k * nq);
      std::copy(vp, vp + n, v_log.data() + k * n);
      const Eigen::Map<const Eigen::VectorXd> qm(qp, nq);
      pinocchio::forwardKinematics(log_model_, log_data_, Eigen::Ref<const Eigen::VectorXd>(qm));
      const pinocchio::SE3 &placement =
          pinocchio::updateFramePlacement(log_model_, log_data_, frame_);
      if (tracked_) {
        double *row = x_log.data() + (k - base) * xs;
        for (int i = 0; i < 3; ++i) row[i] = placement.translation()[i];
        for (int i = 0; i < 3; ++i)
          for (int j = 0; j < 3; ++j) row[3 + 3 * i + j] = placement.rotation()(i, j);
      } else {
        for (long i = 0; i < m; ++i)
          x_log.data()[k * m + i] = placement.translation()[axes_[i]];
      }
      std::copy(sg, sg + m, e_log.data() + k * m);
      std::copy(sg + m, sg + 2 * m, edot_log.data() + k * m);
      std::copy(sg + 3 * m, sg + 3 * m + n, task_log.data() + k * n);
      std::copy(sg + 3 * m + n, sg + 3 * m + 2 * n, tau_o_log.data() + k * n);
      std::copy(sg + 3 * m + 2 * n, sg + 3 * m + 3 * n, tau_log.data() + k * n);
      std::copy(sat_.get(), sat_.get() + n, sat_log.data() + k * n);
      cost_log.data()[k] = cost;
      std::copy(st, st + S, previous.data());
      std::copy(next_.begin(), next_.end(), st);
      std::copy(gn, gn + 9, g);
      std::copy(sig_.begin(), sig_.end(), last_signals.data());
      if (encoded) {  // the previous measurement, for the next sample (or the Python loop)
        measured.data()[0] = 1.0;
        std::copy(qm_.data(), qm_.data() + nq, measured.data() + 1);
      }
      ++samples;
      if (k + 1 < steps) {
        plant_.advance(qp, vp, sg + 3 * m + 2 * n, dt_, qp, vp);
        if (!state_ok(qp, vp)) return {2, k + 1};
      }
    }
    return {0, k1};
  }

private:
  // ocr.sim.simulate._measure at (q, v); measured = (whether there is a previous measurement,
  // its q); the noise rows of this sample.
  void measure(const double *q, const double *v, const double *measured, const double *pn,
               const double *vn) {
    const long n = n_, nq = nq_;
    for (long j = 0; j < nq; ++j) qv_[j] = q[j];
    pinocchio::difference(*enc_model_, neutral_, qv_, angles_);
    if (step_ > 0.0)
      for (long j = 0; j < n; ++j) angles_[j] = std::nearbyint(angles_[j] / step_) * step_;
    if (position_noise_)
      for (long j = 0; j < n; ++j) angles_[j] = angles_[j] + pn[j];
    pinocchio::integrate(*enc_model_, neutral_, angles_, qm_);
    if (from_positions_) {
      if (measured[0] != 0.0) {
        for (long j = 0; j < nq; ++j) prev_[j] = measured[1 + j];
        pinocchio::difference(*enc_model_, prev_, qm_, diff_);
        for (long j = 0; j < n; ++j) vm_[j] = diff_[j] / dt_;
      } else {
        vm_.setZero();
      }
    } else {
      for (long j = 0; j < n; ++j) vm_[j] = v[j];
    }
    if (velocity_noise_)
      for (long j = 0; j < n; ++j) vm_[j] = vm_[j] + vn[j];
  }

  // ocr.control.updates.guard_step: (total, previous, record, rises; the same for the fast
  // windows; tripped) in place. (A guard on probation never runs here: after its first trip
  // the run goes on in the Python loop.)
  void guard_step(double *g, double cost, long samples) const {
    if (g[8] != 0.0) return;
    const bool trip = window_step(g, cost, samples, window_);
    bool fast = false;
    if (fast_window_ > 0 && samples >= window_) {  // after the first long window (the start's)
      if (samples == window_) g[6] = std::abs(g[2]);  // the fast windows start at its level
      fast = window_step(g + 4, cost, samples - window_, fast_window_);
    }
    if (fast && !trip) g[1] = g[5];  // the tripping window's mean (ocr.control.updates)
    g[8] = trip || fast ? 1.0 : 0.0;
  }

  // One sample of one time scale's windows (updates._window_step, the watching rule): (total,
  // previous, record, rises) in place; whether a window ends here and trips.
  bool window_step(double *g, double cost, long samples, long window) const {
    g[0] += cost;
    if ((samples + 1) % window) return false;
    const double mean = g[0] / static_cast<double>(window);
    const double rises = g[1] > 0.0 && mean > growth_ * g[1] ? g[3] + 1.0 : 0.0;
    const bool tripped = rises >= static_cast<double>(rises_) && mean > g[2];
    g[0] = 0.0;
    g[2] = std::max(g[2], mean);
    g[1] = mean;
    g[3] = rises;
    return tripped;
  }

  // ocr.sim.simulate._state_ok.
  bool state_ok(const double *q, const double *v) const {
    if (!all_finite(q, nq_) || !all_finite(v, n_)) return false;
    double top = 0.0;
    for (long j = 0; j < n_; ++j) top = std::max(top, std::abs(v[j]));
    return top < max_velocity_;
  }

  nb::object period_obj_, plant_obj_, log_obj_;  // kept alive
  ControlPeriod &period_;
  PlantRK4 &plant_;
  pinocchio::Model &log_model_;
  pinocchio::Data log_data_;
  pinocchio::FrameIndex frame_;
  std::vector<int> axes_;
  double dt_, max_velocity_;
  long window_, fast_window_;
  double growth_;
  long rises_;
  long nq_ = 0, n_ = 0, m_ = 0, state_size_ = 0, signal_size_ = 0;
  long value_size_ = 0, rate_size_ = 0, x_size_ = 0;  // per sample: x_d, xd_d, the x log
  bool tracked_ = false;
  std::vector<double> next_, sig_;
  std::unique_ptr<bool[]> sat_;
  // The encoder (set_encoder; none: the exact measurement).
  nb::object enc_obj_;
  pinocchio::Model *enc_model_ = nullptr;
  double step_ = 0.0;
  bool position_noise_ = false, velocity_noise_ = false, from_positions_ = false;
  Eigen::VectorXd neutral_, angles_, qm_, vm_, diff_, prev_, qv_;
};

// pinocchio::log3 of each of k rotations (row-major 9 each) into out (3 each): the orientation
// log's rotational columns (ocr.sim.compiled_log), as k calls of pin.log3 would give them.
void log3_rows(CVec rotations, Vec out) {
  const long k = static_cast<long>(rotations.shape(0)) / 9;
  if (static_cast<long>(rotations.shape(0)) != 9 * k)
    throw nb::value_error("rotations: 9 per row");
  check_size("out", out.shape(0), 3 * k);
  using RowMatrix3 = Eigen::Matrix<double, 3, 3, Eigen::RowMajor>;
  for (long i = 0; i < k; ++i) {
    const Eigen::Matrix3d r = Eigen::Map<const RowMatrix3>(rotations.data() + 9 * i);
    const Eigen::Vector3d phi = pinocchio::log3(r);
    for (int j = 0; j < 3; ++j) out.data()[3 * i + j] = phi[j];
  }
}

void register_run(nb::module_ &m) {
  m.def("log3_rows", &log3_rows, nb::arg("rotations"), nb::arg("out"),
        "pinocchio.log3 of each row-major rotation (9 per row) into out (3 per row).");
  nb::class_<ControlPeriod>(m, "ControlPeriod", "The base of the compiled control periods.");
  nb::class_<ClosedLoop>(m, "ClosedLoop")
      .def(nb::init<nb::object, nb::object, nb::object, long, std::vector<int>, double, double,
                    long, long, double, long>(),
           nb::arg("period"), nb::arg("plant"), nb::arg("log_model"), nb::arg("frame_id"),
           nb::arg("axes"), nb::arg("dt"), nb::arg("max_velocity"), nb::arg("guard_window"),
           nb::arg("guard_fast_window"), nb::arg("guard_growth"), nb::arg("guard_rises"))
      .def("run", &ClosedLoop::run, nb::arg("k0"), nb::arg("k1"), nb::arg("steps"),
           nb::arg("samples"), nb::arg("q"), nb::arg("v"), nb::arg("state"),
           nb::arg("previous"), nb::arg("guard"), nb::arg("last_signals"), nb::arg("x_d"),
           nb::arg("xd_d"), nb::arg("t"), nb::arg("q_log"), nb::arg("v_log"), nb::arg("x"),
           nb::arg("e"), nb::arg("edot"), nb::arg("tau"), nb::arg("tau_task"),
           nb::arg("tau_o"), nb::arg("saturated"), nb::arg("cost"), nb::arg("position_noise"),
           nb::arg("velocity_noise"), nb::arg("measured"),
           "Samples k0..k1 of the closed loop: (0, k1), (1, k) Python reruns sample k, or "
           "(2, k + 1) the state after sample k failed the check.")
      .def("set_encoder", &ClosedLoop::set_encoder, nb::arg("model"), nb::arg("neutral"),
           nb::arg("step"), nb::arg("position_noise"), nb::arg("velocity_noise"),
           nb::arg("from_positions"), "Measure through this encoder (default: exact).")
      .def("set_tracked", &ClosedLoop::set_tracked, nb::arg("m"), nb::arg("value_size"),
           nb::arg("rate_size"),
           "An orientation or pose task: the targets' sizes per sample; x logs the placement.");
}

}  // namespace ocr_native
