// Lookup over the generated table (embedded_assets_data.cpp in the build folder).
#include "kinematics/formats/embedded_assets.h"

namespace mf::kin {

std::string_view embedded_asset(std::string_view name) {
  if (name.substr(0, 7) == "assets/") name.remove_prefix(7);
  for (int i = 0; i < detail::kNumEmbeddedAssets; ++i)
    if (name == detail::kEmbeddedAssets[i].name) return detail::kEmbeddedAssets[i].text;
  return {};
}

std::vector<std::string_view> embedded_asset_names() {
  std::vector<std::string_view> names;
  for (int i = 0; i < detail::kNumEmbeddedAssets; ++i) names.emplace_back(detail::kEmbeddedAssets[i].name);
  return names;
}

}  // namespace mf::kin
