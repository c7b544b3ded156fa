// Assets compiled into the library (kinematics/CMakeLists.txt turns every assets/models/*.xml,
// assets/characters/*.json and assets/skeletons/*.bvh into a string at configure time), so an
// installed `moreflow` finds the repo's own models and character specs without the source tree.
// Names are paths below assets/: "models/small_humanoid.xml", "characters/t1.json".
#pragma once
#include <string_view>
#include <vector>

namespace mf::kin {

// The asset's text, or an empty view when there is no such asset. A leading "assets/" is
// accepted and ignored.
std::string_view embedded_asset(std::string_view name);

// Every embedded asset's name, sorted.
std::vector<std::string_view> embedded_asset_names();

namespace detail {
struct EmbeddedAsset {
  const char* name;  // path below assets/
  const char* text;  // NUL-terminated file content
};
extern const EmbeddedAsset kEmbeddedAssets[];  // [kNumEmbeddedAssets + 1], last = {nullptr, nullptr}
extern const int kNumEmbeddedAssets;
}  // namespace detail

}  // namespace mf::kin
