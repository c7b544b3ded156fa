// The viewer page template (viz/viewer.html), compiled into the library at configure time by
// viz/CMakeLists.txt. It holds two placeholders that viz/viewer_page.cpp fills in:
// {{MF_TITLE}} (HTML-escaped text) and {{MF_DATA}} (the motion JSON, docs/viewer.md).
#pragma once
#include <string_view>

namespace mf::viz {

std::string_view viewer_template();

}  // namespace mf::viz
