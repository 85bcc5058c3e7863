/* SPDX-License-Identifier: Apache-2.0 */
// Cross-check of the C library (float64 flavour, magcal_f64) against the
// independent Eigen reference filter in magcal_ref.cpp.
//
// Both filters are fed the same synthetic samples (test/support/synth.h)
// for 10,000 steps per run, for each model (9, 12, 18) and both duty lags,
// each with both unscented transforms (cfg.ukf_transform: the 3 dimensions
// of the corrected field, the default, and the n dimensions of the state),
// plus one run with injected outliers, a time gap, per-sample reference
// sigmas, a relative reference error, non-default UKF weights and large
// random walks. Defaults otherwise, sensor noise as generated; inputs for
// which the library's bounds and covariance repair never act (asserted:
// no STEP_SHORTENED or COV_REPAIRED flag, every status predicted). After
// every step the test compares: the status, the innovation and NIS, the
// state estimate, its sigmas, the calibrated field and residual; every 100
// steps and at the end the full covariance; at the end the counters.
//
// Tolerance (kTol = 1e-10, relative, every quantity). The two
// implementations evaluate the same formulas in a different order (the
// library forms z_j+- - z0 without cancellation, sums in its own order,
// factorises with its own Cholesky), so they agree to rounding only. Measured
// (gcc 12, x86-64, Eigen 3.4.0) with a library that follows the algorithm:
// state <= 1.9e-11, during the first ~300 steps where large gains amplify
// rounding (< 1e-13 after step 1000); sigma, covariance, innovation and NIS
// <= 2e-12; b_cal and residual <= 2e-14. 1e-10 leaves a margin of 5x on the
// state and 50x on the rest. What it catches: a wrong weight, lag or R moves
// the results by 1e-5 or more; one second too little process noise at the
// start of a lag-1 run moves the state by 2e-10 with the default random
// walks and by 1e-8 in the run with large random walks (the special run uses
// them for exactly this). Deviations are measured as
//   state:      |x_c - x_r| / max(|x_r|, 1e-3)      (normalised units; the
//               floor, 50 nT or 0.001 in D, keeps near-zero entries honest)
//   sigma:      |s_c - s_r| / s_r
//   covariance: |P_c,ij - P_r,ij| / sqrt(P_r,ii P_r,jj)
//   innovation: |nu_c - nu_r| / max(|nu_r|, sqrt(Pzz_r))
//   NIS:        |nis_c - nis_r| / max(nis_r, 1)
//   b_cal:      |b_cal,c - b_cal,r| / |b_cal,r|     (vector norm)
//   residual:   |res_c - res_r| / href
//
// The reference is also checked against the synthetic truth (it must
// converge, with errors within its own sigmas and NIS near 1), so that the
// agreement means something.
#include "magcal/magcal.h"
#include "magcal_ref.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <csetjmp>
#include <cstdarg>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <iterator>
#include <vector>

// cmocka last: it defines macros (fail, ...) that clash with the C++ library.
extern "C" {
#include <cmocka.h>

#include "synth.h"
}

static_assert(MAGCAL_REAL_IS_DOUBLE == 1, "the reference test needs the float64 flavour");

