#include "core/version.h"
namespace mf {
const char* version_string() { return MF_VERSION; }
}
