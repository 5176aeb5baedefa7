// Statistics helpers for tests: chi-square p-values (regularised incomplete gamma), Mitsuba-style
// pooling of low-expectation bins, and a mean with its standard error.
#pragma once
#include <cmath>
#include <string>
#include <vector>

namespace envgrid::test {

// Upper regularised incomplete gamma Q(a, x) = 1 - P(a, x).
inline double gamma_q(double a, double x) {
  if (x <= 0) return 1.0;
  const double gln = std::lgamma(a);
  if (x < a + 1) {  // series for P
    double sum = 1.0 / a, term = sum, ap = a;
    for (int n = 0; n < 100000; ++n) {
      ap += 1;
      term *= x / ap;
      sum += term;
      if (std::abs(term) < std::abs(sum) * 1e-15) break;
    }
    return 1.0 - sum * std::exp(-x + a * std::log(x) - gln);
  }
  // Continued fraction for Q (modified Lentz).
  double b = x + 1 - a, c = 1e300, d = 1 / b, h = d;
  for (int i = 1; i < 100000; ++i) {
    double an = -i * (i - a);
    b += 2;
    d = an * d + b;
    if (std::abs(d) < 1e-300) d = 1e-300;
    c = b + an / c;
    if (std::abs(c) < 1e-300) c = 1e-300;
    d = 1 / d;
    double del = d * c;
    h *= del;
    if (std::abs(del - 1) < 1e-15) break;
  }
  return std::exp(-x + a * std::log(x) - gln) * h;
}

struct ChiSquareResult {
  double statistic = 0, p_value = 1;
  int dof = 0;
  double outside_mass = 0;  // observed samples in bins with zero expectation
  std::string summary() const {
    return "chi2=" + std::to_string(statistic) + " dof=" + std::to_string(dof) + " p=" + std::to_string(p_value) +
           " samples_in_zero_bins=" + std::to_string(outside_mass);
  }
};

// Bins whose expected count is below min_expected are pooled into one bin (as Mitsuba's test does).
// Any observation in a bin of (numerically) zero expectation is reported in outside_mass.
inline ChiSquareResult chi_square(const std::vector<double>& observed, const std::vector<double>& expected,
                                  double min_expected = 5.0) {
  ChiSquareResult r;
  double pooled_obs = 0, pooled_exp = 0;
  int cells = 0;
  for (size_t i = 0; i < observed.size(); ++i) {
    if (expected[i] <= 1e-12) {
      r.outside_mass += observed[i];
      continue;
    }
    if (expected[i] < min_expected) {
      pooled_obs += observed[i];
      pooled_exp += expected[i];
      continue;
    }
    r.statistic += (observed[i] - expected[i]) * (observed[i] - expected[i]) / expected[i];
    ++cells;
  }
  if (pooled_exp > 0) {
    r.statistic += (pooled_obs - pooled_exp) * (pooled_obs - pooled_exp) / pooled_exp;
    ++cells;
  }
  r.dof = std::max(1, cells - 1);
  r.p_value = gamma_q(0.5 * r.dof, 0.5 * r.statistic);
  return r;
}

struct MeanEstimate {
  double mean = 0, standard_error = 0;
  size_t n = 0;
};

inline MeanEstimate mean_of(const std::vector<double>& v) {
  MeanEstimate m;
  m.n = v.size();
  if (v.empty()) return m;
  double s = 0, s2 = 0;
  for (double x : v) s += x;
  m.mean = s / double(v.size());
  for (double x : v) s2 += (x - m.mean) * (x - m.mean);
  double var = v.size() > 1 ? s2 / double(v.size() - 1) : 0;
  m.standard_error = std::sqrt(var / double(v.size()));
  return m;
}

}  // namespace envgrid::test
