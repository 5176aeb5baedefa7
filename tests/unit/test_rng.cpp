#include <gtest/gtest.h>

#include <set>

#include "common/sampling/rng.h"

using namespace envgrid;

TEST(PixelRng, IsAPureFunctionOfItsKey) {
  PixelRng a(7, 10, 20, 3), b(7, 10, 20, 3), c(7, 11, 20, 3), d(8, 10, 20, 3);
  for (int i = 0; i < 16; ++i) {
    uint64_t va = a.next_u64();
    EXPECT_EQ(va, b.next_u64());
    EXPECT_NE(va, c.next_u64());
    EXPECT_NE(va, d.next_u64());
  }
}

TEST(PixelRng, FloatsAreUniformInUnitInterval) {
  PixelRng r(1, 2, 3, 4);
  const int n = 200000, bins = 20;
  std::vector<int> count(bins);
  for (int i = 0; i < n; ++i) {
    float u = r.next_float();
    ASSERT_GE(u, 0.0f);
    ASSERT_LT(u, 1.0f);
    count[int(u * bins)]++;
  }
  double chi2 = 0, e = double(n) / bins;
  for (int c : count) chi2 += (c - e) * (c - e) / e;
  EXPECT_LT(chi2, 43.8);  // chi-square 19 dof, p = 0.001
}
