// `${name}`, `${env:NAME}` and the truth of `if` (launch/substitution.cpp).
#include "launch/substitution.hpp"

#include <gtest/gtest.h>

#include <cstdlib>

namespace tidal::launch {
namespace {

TEST(Substitution, ReplacesArgumentsAndEnvironmentVariables) {
  ::setenv("TIDAL_TEST_SUBST", "/lab", 1);
  const Arguments args{{"size", "64"}, {"out", "o"}};
  EXPECT_EQ(*substitute("${out}/${size}³ in ${env:TIDAL_TEST_SUBST}", args), "o/64³ in /lab");
  EXPECT_EQ(*substitute("$${size} costs $5", args), "${size} costs $5");
  EXPECT_EQ(*substitute("${env:TIDAL_TEST_UNSET_Y:-fallback}", args), "fallback");
  EXPECT_EQ(*substitute("${env:TIDAL_TEST_SUBST:-fallback}", args), "/lab");
  ::unsetenv("TIDAL_TEST_SUBST");
}

TEST(Substitution, SaysWhatIsMissing) {
  const Result<std::string> unknown = substitute("${sise}", {{"size", "1"}});
  ASSERT_FALSE(unknown);
  EXPECT_EQ(unknown.error(), "${sise}: no argument 'sise' (arguments: size): declare it in [args]");
  const Result<std::string> unset = substitute("${env:TIDAL_TEST_UNSET_Y}", {});
  ASSERT_FALSE(unset);
  EXPECT_NE(unset.error().find("TIDAL_TEST_UNSET_Y is not set"), std::string::npos);
  EXPECT_FALSE(substitute("${size", {{"size", "1"}}));
}

TEST(Substitution, TruthIsTrueOrFalse) {
  EXPECT_TRUE(*truth_of("true"));
  EXPECT_TRUE(*truth_of("1"));
  EXPECT_FALSE(*truth_of("false"));
  EXPECT_FALSE(*truth_of(""));
  EXPECT_FALSE(truth_of("maybe"));
  EXPECT_TRUE(*truth_of("modbus == modbus"));
  EXPECT_FALSE(*truth_of("file == modbus"));
  EXPECT_TRUE(*truth_of("file != modbus"));
}

}  // namespace
}  // namespace tidal::launch