namespace {

constexpr double kTol = 1e-10;       // relative agreement C vs reference (see above)
constexpr double kStateFloor = 1e-3; // normalised floor of the state deviation
constexpr int kSteps = 10000;        // steps per run
constexpr int kCovEvery = 100;       // full covariance compared every this many steps
constexpr int kMaxReported = 10;     // mismatches printed per run
constexpr double kOutlierOffsetNT = 20000.0;
constexpr int kOutlierSteps[] = {300, 1234, 5000, 7777, 9000};
constexpr int kGapStep = 2000;             // outlier run: a gap before this step
constexpr std::int64_t kGapUs = 1000000000; // 1,000 s, below max_gap_s
constexpr double kSynthNoiseNT[3] = {80.0, 100.0, 120.0};
constexpr double kSpecialBiasRw = 0.5; // nT/sqrt(s), special run only
constexpr double kSpecialDRw = 5e-6;   // 1/sqrt(s)
constexpr double kSpecialKRw = 0.5;    // nT/sqrt(s)

// Sanity of the reference against the truth after kSteps.
constexpr double kTruthSigmas = 5.0;   // every |x - truth| within this many sigmas
constexpr double kMaxBiasErrNT = 15.0; // and within these absolute errors
constexpr double kMaxDErr = 6e-4;
constexpr double kMaxKErrNT = 25.0;
constexpr int kNisFrom = 1000;         // mean NIS taken from this step on
constexpr double kNisMeanMin = 0.9, kNisMeanMax = 1.1;

struct RunSpec {
    magcal_model_t model;
    int lag;
    std::uint64_t seed;
    bool special; // outliers, gap, per-sample sigmas, ref_sigma_rel, kappa = 1, large random walks
    std::uint8_t transform = MAGCAL_UKF_MEASUREMENT; // cfg.ukf_transform
};

struct Worst {
    double state = 0, sigma = 0, cov = 0, innov = 0, nis = 0, bcal = 0, resid = 0;
    int state_step = -1, state_idx = -1; // where the worst state deviation was
    double state_late = 0;               // worst state deviation from kNisFrom on
};

struct RunSummary {
    int compared_steps = 0;
    int mismatches = 0;
    int c_outliers = 0, ref_outliers = 0;
    int ref_not_pd = 0;
    int flagged = 0; // C steps with STEP_SHORTENED or COV_REPAIRED
    int c_init_status = 0;
    Worst worst;
    double max_err_in_sigmas = 0; // reference vs truth
    double max_bias_err_nT = 0, max_d_err = 0, max_k_err_nT = 0;
    double init_bias_err_nT = 0;
    double mean_nis = 0;
    bool counters_ok = false;
    double seconds = 0;
};

magcal_status_t to_magcal(magcal_ref::Status s) {
    switch (s) {
    case magcal_ref::Status::ok:
        return MAGCAL_OK;
    case magcal_ref::Status::no_duty_history:
        return MAGCAL_REJ_NO_DUTY_HISTORY;
    case magcal_ref::Status::outlier:
        return MAGCAL_REJ_OUTLIER;
    case magcal_ref::Status::cov_not_pd:
        break;
    }
    return MAGCAL_REJ_COVARIANCE;
}

magcal_ref::Params params_from(const magcal_config_t &c) {
    magcal_ref::Params p;
    p.n = static_cast<int>(c.model);
    p.lag = c.duty_lag;
    p.norm_nT = c.field_norm_nT;
    for (int i = 0; i < 3; ++i) {
        p.noise_nT[i] = c.sensor_noise_nT[i];
        p.init_bias_nT[i] = c.init_bias_nT[i];
        for (int j = 0; j < 3; ++j) {
            p.init_K_nT[i][j] = c.init_K_nT[i][j];
        }
    }
    for (int i = 0; i < 6; ++i) {
        p.init_D[i] = c.init_D[i];
    }
    p.ref_sigma_nT = c.ref_sigma_nT;
    p.ref_sigma_rel = c.ref_sigma_rel;
    p.bias_rw_nT_sqrt_s = c.bias_rw_nT_sqrt_s;
    p.d_rw_sqrt_s = c.d_rw_sqrt_s;
    p.k_rw_nT_sqrt_s = c.k_rw_nT_sqrt_s;
    p.gate_nis = c.gate_nis;
    p.alpha = c.ukf_alpha;
    p.beta = c.ukf_beta;
    p.kappa = c.ukf_kappa;
    p.measurement_transform = c.ukf_transform == MAGCAL_UKF_MEASUREMENT;
    p.init_bias_sigma_nT = c.init_bias_sigma_nT;
    p.init_d_sigma = c.init_d_sigma;
    p.init_k_sigma_nT = c.init_k_sigma_nT;
    return p;
}

// Records deviations, keeps the worst, reports the first few mismatches.
class Checker {
  public:
    Checker(RunSummary &sum, const char *run) : sum_(sum), run_(run) {}

    void check(double &worst, int step, const char *what, int idx, double c, double r,
               double scale) {
        const double dev = std::fabs(c - r) / scale;
        if (!(dev <= kTol)) { // also catches NaN
            report(step, what, idx, c, r, dev);
        }
        if (dev > worst || std::isnan(dev)) {
            worst = std::isnan(dev) ? HUGE_VAL : dev;
            if (&worst == &sum_.worst.state) {
                sum_.worst.state_step = step;
                sum_.worst.state_idx = idx;
            }
        }
    }

