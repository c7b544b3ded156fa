// Reading JSON documents from files or embedded text, each error naming where the text came from:
// the one body behind character specs, feature stats, eval tables and the vq / flow configs. The
// error type is the caller's (SpecError for specs, std::invalid_argument where a fuzz target
// expects it, std::runtime_error by default). Not here: what a document must hold (its reader's).
#pragma once
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <string>
#include <string_view>

#include <nlohmann/json.hpp>

#include "kinematics/formats/embedded_assets.h"

namespace mf::kin {

// The file's whole content; throws Error("<path>: cannot open <what>") when it cannot be read.
template <class Error = std::runtime_error>
std::string read_text_file(const std::string& path, const std::string& what) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error(path + ": cannot open " + what);
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// text parsed as JSON; throws Error("<origin>: invalid JSON: <parser's message>") on a parse error,
// and on out_of_range for a number such as 1e999.
template <class Error = std::runtime_error>
nlohmann::json parse_json_text(std::string_view text, const std::string& origin) {
  try {
    return nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {
    throw Error(origin + ": invalid JSON: " + e.what());
  }
}

// read_text_file then parse_json_text, the path naming both errors.
template <class Error = std::runtime_error>
nlohmann::json read_json_file(const std::string& path, const std::string& what) {
  return parse_json_text<Error>(read_text_file<Error>(path, what), path);
}

// A config named by a built-in name or a path, as the vq and flow configs are (`kind` "vq" or
// "flow"). A name_or_path ending in ".json" is that file (origin: the path; std::runtime_error when
// it cannot be read); any other is the embedded asset configs/<kind>-<name>.json (origin:
// "<kind> config '<name>'"; std::invalid_argument listing `expected` when there is none). Invalid
// JSON throws std::invalid_argument naming the origin.
// The embedded configs/<kind>-<name>.json, or "" when there is none.
inline std::string builtin_config_text(const std::string& kind, const std::string& name) {
  return std::string(embedded_asset("configs/" + kind + "-" + name + ".json"));
}

struct NamedConfigJson {
  nlohmann::json json;
  std::string origin;
};
inline NamedConfigJson read_named_config_json(const std::string& kind, const std::string& name_or_path,
                                              const std::string& expected) {
  const bool is_path = name_or_path.size() > 5 && name_or_path.substr(name_or_path.size() - 5) == ".json";
  std::string text, origin;
  if (is_path) {
    text = read_text_file(name_or_path, "the " + kind + " config");
    origin = name_or_path;
  } else {
    text = builtin_config_text(kind, name_or_path);
    origin = kind + " config '" + name_or_path + "'";
    if (text.empty())
      throw std::invalid_argument(origin + ": no built-in config of that name (expected " + expected + ")");
  }
  return {parse_json_text<std::invalid_argument>(text, origin), origin};
}

}  // namespace mf::kin
