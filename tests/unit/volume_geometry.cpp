// A Geometry says what makes it unusable, NaN included (a NaN compares false to every bound).
#include "volume/geometry.hpp"

#include <gtest/gtest.h>

#include <limits>

namespace tidal::volume {
namespace {

TEST(Geometry, NamesANonFiniteDirection) {
  Geometry g;
  g.size = {2, 2, 2};
  EXPECT_EQ(g.problem(), "");
  g.direction[1][2] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(g.problem(), "direction is not finite");
  g.direction[1][2] = std::numeric_limits<double>::infinity();
  EXPECT_EQ(g.problem(), "direction is not finite");
}

}  // namespace
}  // namespace tidal::volume
