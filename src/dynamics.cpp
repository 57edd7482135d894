#include "dynamics.hpp"

#include <cmath>

#include <Eigen/Cholesky>
#include <Eigen/LU>

namespace bracing {

namespace {

//! The plain loops of spd_inverse for a size known at compile time (unrolled; the same
//! operations in the same order as the generic loops, so the same bits).
template <int N>
bool spd_inverse_fixed(const Mat& M, Mat& Minv) {
  double L[N][N];
  for (int j = 0; j < N; ++j)
    for (int i = j; i < N; ++i) L[i][j] = M(i, j);
  for (int j = 0; j < N; ++j) {
    double d = L[j][j];
    for (int k = 0; k < j; ++k) d -= L[j][k] * L[j][k];
    if (!(d > 0.0) || !std::isfinite(d)) return false;
    d = std::sqrt(d);
    L[j][j] = d;
    for (int i = j + 1; i < N; ++i) {
      double s = L[i][j];
      for (int k = 0; k < j; ++k) s -= L[i][k] * L[j][k];
      L[i][j] = s / d;
    }
  }
  for (int j = 0; j < N; ++j) {
    L[j][j] = 1.0 / L[j][j];
    for (int i = j + 1; i < N; ++i) {
      double s = 0.0;
      for (int k = j; k < i; ++k) s -= L[i][k] * L[k][j];
      L[i][j] = s / L[i][i];
    }
  }
  Minv.resize(N, N);
  for (int j = 0; j < N; ++j)
    for (int i = j; i < N; ++i) {
      double s = 0.0;
      for (int k = i; k < N; ++k) s += L[k][i] * L[k][j];
      Minv(i, j) = Minv(j, i) = s;
    }
  return true;
}

}  // namespace

thread_local Mat X_;

bool spd_inverse(const Mat& M, Mat& Minv, Mat& L) {
  const int n = static_cast<int>(M.rows());
  switch (n) {
    case 1: return spd_inverse_fixed<1>(M, Minv);
    case 2: return spd_inverse_fixed<2>(M, Minv);
    case 3: return spd_inverse_fixed<3>(M, Minv);
    case 4: return spd_inverse_fixed<4>(M, Minv);
    case 5: return spd_inverse_fixed<5>(M, Minv);
    case 6: return spd_inverse_fixed<6>(M, Minv);
    case 7: return spd_inverse_fixed<7>(M, Minv);
    case 8: return spd_inverse_fixed<8>(M, Minv);
    default: break;
  }
  // larger trees: the same three steps column by column, every inner loop over a contiguous
  // column (column-major), so that they vectorise: L = chol(M), X = L^-1, M^-1 = X^T X
  L = M;
  double* a = L.data();
  for (int j = 0; j < n; ++j) {
    double* cj = a + static_cast<std::ptrdiff_t>(j) * n;
    for (int k = 0; k < j; ++k) {
      const double* ck = a + static_cast<std::ptrdiff_t>(k) * n;
      const double l = ck[j];
      for (int i = j; i < n; ++i) cj[i] -= l * ck[i];
    }
    const double d = cj[j];
    if (!(d > 0.0) || !std::isfinite(d)) return false;
    const double r = 1.0 / std::sqrt(d);
    for (int i = j; i < n; ++i) cj[i] *= r;
  }
  Minv.resize(n, n);
  X_.setZero(n, n);
  double* x = X_.data();
  for (int c = 0; c < n; ++c) {  // column c of L^-1: L x = e_c
    double* xc = x + static_cast<std::ptrdiff_t>(c) * n;
    xc[c] = 1.0;
    for (int k = c; k < n; ++k) {
      const double* lk = a + static_cast<std::ptrdiff_t>(k) * n;
      const double xk = (xc[k] /= lk[k]);
      for (int i = k + 1; i < n; ++i) xc[i] -= xk * lk[i];
    }
  }
  for (int j = 0; j < n; ++j) {
    const double* xj = x + static_cast<std::ptrdiff_t>(j) * n;
    for (int i = j; i < n; ++i) {
      const double* xi = x + static_cast<std::ptrdiff_t>(i) * n;
      double s = 0.0;
      for (int k = i; k < n; ++k) s += xi[k] * xj[k];
      Minv(i, j) = Minv(j, i) = s;
    }
  }
  return true;
}

bool PayloadArm::build(const BodyTerms& body, const Vec3& g_w, double mass, const Vec& D,
                        const Vec& dtheta, bool same_configuration) {
  const Mat3X& Jp = body.payload.J;
  nle = body.nle0;
  if (mass != 0.0) nle.noalias() += mass * (Jp.transpose() * (body.payload.a0 - g_w));
  bias = nle + D.cwiseProduct(dtheta);
  if (same_configuration && valid && mass == m) return true;
  m = mass;
  ++stamp;
  M = body.M0;
  if (mass != 0.0) M.noalias() += mass * (Jp.transpose() * Jp);
  valid = spd_inverse(M, Minv, L_);
  return valid;
}

Vec gravity_torque(const BodyTerms& body, const Vec3& g_w, double mass) {
  Vec g = body.g0;
  if (mass != 0.0) g.noalias() -= mass * (body.payload.J.transpose() * g_w);
  return g;
}

void plant_acceleration(const PayloadArm& plant, const ForceRelation* rel, const Vec& tau_m,
                        const Vec& fn, Vec& ddtheta, Vec& g) {
  g = tau_m - plant.bias;
  if (rel != nullptr && rel->size() > 0) g.noalias() += rel->WT * fn;
  ddtheta.noalias() = plant.Minv * g;
}

Vec plastic_impact(const Mat& M, const Mat& Cq, const Vec& dtheta) {
  const Eigen::LLT<Mat> llt(M);  // once per impact
  const Mat BT = llt.solve(Cq.transpose());                 // M^-1 Cq^T
  const Mat Mc = Cq * BT;
  const Vec approach = (Cq * dtheta).cwiseMin(0.0);
  const Vec lam = Mc.partialPivLu().solve(approach);
  return dtheta - BT * lam;
}

}  // namespace bracing
