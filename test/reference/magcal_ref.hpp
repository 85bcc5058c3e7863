/* SPDX-License-Identifier: Apache-2.0 */
// Independent reference implementation of the magcal calibration filter
// (attitude-independent unscented Kalman filter on the field magnitude), in
// C++17 with Eigen 3.4: dense covariance, Eigen's LLT for the square root.
//
// Written from the algorithm statement, not from src/magcal.c, so that the
// test in test_reference.cpp compares two independent implementations. Host
// test code only: Eigen is never used by flight code.
//
// Two readings of the algorithm statement that it fixes:
//   - lag 1, model 12/18: the first sample (no previous duty) is rejected
//     with "no duty history" and only records its duty and its time, so the
//     next sample predicts over the time since it;
//   - model 9 uses no duty, so it needs no duty history: with lag 1 its
//     first sample is used like any other.
//
// Units inside the filter are normalised: every field, bias and K value is
// divided by the nominal field N (field_norm_nT); D is dimensionless.
// State x (n = 9, 12 or 18):
//   [b/N (3), D11 D22 D33 D12 D13 D23 (6),
//    K/N: none | K11 K22 K33 (n = 12) | K11 K12 ... K33 row-major (n = 18)].
#ifndef MAGCAL_REF_HPP
#define MAGCAL_REF_HPP

#include <Eigen/Dense>

#include <cstdint>

namespace magcal_ref {

/// What the reference did with a sample (the subset of the library's
/// statuses that the algorithm itself can produce).
enum class Status {
    ok,              ///< the sample updated the estimate
    no_duty_history, ///< lag 1, model 12/18, no previous duty: only duty and time recorded
    outlier,         ///< NIS above the gate: x unchanged, P keeps the prediction
    cov_not_pd       ///< the predicted covariance failed LLT (never expected)
};

/// Filter parameters in physical units, as in the library's configuration.
struct Params {
    int n = 18;             ///< 9, 12 or 18
    int lag = 0;            ///< 0 or 1
    double norm_nT = 50000; ///< N
    double noise_nT[3] = {100, 100, 100};
    double ref_sigma_nT = 100;
    double ref_sigma_rel = 0;
    double bias_rw_nT_sqrt_s = 0.01;
    double d_rw_sqrt_s = 1e-7;
    double k_rw_nT_sqrt_s = 0.01;
    double gate_nis = 25;
    double alpha = 1, beta = 2, kappa = 0;
    /// true: the unscented transform in the 3 dimensions of y = M x + c
    /// (MAGCAL_UKF_MEASUREMENT); false: in the n dimensions of the state.
    bool measurement_transform = true;
    double init_bias_nT[3] = {0, 0, 0};
    double init_D[6] = {0, 0, 0, 0, 0, 0};
    double init_K_nT[3][3] = {{0, 0, 0}, {0, 0, 0}, {0, 0, 0}};
    double init_bias_sigma_nT = 5000;
    double init_d_sigma = 0.05;
    double init_k_sigma_nT = 2000;
};

struct Sample {
    std::int64_t t_us = 0;
    double b_nT[3] = {0, 0, 0};
    double duty[3] = {0, 0, 0};
    double href_nT = 0;
    double href_sigma_nT = 0; ///< 0: use ref_sigma_nT
};

struct StepResult {
    Status status = Status::ok;
    double innovation_nT = 0; ///< nu * N (0 if not computed)
    double nis = 0;           ///< nu^2 / Pzz (0 if not computed)
    double pzz = 0;           ///< innovation variance, normalised (0 if not computed)
    double u_eff[3] = {0, 0, 0}; ///< duty that acted on the sample (0 if not computed)
};

/// Estimate in physical units (same layout as magcal_estimate_t).
struct Estimate {
    double bias_nT[3], bias_sigma_nT[3];
    double D[6], D_sigma[6];
    double K_nT[3][3], K_sigma_nT[3][3]; ///< zero where the model has none
};

class Filter {
  public:
    explicit Filter(const Params &p);

    StepResult step(const Sample &s);

    const Eigen::VectorXd &x() const { return x_; }
    const Eigen::MatrixXd &P() const { return P_; }
    /// Scale from normalised to physical units of each state (N or 1).
    const Eigen::VectorXd &unit() const { return unit_; }
    Estimate estimate() const;
    /// Calibrated field (nT) of a raw sample with the current estimate:
    /// (I + D) B - b - K u.
    Eigen::Vector3d apply(const double b_nT[3], const double u[3]) const;
    int n() const { return static_cast<int>(x_.size()); }

  private:
    /// y = (I + D(x)) B - b(x) - K(x) u, all normalised.
    Eigen::Vector3d corrected(const Eigen::VectorXd &x, const Eigen::Vector3d &B,
                              const Eigen::Vector3d &u) const;

    Params p_;
    Eigen::VectorXd x_, P0diag_, q_, unit_;
    Eigen::MatrixXd P_;
    double gamma_ = 0, wm0_ = 0, wc0_ = 0, wi_ = 0;
    bool have_time_ = false;
    bool have_prev_duty_ = false;
    std::int64_t t_prev_us_ = 0;
    Eigen::Vector3d prev_duty_ = Eigen::Vector3d::Zero();
};

} // namespace magcal_ref

#endif