    void report(int step, const char *what, int idx, double c, double r, double dev) {
        ++sum_.mismatches;
        if (sum_.mismatches <= kMaxReported) {
            std::printf("  MISMATCH %s step %d %s[%d]: C %.17g ref %.17g (dev %.3g)\n", run_, step,
                        what, idx, c, r, dev);
        }
    }

  private:
    RunSummary &sum_;
    const char *run_;
};

void make_inputs(const RunSpec &spec, synth_config_t &scfg, magcal_config_t &cfg) {
    const int with_k = (spec.model == MAGCAL_MODEL_9) ? 0 : 1;
    synth_default_config(&scfg, spec.seed, with_k);
    scfg.lag = spec.lag;
    for (int i = 0; i < 3; ++i) {
        scfg.noise_nT[i] = kSynthNoiseNT[i];
    }
    if (spec.model == MAGCAL_MODEL_12) { // make the truth representable
        for (int i = 0; i < 3; ++i) {
            for (int j = 0; j < 3; ++j) {
                if (i != j) {
                    scfg.truth.K_nT[i][j] = 0.0;
                }
            }
        }
    }

    magcal_config_default(&cfg, spec.model);
    cfg.duty_lag = static_cast<std::uint8_t>(spec.lag);
    cfg.ukf_transform = spec.transform;
    for (int i = 0; i < 3; ++i) {
        cfg.sensor_noise_nT[i] = kSynthNoiseNT[i];
    }
    cfg.ref_sigma_nT = 0.0; // the synthetic href is exact
    // The reference is the plain unscented filter: the self-checks and
    // their adaptation (test_adapt) are off.
    cfg.jump_window = 0u;
    cfg.spike_threshold = 0.0;
    cfg.noise_window = 0u;
    cfg.drift_window = 0u;
    if (spec.special) {
        cfg.ref_sigma_nT = 10.0;
        cfg.ref_sigma_rel = 1e-4;
        cfg.ukf_kappa = 1.0;
        // Random walks far above the defaults, so that the prediction step
        // (dt, q) weighs in the comparison: with the defaults a wrong dt of
        // one second changes P by only ~1e-11 relative.
        cfg.bias_rw_nT_sqrt_s = kSpecialBiasRw;
        cfg.d_rw_sqrt_s = kSpecialDRw;
        cfg.k_rw_nT_sqrt_s = kSpecialKRw;
    }
}

bool is_outlier_step(int k) {
    return std::find(std::begin(kOutlierSteps), std::end(kOutlierSteps), k) !=
           std::end(kOutlierSteps);
}

// Runs both filters side by side. Only trivially destructible things escape,
// so the caller may use cmocka's (longjmp-based) assertions afterwards.
RunSummary run(const RunSpec &spec, const char *name) {
    RunSummary sum;
    const auto t0 = std::chrono::steady_clock::now();

    synth_config_t scfg;
    magcal_config_t cfg;
    make_inputs(spec, scfg, cfg);
    synth_t gen;
    synth_init(&gen, &scfg);

    static magcal_filter_t filt; // large; not on the stack
    sum.c_init_status = magcal_init(&filt, &cfg);
    if (sum.c_init_status != MAGCAL_OK) {
        return sum;
    }
    magcal_ref::Filter ref(params_from(cfg));
    const int n = ref.n();
    const double N = cfg.field_norm_nT;
    Checker chk(sum, name);
    std::uint32_t ref_used = 0, ref_no_hist = 0, ref_outl = 0;
    double nis_sum = 0;
    int nis_count = 0;
    std::int64_t t_offset = 0;
    std::vector<magcal_real_t> cov(static_cast<std::size_t>(n * n));

    {
        const magcal_ref::Estimate e = ref.estimate();
        sum.init_bias_err_nT = std::fabs(e.bias_nT[0] - scfg.truth.bias_nT[0]);
        for (int i = 1; i < 3; ++i) {
            sum.init_bias_err_nT =
                std::max(sum.init_bias_err_nT, std::fabs(e.bias_nT[i] - scfg.truth.bias_nT[i]));
        }
    }

    for (int k = 0; k < kSteps; ++k) {
        synth_sample_t ss;
        synth_next(&gen, &ss);
        if (spec.special && k == kGapStep) {
            t_offset += kGapUs;
        }
        magcal_sample_t cs;
        magcal_ref::Sample rs;
        cs.t_us = rs.t_us = ss.t_us + t_offset;
        for (int i = 0; i < 3; ++i) {
            cs.b_nT[i] = rs.b_nT[i] = ss.b_nT[i];
            cs.duty[i] = rs.duty[i] = ss.duty[i];
        }
        cs.href_nT = rs.href_nT = ss.href_nT;
        cs.href_sigma_nT = rs.href_sigma_nT = 0.0;
        if (spec.special) {
            if (is_outlier_step(k)) {
                cs.href_nT = rs.href_nT = ss.href_nT + kOutlierOffsetNT;
            }
            if (k % 3 == 1) {
                cs.href_sigma_nT = rs.href_sigma_nT = 25.0;
            }
        }

        magcal_result_t cr;
        const magcal_status_t cst = magcal_step(&filt, &cs, &cr);
        const magcal_ref::StepResult rr = ref.step(rs);
        const magcal_status_t rst = to_magcal(rr.status);
        ++sum.compared_steps;

        // Status, and the flags that mean the library left the algorithm.
        if (cst != rst || cr.status != cst) {
            chk.report(k, "status", 0, cst, rst, HUGE_VAL);
        }
        if (cr.flags & (MAGCAL_FLAG_STEP_SHORTENED | MAGCAL_FLAG_COV_REPAIRED)) {
            ++sum.flagged;
            chk.report(k, "flags", 0, cr.flags, 0, HUGE_VAL);
        }
        sum.c_outliers += (cst == MAGCAL_REJ_OUTLIER);
        ref_outl += (rr.status == magcal_ref::Status::outlier);
        ref_used += (rr.status == magcal_ref::Status::ok);
        ref_no_hist += (rr.status == magcal_ref::Status::no_duty_history);
        sum.ref_not_pd += (rr.status == magcal_ref::Status::cov_not_pd);
        if (spec.special && is_outlier_step(k) && rr.status != magcal_ref::Status::outlier) {
            chk.report(k, "injected-outlier-not-gated", 0, cst, rst, HUGE_VAL);
        }

        // Innovation and NIS (computed for used samples and outliers only).
        if (rr.status == magcal_ref::Status::ok || rr.status == magcal_ref::Status::outlier) {
            const double sig = std::sqrt(rr.pzz) * N;
            chk.check(sum.worst.innov, k, "innovation_nT", 0, cr.innovation_nT, rr.innovation_nT,
                      std::max(std::fabs(rr.innovation_nT), sig));
            chk.check(sum.worst.nis, k, "nis", 0, cr.nis, rr.nis, std::max(rr.nis, 1.0));
            if (k >= kNisFrom && rr.status == magcal_ref::Status::ok) {
                nis_sum += rr.nis;
                ++nis_count;
            }
        } else if (cr.innovation_nT != 0.0 || cr.nis != 0.0) {
            chk.report(k, "innovation-not-zero", 0, cr.innovation_nT, 0.0, HUGE_VAL);
        }

        // Estimate and sigmas, in normalised units.
        magcal_estimate_t est;
        if (magcal_get_estimate(&filt, &est) != MAGCAL_OK) {
            chk.report(k, "magcal_get_estimate", 0, 1, 0, HUGE_VAL);
            break;
        }
        double cx[18], csig[18];
        for (int i = 0; i < 3; ++i) {
            cx[i] = est.bias_nT[i] / N;
            csig[i] = est.bias_sigma_nT[i] / N;
        }
        for (int i = 0; i < 6; ++i) {
            cx[3 + i] = est.D[i];
            csig[3 + i] = est.D_sigma[i];
        }
        for (int i = 9; i < n; ++i) {
            const int m = i - 9;
            const int row = (n == 12) ? m : m / 3;
            const int col = (n == 12) ? m : m % 3;
            cx[i] = est.K_nT[row][col] / N;
            csig[i] = est.K_sigma_nT[row][col] / N;
        }
        for (int i = 0; i < n; ++i) {
            const double xr = ref.x()(i);
            const double sr = std::sqrt(ref.P()(i, i));
            chk.check(sum.worst.state, k, "x", i, cx[i], xr, std::max(std::fabs(xr), kStateFloor));
            if (k >= kNisFrom) {
                sum.worst.state_late = std::max(sum.worst.state_late,
                                                std::fabs(cx[i] - xr) / std::max(std::fabs(xr), kStateFloor));
            }
            chk.check(sum.worst.sigma, k, "sigma", i, csig[i], sr, sr);
        }

        // Calibrated field and residual with the updated estimate.
        if (cr.flags & MAGCAL_FLAG_CAL_VALID) {
            const Eigen::Vector3d bcal = ref.apply(cs.b_nT, rr.u_eff);
            const Eigen::Vector3d bc(cr.b_cal_nT[0], cr.b_cal_nT[1], cr.b_cal_nT[2]);
            chk.check(sum.worst.bcal, k, "b_cal_nT", 0, (bc - bcal).norm(), 0.0, bcal.norm());
            chk.check(sum.worst.resid, k, "residual_nT", 0, cr.residual_nT,
                      bcal.norm() - cs.href_nT, cs.href_nT);
        }

        // Full covariance now and then.
        if (k % kCovEvery == 0 || k == kSteps - 1) {
            if (magcal_get_covariance(&filt, cov.data(), static_cast<std::uint32_t>(n * n)) !=
                MAGCAL_OK) {
                chk.report(k, "magcal_get_covariance", 0, 1, 0, HUGE_VAL);
                break;
            }
            const Eigen::VectorXd &unit = ref.unit();
            for (int i = 0; i < n; ++i) {
                for (int j = 0; j < n; ++j) {
                    const double pc = cov[static_cast<std::size_t>(i * n + j)] / (unit(i) * unit(j));
                    const double pr = ref.P()(i, j);
                    chk.check(sum.worst.cov, k, "P", i * n + j, pc, pr,
                              std::sqrt(ref.P()(i, i) * ref.P()(j, j)));
                }
            }
        }
    }

    // Counters.
    magcal_counters_t cnt;
    if (magcal_get_counters(&filt, &cnt) == MAGCAL_OK) {
        const int i_hist = magcal_reject_index(MAGCAL_REJ_NO_DUTY_HISTORY);
        const int i_outl = magcal_reject_index(MAGCAL_REJ_OUTLIER);
        sum.counters_ok = cnt.samples == static_cast<std::uint32_t>(kSteps) &&
                          cnt.used == ref_used && i_hist >= 0 && i_outl >= 0 &&
                          cnt.rejected[i_hist] == ref_no_hist && cnt.rejected[i_outl] == ref_outl;
        if (!sum.counters_ok) {
            std::printf("  counters %s: C samples %u used %u no_hist %u outl %u; ref used %u "
                        "no_hist %u outl %u\n",
                        name, cnt.samples, cnt.used, i_hist >= 0 ? cnt.rejected[i_hist] : 0u,
                        i_outl >= 0 ? cnt.rejected[i_outl] : 0u, ref_used, ref_no_hist, ref_outl);
        }
    }
    sum.ref_outliers = static_cast<int>(ref_outl);

    // The reference against the synthetic truth.
    const magcal_ref::Estimate e = ref.estimate();
    auto truth_err = [&sum](double est, double truth, double sigma, double &max_abs) {
        const double err = std::fabs(est - truth);
        max_abs = std::max(max_abs, err);
        sum.max_err_in_sigmas = std::max(sum.max_err_in_sigmas, err / sigma);
    };
    for (int i = 0; i < 3; ++i) {
        truth_err(e.bias_nT[i], scfg.truth.bias_nT[i], e.bias_sigma_nT[i], sum.max_bias_err_nT);
    }
    for (int i = 0; i < 6; ++i) {
        truth_err(e.D[i], scfg.truth.D[i], e.D_sigma[i], sum.max_d_err);
    }
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
            const bool in_model = (n == 18) || (n == 12 && i == j);
            if (in_model) {
                truth_err(e.K_nT[i][j], scfg.truth.K_nT[i][j], e.K_sigma_nT[i][j],
                          sum.max_k_err_nT);
            }
        }
    }
    sum.mean_nis = nis_count > 0 ? nis_sum / nis_count : HUGE_VAL;
    sum.seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return sum;
}

