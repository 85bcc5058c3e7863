/* SPDX-License-Identifier: Apache-2.0 */
// Reference UKF: see magcal_ref.hpp. Every block follows one numbered step
// of the algorithm statement; the equation is given above it.
#include "magcal_ref.hpp"

#include <cmath>

namespace magcal_ref {

namespace {
constexpr Eigen::Index kBias = 0; // first bias state
constexpr Eigen::Index kD = 3;    // first D state
constexpr Eigen::Index kK = 9;    // first K state
constexpr double kUsToS = 1e-6;
} // namespace

Filter::Filter(const Params &p) : p_(p) {
    const Eigen::Index n = p.n;
    const double N = p.norm_nT;
    x_ = Eigen::VectorXd::Zero(n);
    P0diag_ = Eigen::VectorXd::Zero(n);
    q_ = Eigen::VectorXd::Zero(n);
    unit_ = Eigen::VectorXd::Ones(n);

    // q = (bias_rw/N)^2, d_rw^2, (k_rw/N)^2 per second;
    // x0 = initial estimate / unit; P0 = diag((initial sigma / unit)^2).
    for (Eigen::Index i = 0; i < 3; ++i) {
        x_(kBias + i) = p.init_bias_nT[i] / N;
        P0diag_(kBias + i) = (p.init_bias_sigma_nT / N) * (p.init_bias_sigma_nT / N);
        q_(kBias + i) = (p.bias_rw_nT_sqrt_s / N) * (p.bias_rw_nT_sqrt_s / N);
        unit_(kBias + i) = N;
    }
    for (Eigen::Index i = 0; i < 6; ++i) {
        x_(kD + i) = p.init_D[i];
        P0diag_(kD + i) = p.init_d_sigma * p.init_d_sigma;
        q_(kD + i) = p.d_rw_sqrt_s * p.d_rw_sqrt_s;
    }
    for (Eigen::Index i = kK; i < n; ++i) {
        const Eigen::Index m = i - kK;
        const double k0 = (n == 12) ? p.init_K_nT[m][m] : p.init_K_nT[m / 3][m % 3];
        x_(i) = k0 / N;
        P0diag_(i) = (p.init_k_sigma_nT / N) * (p.init_k_sigma_nT / N);
        q_(i) = (p.k_rw_nT_sqrt_s / N) * (p.k_rw_nT_sqrt_s / N);
        unit_(i) = N;
    }
    P_ = P0diag_.asDiagonal();

    // In the transform's dimensions n (3 or the state count):
    // lambda = alpha^2 (n + kappa) - n, gamma = sqrt(n + lambda),
    // Wm0 = lambda / (n + lambda), Wc0 = Wm0 + 1 - alpha^2 + beta,
    // Wi = 1 / (2 (n + lambda)).
    const double nd = p.measurement_transform ? 3.0 : static_cast<double>(n);
    const double lambda = p.alpha * p.alpha * (nd + p.kappa) - nd;
    gamma_ = std::sqrt(nd + lambda);
    wm0_ = lambda / (nd + lambda);
    wc0_ = wm0_ + 1.0 - p.alpha * p.alpha + p.beta;
    wi_ = 1.0 / (2.0 * (nd + lambda));
}

Eigen::Vector3d Filter::corrected(const Eigen::VectorXd &x, const Eigen::Vector3d &B,
                                  const Eigen::Vector3d &u) const {
    // y = (I + D) B - b - K u
    Eigen::Matrix3d D;
    D << x(kD + 0), x(kD + 3), x(kD + 4), //
        x(kD + 3), x(kD + 1), x(kD + 5),  //
        x(kD + 4), x(kD + 5), x(kD + 2);
    Eigen::Vector3d y = (Eigen::Matrix3d::Identity() + D) * B - x.segment<3>(kBias);
    if (x.size() == 12) {
        y -= x.segment<3>(kK).cwiseProduct(u);
    } else if (x.size() == 18) {
        Eigen::Matrix3d K;
        K << x(kK + 0), x(kK + 1), x(kK + 2), //
            x(kK + 3), x(kK + 4), x(kK + 5),  //
            x(kK + 6), x(kK + 7), x(kK + 8);
        y -= K * u;
    }
    return y;
}

StepResult Filter::step(const Sample &s) {
    StepResult r;
    const Eigen::Vector3d duty(s.duty[0], s.duty[1], s.duty[2]);

    // Lag 1 without a previous duty: record duty and time, nothing else.
    // The 9-state model uses no duty, so it needs no duty history either
    // (the library's reading of "duties are unused"; see the test report).
    if (p_.lag == 1 && p_.n > 9 && !have_prev_duty_) {
        prev_duty_ = duty;
        have_prev_duty_ = true;
        t_prev_us_ = s.t_us;
        have_time_ = true;
        r.status = Status::no_duty_history;
        return r;
    }

    // 1. Predict: P_ii += q_i dt, dt = (t - t_prev) 1e-6 (0 for the first sample).
    const double dt = have_time_ ? static_cast<double>(s.t_us - t_prev_us_) * kUsToS : 0.0;
    t_prev_us_ = s.t_us;
    have_time_ = true;
    P_.diagonal() += q_ * dt;

    // 3. u_eff: this sample's duty (lag 0) or the previous one (lag 1).
    const Eigen::Vector3d u = (p_.lag == 0) ? duty : prev_duty_;
    prev_duty_ = duty;
    have_prev_duty_ = true;
    for (Eigen::Index i = 0; i < 3; ++i) {
        r.u_eff[i] = u(i);
    }

    const double N = p_.norm_nT;
    const Eigen::Vector3d B(s.b_nT[0] / N, s.b_nT[1] / N, s.b_nT[2] / N);
    const Eigen::Index n = x_.size();
    const Eigen::Vector3d y0 = corrected(x_, B, u);
    const double z0 = y0.norm();

    // 2. S = lower Cholesky factor of the covariance the transform draws
    // from: P (state transform), or P_y = M P M^T (measurement transform,
    // M = dy/dx, column j = y(x + e_j) - y(x): the model is affine in x).
    Eigen::MatrixXd M(3, n);
    for (Eigen::Index j = 0; j < n; ++j) {
        M.col(j) = corrected(Eigen::VectorXd::Unit(n, j), B, u) - corrected(Eigen::VectorXd::Zero(n), B, u);
    }
    const Eigen::MatrixXd PM = P_ * M.transpose();
    const Eigen::MatrixXd Py = M * PM;
    const Eigen::LLT<Eigen::MatrixXd> llt(p_.measurement_transform ? Py : P_);
    if (llt.info() != Eigen::Success) {
        r.status = Status::cov_not_pd;
        return r;
    }
    const Eigen::MatrixXd S = llt.matrixL();
    const Eigen::Index L = S.cols();

    // 4.-5. Sigma points X0 = x, Xj+- = x +- gamma S[:,j], z = h(X) = |y(X)|;
    // in the measurement transform Yj+- = y0 +- gamma S[:,j], z = |Y|.
    Eigen::VectorXd zp(L), zm(L);
    for (Eigen::Index j = 0; j < L; ++j) {
        if (p_.measurement_transform) {
            const Eigen::Vector3d d = gamma_ * S.col(j);
            zp(j) = (y0 + d).norm();
            zm(j) = (y0 - d).norm();
        } else {
            const Eigen::VectorXd d = gamma_ * S.col(j);
            zp(j) = corrected(x_ + d, B, u).norm();
            zm(j) = corrected(x_ - d, B, u).norm();
        }
    }

    // 6. zhat = Wm0 z0 + Wi sum_j (zj+ + zj-).
    const double zhat = wm0_ * z0 + wi_ * (zp.sum() + zm.sum());

    // 7. R = y0^T Sn y0 / |y0|^2 + (s^2 + (ref_rel href)^2) / N^2.
    double yny = 0;
    for (Eigen::Index i = 0; i < 3; ++i) {
        const double sn = p_.noise_nT[i] / N;
        yny += y0(i) * y0(i) * sn * sn;
    }
    const double sigma_ref = (s.href_sigma_nT > 0) ? s.href_sigma_nT : p_.ref_sigma_nT;
    const double rel = p_.ref_sigma_rel * s.href_nT;
    const double R = yny / y0.squaredNorm() + (sigma_ref * sigma_ref + rel * rel) / (N * N);

    // 8. Pzz = Wc0 (z0 - zhat)^2 + Wi sum_j ((zj+ - zhat)^2 + (zj- - zhat)^2) + R.
    const double pzz = wc0_ * (z0 - zhat) * (z0 - zhat) +
                       wi_ * ((zp.array() - zhat).square().sum() +
                              (zm.array() - zhat).square().sum()) +
                       R;

    // 9. Pxz = Wi gamma sum_j S[:,j] (zj+ - zj-) (state transform);
    // Pxz = P M^T P_y^-1 P_yz with P_yz = Wi gamma sum_j S[:,j] (zj+ - zj-)
    // (measurement transform: x and y are jointly Gaussian, y affine in x).
    const Eigen::VectorXd pxz_s = wi_ * gamma_ * (S * (zp - zm));
    const Eigen::VectorXd pxz = p_.measurement_transform ? Eigen::VectorXd(PM * Py.ldlt().solve(pxz_s)) : pxz_s;

    // 10. nu = href/N - z0 (about the magnitude at the estimate, not the
    // sigma-point mean zhat: src/magcal_filter.c, update), NIS = nu^2 / Pzz; gate.
    const double nu = s.href_nT / N - z0;
    r.innovation_nT = nu * N;
    r.nis = nu * nu / pzz;
    r.pzz = pzz;
    if (r.nis > p_.gate_nis) {
        r.status = Status::outlier;
        return r;
    }

    // 11. G = Pxz / Pzz, x += G nu, P -= G G^T Pzz (symmetrised).
    const Eigen::VectorXd G = pxz / pzz;
    x_ += G * nu;
    P_ -= (G * G.transpose()) * pzz;
    const Eigen::MatrixXd Pt = P_.transpose();
    P_ = 0.5 * (P_ + Pt);
    r.status = Status::ok;
    return r;
}

Eigen::Vector3d Filter::apply(const double b_nT[3], const double u[3]) const {
    const double N = p_.norm_nT;
    const Eigen::Vector3d B(b_nT[0] / N, b_nT[1] / N, b_nT[2] / N);
    return corrected(x_, B, Eigen::Vector3d(u[0], u[1], u[2])) * N;
}

Estimate Filter::estimate() const {
    Estimate e{};
    const Eigen::Index n = x_.size();
    for (Eigen::Index i = 0; i < 3; ++i) {
        e.bias_nT[i] = x_(kBias + i) * unit_(kBias + i);
        e.bias_sigma_nT[i] = std::sqrt(P_(kBias + i, kBias + i)) * unit_(kBias + i);
    }
    for (Eigen::Index i = 0; i < 6; ++i) {
        e.D[i] = x_(kD + i);
        e.D_sigma[i] = std::sqrt(P_(kD + i, kD + i));
    }
    for (Eigen::Index i = kK; i < n; ++i) {
        const Eigen::Index m = i - kK;
        const Eigen::Index row = (n == 12) ? m : m / 3;
        const Eigen::Index col = (n == 12) ? m : m % 3;
        e.K_nT[row][col] = x_(i) * unit_(i);
        e.K_sigma_nT[row][col] = std::sqrt(P_(i, i)) * unit_(i);
    }
    return e;
}

} // namespace magcal_ref
