#include "bus/names.hpp"

#include "bus/error.hpp"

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
  ::setenv("TIDAL_DOMAIN", "", 1);
  EXPECT_EQ(domain(), "0");
  ::unsetenv("TIDAL_DOMAIN");
}

// Each mistyped domain is refused: none maps to a domain that other mistakes share.
TEST(Domain, RefusesWhatIsNotADomainNameNamingTheVariable) {
  for (const char* bad : {"../etc", "a/b", "x y", "lab.3", "ä"}) {
    ::setenv("TIDAL_DOMAIN", bad, 1);
    try {
      domain();
      ADD_FAILURE() << "TIDAL_DOMAIN=" << bad << " was taken";
    } catch (const Error& error) {
      EXPECT_NE(std::string(error.what()).find("TIDAL_DOMAIN"), std::string::npos) << error.what();
      EXPECT_NE(std::string(error.what()).find("letters, digits, '_' and '-'"), std::string::npos)
          << error.what();
    }
    EXPECT_THROW(segment_path("/model/field"), Error) << bad;
  }
  ::setenv("TIDAL_DOMAIN", std::string(65, 'a').c_str(), 1);
  EXPECT_THROW(domain(), Error);
  ::unsetenv("TIDAL_DOMAIN");
  EXPECT_EQ(domain_error("lab_3-b"), "");
  EXPECT_NE(domain_error(""), "");
}

}  // namespace
}  // namespace tidal::bus
