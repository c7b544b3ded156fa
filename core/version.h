#pragma once
namespace mf {
const char* version_string();  // "0.1.0"
}
