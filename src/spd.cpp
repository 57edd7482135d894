#include "spd.hpp"

#include <cmath>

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

//! X = A B for A (N, N) column-major, every column of B (N, c) a fixed-size product.
template <int N>
void apply_fixed(const Mat& A, const double* B, Eigen::Index cols, double* X) {
  const Eigen::Map<const Eigen::Matrix<double, N, N>> a(A.data());
  for (Eigen::Index c = 0; c < cols; ++c)
    Eigen::Map<Eigen::Matrix<double, N, 1>>(X + N * c).noalias() =
        a * Eigen::Map<const Eigen::Matrix<double, N, 1>>(B + N * c);
}

//! X = A B for the sizes of an arm (A n x n, n <= kExplicitMax); false for others.
bool apply_small(const Mat& A, const double* B, Eigen::Index cols, double* X) {
  switch (A.rows()) {
    case 1: apply_fixed<1>(A, B, cols, X); return true;
    case 2: apply_fixed<2>(A, B, cols, X); return true;
    case 3: apply_fixed<3>(A, B, cols, X); return true;
    case 4: apply_fixed<4>(A, B, cols, X); return true;
    case 5: apply_fixed<5>(A, B, cols, X); return true;
    case 6: apply_fixed<6>(A, B, cols, X); return true;
    case 7: apply_fixed<7>(A, B, cols, X); return true;
    case 8: apply_fixed<8>(A, B, cols, X); return true;
    default: return false;
  }
}

}  // namespace

bool SpdInverse::factor(const Mat& M) {
  const int n = static_cast<int>(M.rows());
  n_ = n;
  have_inv_ = false;
  bool ok = false;
  switch (n) {
    case 1: ok = spd_inverse_fixed<1>(M, inv_); break;
    case 2: ok = spd_inverse_fixed<2>(M, inv_); break;
    case 3: ok = spd_inverse_fixed<3>(M, inv_); break;
    case 4: ok = spd_inverse_fixed<4>(M, inv_); break;
    case 5: ok = spd_inverse_fixed<5>(M, inv_); break;
    case 6: ok = spd_inverse_fixed<6>(M, inv_); break;
    case 7: ok = spd_inverse_fixed<7>(M, inv_); break;
    case 8: ok = spd_inverse_fixed<8>(M, inv_); break;
    default: break;
  }
  if (n <= kExplicitMax) {
    have_inv_ = ok;
    return ok;
  }
  // L = chol(M) column by column, every inner loop over a contiguous column (column-major)
  L_ = M;
  double* a = L_.data();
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
  return true;
}

void SpdInverse::solve_in_place(double* x) const {
  const int n = n_;
  const double* a = L_.data();
  for (int k = 0; k < n; ++k) {  // L y = x, by columns of L
    const double* lk = a + static_cast<std::ptrdiff_t>(k) * n;
    const double xk = (x[k] /= lk[k]);
    for (int i = k + 1; i < n; ++i) x[i] -= xk * lk[i];
  }
  for (int k = n - 1; k >= 0; --k) {  // L^T z = y, a dot with column k of L
    const double* lk = a + static_cast<std::ptrdiff_t>(k) * n;
    double s = x[k];
    for (int i = k + 1; i < n; ++i) s -= lk[i] * x[i];
    x[k] = s / lk[k];
  }
}

const Mat& SpdInverse::matrix() const {
  if (have_inv_) return inv_;
  const int n = n_;
  Mat X = Mat::Zero(n, n);  // X = L^-1 (lower) column by column, then M^-1 = X^T X
  const double* a = L_.data();
  double* x = X.data();
  for (int c = 0; c < n; ++c) {
    double* xc = x + static_cast<std::ptrdiff_t>(c) * n;
    xc[c] = 1.0;
    for (int k = c; k < n; ++k) {
      const double* lk = a + static_cast<std::ptrdiff_t>(k) * n;
      const double xk = (xc[k] /= lk[k]);
      for (int i = k + 1; i < n; ++i) xc[i] -= xk * lk[i];
    }
  }
  inv_.resize(n, n);
  for (int j = 0; j < n; ++j) {
    const double* xj = x + static_cast<std::ptrdiff_t>(j) * n;
    for (int i = j; i < n; ++i) {
      const double* xi = x + static_cast<std::ptrdiff_t>(i) * n;
      double s = 0.0;
      for (int k = i; k < n; ++k) s += xi[k] * xj[k];
      inv_(i, j) = inv_(j, i) = s;
    }
  }
  have_inv_ = true;
  return inv_;
}

void SpdInverse::apply(const Vec& b, Vec& x) const {
  if (have_inv_) {
    x.resize(n_);
    if (!apply_small(inv_, b.data(), 1, x.data())) x.noalias() = inv_ * b;
    return;
  }
  x = b;
  solve_in_place(x.data());
}

void SpdInverse::apply(const Mat& B, Mat& X) const {
  if (n_ <= kExplicitMax && have_inv_) {
    X.resize(n_, B.cols());
    apply_small(inv_, B.data(), B.cols(), X.data());
    return;
  }
  if (have_inv_ || B.cols() > 4) {
    X.noalias() = matrix() * B;
    return;
  }
  X = B;
  for (Eigen::Index c = 0; c < X.cols(); ++c) solve_in_place(X.col(c).data());
}

}  // namespace bracing
