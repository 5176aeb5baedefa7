// The test statistics must themselves be right, or every chi-square test could pass vacuously.
#include <gtest/gtest.h>

#include "tests/unit/stats.h"

using namespace envgrid::test;

TEST(StatsHelpers, GammaQMatchesKnownChiSquareQuantiles) {
  // chi-square survival function: P(X > x) for k dof = Q(k/2, x/2). Reference values from tables.
  EXPECT_NEAR(gamma_q(0.5, 3.841 / 2), 0.05, 1e-3);     // 1 dof, 95th percentile
  EXPECT_NEAR(gamma_q(5.0, 18.307 / 2), 0.05, 1e-3);    // 10 dof
  EXPECT_NEAR(gamma_q(50.0, 124.342 / 2), 0.05, 1e-3);  // 100 dof
  EXPECT_NEAR(gamma_q(1.0, 2.0), std::exp(-2.0), 1e-12);
}

TEST(StatsHelpers, ChiSquareRejectsAWrongDistribution) {
  std::vector<double> obs = {1200, 800, 1000, 1000}, exp = {1000, 1000, 1000, 1000};
  EXPECT_LT(chi_square(obs, exp).p_value, 1e-6);
  std::vector<double> ok = {1010, 990, 1005, 995};
  EXPECT_GT(chi_square(ok, exp).p_value, 0.5);
}
