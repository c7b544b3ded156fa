// Errors for API misuse (shapes, arguments): exceptions whose message names the op and shapes.
// Internal invariants use assert() instead (style rule 13).
#pragma once
#include <stdexcept>
#include <string>

#include "core/shape.h"

namespace mf {

struct ShapeError : std::invalid_argument {
  using std::invalid_argument::invalid_argument;
};

// Throws ShapeError("op: what (got [a] and [b])").
[[noreturn]] inline void throw_shape_error(const char* op, const std::string& what, const Shape& a,
                                           const Shape& b) {
  throw ShapeError(std::string(op) + ": " + what + " (got " + a.str() + " and " + b.str() + ")");
}
[[noreturn]] inline void throw_shape_error(const char* op, const std::string& what, const Shape& a) {
  throw ShapeError(std::string(op) + ": " + what + " (got " + a.str() + ")");
}

}  // namespace mf
