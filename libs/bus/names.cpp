#include "bus/names.hpp"

#include <fmt/format.h>

#include <cstdlib>

#include "bus/error.hpp"

namespace tidal::bus {
namespace {

bool is_word_char(char c) {
  return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_';
}

}  // namespace

std::string domain_error(std::string_view domain) {
  constexpr std::size_t kMaxDomain = 64;
  if (domain.empty()) return "a domain is not empty";
  if (domain.size() > kMaxDomain) return "a domain has at most 64 characters";
  for (char c : domain)
    if (!is_word_char(c) && c != '-') return "a domain has only letters, digits, '_' and '-'";
  return {};
}

std::string domain() {
  const char* value = std::getenv("TIDAL_DOMAIN");
  if (value == nullptr || *value == '\0') return "0";
  if (std::string problem = domain_error(value); !problem.empty())
    throw Error(
        fmt::format("TIDAL_DOMAIN is '{}': {}; set it to e.g. lab-3, or unset it for "
                    "domain 0",
                    value, problem));
  return value;
}

std::string topic_error(std::string_view topic) {
  constexpr std::size_t kMaxTopic = 100;
  if (topic.empty() || topic.front() != '/')
    return "a topic starts with '/', e.g. /breathing/surrogate";
  if (topic.size() > kMaxTopic) return "a topic has at most 100 characters";
  bool word_started = false;
  for (std::size_t i = 1; i < topic.size(); ++i) {
    char c = topic[i];
    if (c == '/') {
      if (!word_started) return "a topic has no empty parts ('//' or a trailing '/')";
      word_started = false;
    } else if (is_word_char(c)) {
      word_started = true;
    } else {
      return "a topic has only letters, digits, '_' and '/'";
    }
  }
  if (!word_started) return "a topic has no empty parts ('//' or a trailing '/')";
  return {};
}

std::string TopicMapping::apply(std::string_view topic) const {
  for (const auto& [from, to] : remaps)
    if (topic == from) return to;
  if (name_space.empty()) return std::string(topic);
  return name_space + std::string(topic);
}

TopicMapping parse_topic_mapping(std::string_view remap, std::string_view name_space) {
  TopicMapping mapping;
  if (!name_space.empty()) {
    if (std::string problem = topic_error(name_space); !problem.empty())
      throw Error(
          fmt::format("TIDAL_NAMESPACE is '{}': {}; give e.g. /trainee2", name_space, problem));
    mapping.name_space = std::string(name_space);
  }
  while (!remap.empty()) {
    const std::size_t comma = remap.find(',');
    const std::string_view rule = remap.substr(0, comma);
    remap = comma == std::string_view::npos ? std::string_view{} : remap.substr(comma + 1);
    const std::size_t equals = rule.find('=');
    const std::string_view from = rule.substr(0, equals);
    const std::string_view to =
        equals == std::string_view::npos ? std::string_view{} : rule.substr(equals + 1);
    std::string problem = equals == std::string_view::npos ? "it has no '='" : topic_error(from);
    if (problem.empty()) problem = topic_error(to);
    if (!problem.empty())
      throw Error(
          fmt::format("TIDAL_REMAP's rule '{}': {}; give /from=/to rules separated by "
                      "commas, e.g. /breathing/surrogate=/replay/surrogate",
                      rule, problem));
    mapping.remaps.emplace_back(from, to);
  }
  return mapping;
}

TopicMapping topic_mapping() {
  const char* remap = std::getenv("TIDAL_REMAP");
  const char* name_space = std::getenv("TIDAL_NAMESPACE");
  return parse_topic_mapping(remap ? remap : "", name_space ? name_space : "");
}

std::string segment_prefix(std::string_view domain) {
  return "tidal." + std::string(domain) + ".";
}

std::string segment_path(std::string_view topic, std::string_view domain) {
  std::string path = std::string(kShmDir) + "/" + segment_prefix(domain);
  for (std::size_t i = 1; i < topic.size(); ++i) path += topic[i] == '/' ? '.' : topic[i];
  return path;
}

std::optional<std::string> topic_of_file(std::string_view file_name, std::string_view domain) {
  std::string prefix = segment_prefix(domain);
  if (!file_name.starts_with(prefix)) return std::nullopt;
  std::string topic = "/";
  for (char c : file_name.substr(prefix.size())) topic += c == '.' ? '/' : c;
  if (!topic_error(topic).empty()) return std::nullopt;
  return topic;
}

}  // namespace tidal::bus