void print_summary(const char *name, const RunSummary &s) {
    std::printf("  %s: %d steps, worst rel dev: x %.2e sigma %.2e P %.2e innov %.2e nis %.2e "
                "b_cal %.2e resid %.2e; mismatches %d; outliers C %d ref %d\n"
                "  %s: worst state deviation at step %d, state %d; from step %d on %.2e\n",
                name, s.compared_steps, s.worst.state, s.worst.sigma, s.worst.cov, s.worst.innov,
                s.worst.nis, s.worst.bcal, s.worst.resid, s.mismatches, s.c_outliers,
                s.ref_outliers, name, s.worst.state_step, s.worst.state_idx, kNisFrom, s.worst.state_late);
    std::printf("  %s: ref vs truth: max |err| bias %.2f nT (initially %.0f), D %.2e, K %.2f nT, "
                "max err/sigma %.2f, mean NIS %.3f; %.2f s\n",
                name, s.max_bias_err_nT, s.init_bias_err_nT, s.max_d_err, s.max_k_err_nT,
                s.max_err_in_sigmas, s.mean_nis, s.seconds);
}

void run_and_assert(const RunSpec &spec) {
    char name[64];
    std::snprintf(name, sizeof name, "model %d lag %d%s%s", static_cast<int>(spec.model), spec.lag,
                  spec.special ? " (outliers)" : "", spec.transform == MAGCAL_UKF_STATE ? " (state UT)" : "");
    const RunSummary s = run(spec, name);
    print_summary(name, s);

    assert_int_equal(s.c_init_status, MAGCAL_OK);
    assert_int_equal(s.compared_steps, kSteps);
    // Agreement.
    assert_int_equal(s.flagged, 0);
    assert_int_equal(s.ref_not_pd, 0);
    assert_int_equal(s.mismatches, 0);
    assert_true(s.counters_ok);
    if (spec.special) {
        const int injected = static_cast<int>(std::size(kOutlierSteps));
        assert_true(s.ref_outliers >= injected);
        assert_true(s.c_outliers >= injected);
    }
    // The reference converges to the truth.
    assert_true(s.max_err_in_sigmas <= kTruthSigmas);
    assert_true(s.max_bias_err_nT <= kMaxBiasErrNT);
    assert_true(s.max_d_err <= kMaxDErr);
    assert_true(s.max_k_err_nT <= kMaxKErrNT);
    assert_true(s.init_bias_err_nT > 20.0 * kMaxBiasErrNT); // it had something to converge from
    if (!spec.special) {
        assert_true(s.mean_nis >= kNisMeanMin && s.mean_nis <= kNisMeanMax);
    }
}

