// Character spec files: a small JSON document (parsed with nlohmann_json) that names a
// character's kinematic source (a BVH skeleton or an MJCF model), its root body, end-effectors
// with their anchors and limb lengths, limbs (named sets of end-effectors), foot/contact bodies,
// the correspondence to the human's limbs and the named condition list. docs/kinematics.md has
// the full format; assets/characters/*.json are examples.
//
// Loading errors name the spec file and the JSON field ("human.json: field 'end_effectors[2].body':
// expected a body of the character, found 'Hand_X'").
//
// This file parses and resolves; it does not build MJCF models itself: load_character() builds
// a SkeletonCharacter for BVH sources and calls kinmjcf's load_mjcf_character()
// (kinematics/character/mjcf_character.h) for MJCF sources.
#pragma once
#include <Eigen/Core>
#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "kinematics/character/character.h"

namespace mf::kin {

// A spec file that is unreadable, malformed or contradicts its model.
struct SpecError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

enum class SourceKind { Bvh, Mjcf };

struct EndEffectorSpec {
  std::string name;                    // e.g. "left-hand"
  std::string body;                    // body/joint name in the model
  std::string anchor;                  // body it is expressed relative to (shoulder, hip)
  std::optional<double> limb_length;   // metres; measured along the chain when absent
};

// Where relative paths in a spec are looked up: the spec file's folder first, then each root in
// order (--models-root options, then $MOREFLOW_MODELS_ROOT).
struct SpecSearchPaths {
  std::vector<std::filesystem::path> roots;
};

struct CharacterSpec {
  std::filesystem::path spec_path;     // the file it was read from ("" for in-memory specs)
  std::string name;

  SourceKind source_kind = SourceKind::Bvh;
  std::string source_path;             // as written in the spec
  std::filesystem::path resolved_source;  // an existing file

  // BVH sources only.
  std::optional<double> metres_per_unit;  // "units": "m" | "cm" | "mm" | "inch" | "cmu" | number; absent: inferred
  double scale = 1.0;                  // "scale": every bone offset and root translation x this
  std::string up_axis = "auto";        // "up_axis": "y" (BVH convention), "z" or "auto" (absent: inferred,
                                       // infer_bvh_up_axis() on the source file's frames)
  Eigen::Vector3d root_forward{0, 0, 1};  // "root_forward": root body local axes, file coordinates
  Eigen::Vector3d root_up{0, 1, 0};       // "root_up"

  std::string root_body;               // "root_body" (empty: the model's root)
  std::vector<EndEffectorSpec> end_effectors;
  std::vector<std::pair<std::string, std::vector<std::string>>> limbs;  // "limbs": name -> end-effector names
  std::vector<std::string> feet;       // "feet": contact body names
  std::optional<double> contact_height;   // "contact": {"height": m, "speed": m/s}
  std::optional<double> contact_speed;
  // metres; measured when absent: root height above the lowest foot body in the upright rest
  // pose, and the shortest root-to-foot chain (chain_length)
  std::optional<double> standing_root_height;
  std::optional<double> leg_length;
  // "correspondence": human limb or end-effector name -> this character's limb or end-effector.
  std::vector<std::pair<std::string, std::string>> correspondence;
  std::vector<std::string> conditions;  // "conditions": named conditions for human -> this character

  nlohmann::json document;             // the whole file (fields for the MJCF half, e.g. joint maps)

  // "spec.json" or "<in-memory spec>": the prefix of every error message.
  std::string origin() const;
  // Throws SpecError("<origin>: field '<field>': <what>").
  [[noreturn]] void fail(const std::string& field, const std::string& what) const;
  const std::vector<std::string>* find_limb(const std::string& name) const;  // null if absent
  int find_end_effector(const std::string& name) const;  // index into end_effectors, -1 if absent
};

// Parses a spec file and resolves its source path (throws SpecError).
CharacterSpec read_character_spec(const std::filesystem::path& path, const SpecSearchPaths& search = {});
// Parses an in-memory document; `base_dir` stands in for the spec file's folder.
CharacterSpec parse_character_spec(const nlohmann::json& doc, const std::filesystem::path& base_dir,
                                   const SpecSearchPaths& search = {}, const std::filesystem::path& spec_path = {});

// Resolves a path written in a spec: absolute, else spec folder, else each search root. Throws
// SpecError naming the field and every place tried.
std::filesystem::path resolve_spec_path(const CharacterSpec& spec, const std::string& field, const std::string& path,
                                        const std::filesystem::path& base_dir, const SpecSearchPaths& search);

// Paths "embedded:<name>" (e.g. "embedded:skeletons/human.bvh") name an asset compiled into
// the library (kinematics/formats/embedded_assets.h); resolve_spec_path returns one when a relative path
// from an embedded spec is not found on disk. Reads either kind (throws SpecError).
bool is_embedded_path(const std::filesystem::path& p);
std::string read_resolved_text(const std::filesystem::path& p);

// Parses the "units" field value: "m", "cm", "mm", "inch", "cmu" (CMU ASF units, 0.0254/0.45 m)
// or a positive number (metres per unit). Returns nullopt for an unknown name.
std::optional<double> metres_per_unit_from_name(const std::string& units);

// --- resolution against a built model (shared by the BVH and MJCF halves) ---

// Sum of rest-pose distances between consecutive bodies on the tree path from `from_body` to
// `to_body`: the limb length along the chain (does not depend on joint angles).
double chain_length(const Character& character, int from_body, int to_body);

// End-effectors of the spec with body indices and limb lengths (measured when not given);
// unknown bodies raise SpecError naming the field.
std::vector<EndEffector> resolve_end_effectors(const CharacterSpec& spec, const Character& character);
std::vector<int> resolve_feet(const CharacterSpec& spec, const Character& character);

// Contact thresholds for the foot-contact flags of the motion features.
struct ContactThresholds {
  double height = 0;  // m: foot body z below this...
  double speed = 0;   // m/s: ...and speed below this
};
// From the spec, else defaults 0.15 * leg_length and 1.0 * leg_length per second
// (0.12 m and 0.8 m/s when the leg length is unknown).
ContactThresholds resolve_contact_thresholds(const CharacterSpec& spec, const Character& character);

// A character with the spec it came from.
struct LoadedCharacter {
  CharacterSpec spec;
  std::unique_ptr<Character> character;
  ContactThresholds contact;
};

// Builds the character a spec describes: a SkeletonCharacter for BVH sources, an MJCF character
// through load_mjcf_character() for MJCF sources.
LoadedCharacter load_character(const CharacterSpec& spec);
LoadedCharacter load_character(const std::filesystem::path& spec_path, const SpecSearchPaths& search = {});

// The built-in characters shipped in assets/characters/ ("human", "half-human", ...), or a
// path to a spec file. `name_or_path` ending in .json is a path.
std::filesystem::path builtin_spec_path(const std::string& name);
LoadedCharacter load_character_by_name(const std::string& name_or_path, const SpecSearchPaths& search = {});

// Search roots from $MOREFLOW_MODELS_ROOT (colon-separated) appended to `extra`.
SpecSearchPaths search_paths_with_env(std::vector<std::filesystem::path> extra);

}  // namespace mf::kin
