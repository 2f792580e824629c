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

TEST(TopicMapping, RenamesWholeNamesAndPutsTheRestUnderTheNamespace) {
  const TopicMapping mapping =
      parse_topic_mapping("/breathing/surrogate=/replay/surrogate,/a=/b/c", "/trainee2");
  EXPECT_EQ(mapping.apply("/breathing/surrogate"), "/replay/surrogate");  // not namespaced
  EXPECT_EQ(mapping.apply("/a"), "/b/c");
  EXPECT_EQ(mapping.apply("/model/field"), "/trainee2/model/field");
  EXPECT_EQ(mapping.apply("/breathing/surrogate/x"), "/trainee2/breathing/surrogate/x");
  EXPECT_EQ(parse_topic_mapping("", "").apply("/model/field"), "/model/field");
}

TEST(TopicMapping, ComesFromTheEnvironment) {
  ::setenv("TIDAL_REMAP", "/a=/b", 1);
  ::setenv("TIDAL_NAMESPACE", "/n", 1);
  EXPECT_EQ(mapped_topic("/a"), "/b");
  EXPECT_EQ(mapped_topic("/c"), "/n/c");
  ::unsetenv("TIDAL_REMAP");
  ::unsetenv("TIDAL_NAMESPACE");
  EXPECT_EQ(mapped_topic("/a"), "/a");
}

TEST(TopicMapping, RefusesMalformedRulesNamingTheVariableAndTheRule) {
  for (const char* bad : {"/a", "/a=", "a=/b", "/a=/b,,/c=/d", "/a=/b c", "/a=/b=/c"}) {
    try {
      parse_topic_mapping(bad, "");
      ADD_FAILURE() << "TIDAL_REMAP=" << bad << " was taken";
    } catch (const Error& error) {
      EXPECT_NE(std::string(error.what()).find("TIDAL_REMAP"), std::string::npos) << error.what();
    }
  }
  for (const char* bad : {"trainee2", "/trainee2/", "/a b"})
    EXPECT_THROW(parse_topic_mapping("", bad), Error) << bad;
}

}  // namespace
}  // namespace tidal::bus