// Each run with the measurement transform (the default) and the state transform.
const RunSpec kRuns[] = {
    {MAGCAL_MODEL_9, 0, 11, false},  {MAGCAL_MODEL_9, 1, 12, false},
    {MAGCAL_MODEL_12, 0, 13, false}, {MAGCAL_MODEL_12, 1, 14, false},
    {MAGCAL_MODEL_18, 0, 15, false}, {MAGCAL_MODEL_18, 1, 16, false},
    {MAGCAL_MODEL_18, 1, 17, true},
    {MAGCAL_MODEL_9, 0, 11, false, MAGCAL_UKF_STATE},  {MAGCAL_MODEL_9, 1, 12, false, MAGCAL_UKF_STATE},
    {MAGCAL_MODEL_12, 0, 13, false, MAGCAL_UKF_STATE}, {MAGCAL_MODEL_12, 1, 14, false, MAGCAL_UKF_STATE},
    {MAGCAL_MODEL_18, 0, 15, false, MAGCAL_UKF_STATE}, {MAGCAL_MODEL_18, 1, 16, false, MAGCAL_UKF_STATE},
    {MAGCAL_MODEL_18, 1, 17, true, MAGCAL_UKF_STATE},
};

void test_run(void **state) { run_and_assert(*static_cast<const RunSpec *>(*state)); }

} // namespace

int main(void) {
    // One cmocka test per run, named after it.
    static char names[std::size(kRuns)][48];
    struct CMUnitTest tests[std::size(kRuns)];
    for (std::size_t i = 0; i < std::size(kRuns); ++i) {
        const RunSpec &r = kRuns[i];
        std::snprintf(names[i], sizeof names[i], "reference_model%d_lag%d%s%s",
                      static_cast<int>(r.model), r.lag, r.special ? "_outliers" : "",
                      r.transform == MAGCAL_UKF_STATE ? "_state_ut" : "");
        tests[i] = CMUnitTest{names[i], test_run, nullptr, nullptr,
                              const_cast<RunSpec *>(&r)};
    }
    return _cmocka_run_group_tests("test_reference", tests, std::size(kRuns), nullptr, nullptr);
}
