// The interface the closed loop (run.cpp) calls each control period: the optimal controller's
// period (period.cpp, OptimalPeriod) and the PID baselines' (pid.cpp, PidPeriod) implement it.
//
// Flat layouts (row-major, as numpy's C order), with m task axes, n joints, c decision columns:
//   signals: e (m) | edot (m) | F (m) | tau_c (n) | tau_o (n) | tau (n) | cost (1) | dI/du (c)
//   state:   the period's own (state_size() doubles; the PID's is z (m))
// advance() returns 0, or non-zero when the Python period must rerun the sample (it raises the
// library's own error, or hands the loop back): 1 a non-finite torque or sensitivity, 2 a
// runaway tau_o.
#pragma once

#include "common.hpp"

namespace ocr_native {

class ControlPeriod {
public:
  virtual ~ControlPeriod() = default;
  virtual long state_size() const = 0;
  virtual long signal_size() const = 0;
  // One period at the measured (q, v) and target (x_d, xd_d): writes next (state_size),
  // signals (signal_size) and saturated (n).
  virtual int advance(const double *q, const double *v, const double *x_d, const double *xd_d,
                      const double *state, long samples, double *next, double *signals,
                      bool *saturated) = 0;
};

// Registers ControlPeriod (the base the periods' Python classes derive from).
void register_run(nb::module_ &m);
void register_pid(nb::module_ &m);

}  // namespace ocr_native
