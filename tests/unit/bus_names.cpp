#include "bus/names.hpp"

#include <gtest/gtest.h>

#include <cstdlib>

namespace tidal::bus {
namespace {

TEST(TopicNames, AcceptsSlashSeparatedWords) {
  EXPECT_EQ(topic_error("/breathing/surrogate"), "");
  EXPECT_EQ(topic_error("/a"), "");
  EXPECT_EQ(topic_error("/model/field_2"), "");
}

TEST(TopicNames, RejectsWhatCannotBeAFileName) {
  EXPECT_NE(topic_error(""), "");
  EXPECT_NE(topic_error("model/field"), "");
  EXPECT_NE(topic_error("/model//field"), "");
  EXPECT_NE(topic_error("/model/"), "");
  EXPECT_NE(topic_error("/model.field"), "");
  EXPECT_NE(topic_error("/model/fi eld"), "");
  EXPECT_NE(topic_error("/" + std::string(120, 'a')), "");
}

TEST(TopicNames, MapToOneFilePerDomainAndBack) {
  EXPECT_EQ(segment_path("/breathing/surrogate", "7"), "/dev/shm/tidal.7.breathing.surrogate");
  EXPECT_EQ(topic_of_file("tidal.7.breathing.surrogate", "7"), "/breathing/surrogate");
  EXPECT_EQ(topic_of_file("tidal.8.breathing.surrogate", "7"), std::nullopt);
  EXPECT_EQ(topic_of_file("tidal.7.", "7"), std::nullopt);
  EXPECT_EQ(topic_of_file("other", "7"), std::nullopt);
}

TEST(Domain, ComesFromTheEnvironment) {
  ::unsetenv("TIDAL_DOMAIN");
  EXPECT_EQ(domain(), "0");
  ::setenv("TIDAL_DOMAIN", "lab-3", 1);
  EXPECT_EQ(domain(), "lab-3");
  ::setenv("TIDAL_DOMAIN", "../etc", 1);
  EXPECT_EQ(domain(), "invalid");
  ::unsetenv("TIDAL_DOMAIN");
}

}  // namespace
}  // namespace tidal::bus
