// Whether a JSON value converts to an integer type without undefined behaviour. nlohmann's
// get<integer>() turns a JSON float into an integer with a plain cast, which is undefined for a
// value out of the type's range (a config's "batch": 1e88; found by tests/fuzz). The config
// readers check a field with json_fits<V> before get<V>() and report it like a wrong type.
#pragma once
#include <cmath>
#include <limits>
#include <type_traits>
#include <vector>

#include <nlohmann/json.hpp>

namespace mf {

template <class T>
struct is_json_vector : std::false_type {};
template <class T, class A>
struct is_json_vector<std::vector<T, A>> : std::true_type {};

// True unless V is an integer type (or a vector of them) and `v` holds a float (or a float
// element) that is not integral or lies outside V's range. Other mismatches (a string for an
// integer...) are left to get<V>(), which throws.
template <class V>
bool json_fits(const nlohmann::json& v) {
  if constexpr (std::is_integral_v<V> && !std::is_same_v<V, bool>) {
    if (!v.is_number_float()) return true;
    const double d = v.get<double>(), top = std::ldexp(1.0, std::numeric_limits<V>::digits);
    return d == std::floor(d) && d < top && d >= (std::is_signed_v<V> ? -top : 0.0);
  } else if constexpr (is_json_vector<V>::value) {
    if (!v.is_array()) return true;
    for (const nlohmann::json& e : v)
      if (!json_fits<typename V::value_type>(e)) return false;
  }
  return true;
}

}  // namespace mf
