// BVH (Biovision hierarchy) reader and writer, and forward kinematics in the file's own units
// and axes. Any channel order and rotation order per joint, 0..6 channels, End Sites, any frame
// time. A malformed or truncated file throws BvhError naming the file and the line; the reader
// never trusts declared counts for allocation.
//
// Conventions of the format as read here:
// - A joint's rotation channels, listed left to right c0 c1 c2, give R = R_c0 * R_c1 * R_c2 in
//   the parent's frame (column vectors), angles in degrees.
// - Position channels replace the matching OFFSET component (so a root with OFFSET 0 is placed
//   by its channels; Bandai's non-root joints carry position channels equal to their offsets).
// - Joint names are single tokens; "End Site" blocks hold one OFFSET and no channels.
// Unit and axis conversion to the engine's Z-up metres happens in SkeletonCharacter, not here.
#pragma once
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace mf::kin {

struct BvhError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

enum class BvhChannel : uint8_t { Xposition, Yposition, Zposition, Xrotation, Yrotation, Zrotation };
const char* bvh_channel_name(BvhChannel c);
inline bool is_rotation(BvhChannel c) { return c >= BvhChannel::Xrotation; }
inline int channel_axis(BvhChannel c) { return static_cast<int>(c) % 3; }  // 0 = X, 1 = Y, 2 = Z

struct BvhJoint {
  std::string name;
  int parent = -1;                       // index into Bvh::joints, -1 for the root
  Eigen::Vector3d offset = Eigen::Vector3d::Zero();  // file units, parent frame
  std::vector<BvhChannel> channels;      // in file order
  int channel_offset = 0;                // first column of this joint in a frame row
  std::vector<Eigen::Vector3d> end_sites;  // End Site offsets (file units, this joint's frame)
};

struct Bvh {
  std::string source;                    // file name, for messages
  std::vector<BvhJoint> joints;          // file (depth-first) order: parent index < child index
  int num_channels = 0;                  // sum of channels over joints
  int num_frames = 0;
  double frame_time = 1.0 / 30.0;        // seconds
  std::vector<double> values;            // [num_frames, num_channels] row-major, raw (degrees, file units)

  const double* frame(int t) const { return values.data() + static_cast<size_t>(t) * num_channels; }
  double* frame(int t) { return values.data() + static_cast<size_t>(t) * num_channels; }
  double fps() const { return 1.0 / frame_time; }
  int find_joint(const std::string& name) const;  // -1 if absent
  std::vector<int> children(int joint) const;
};

// Reads and parses a file (throws BvhError "<path>:<line>: <what>").
Bvh read_bvh(const std::string& path);
Bvh parse_bvh(std::string_view text, const std::string& source_name);

// Shortest decimal that reads back to the same double for every number, so that
// parse(format(b)) reproduces b exactly.
std::string format_bvh(const Bvh& bvh);
void write_bvh(const Bvh& bvh, const std::string& path);

// Local transform of one joint for one frame row: translation (offset with position channels
// substituted) and rotation (rotation channels in order).
void bvh_local_transform(const Bvh& bvh, int joint, const double* frame_row, Eigen::Vector3d& translation,
                         Eigen::Quaterniond& rotation);
// World (file frame, file units) positions and rotations of every joint: [num_joints] each.
void bvh_forward_kinematics(const Bvh& bvh, const double* frame_row, std::vector<Eigen::Vector3d>& position,
                            std::vector<Eigen::Quaterniond>& rotation);

// Sum of offset lengths on the longest path between two joints (or end sites) of the tree: the
// skeleton's extent, independent of the rest pose's joint angles.
double bvh_skeleton_extent(const Bvh& bvh);
// Units inference (docs/kinematics.md) from the extent E in file units; a standing adult's
// extent (fingertip to toe tip) is about 2.1 m:
//   E > 1000 -> millimetres;  100 < E <= 1000 -> centimetres (LAFAN1, Bandai: about 180-200);
//   55 < E <= 100 -> inches (a human is about 83);
//   15 < E <= 55 -> CMU ASF units (1/0.45 inch = 0.05644 m; the CMU BVH conversions, whose
//                   humans measure about 38 units; 55 is the geometric midpoint of 38 and 83);
//   3 < E <= 15 -> centimetres;  E <= 3 -> metres.
// Declare the units in the spec for anything else (a 15-100 cm creature, ...).
double infer_bvh_metres_per_unit(const Bvh& bvh);
// Metres per CMU ASF length unit (0.0254 / 0.45).
inline constexpr double kCmuMetresPerUnit = 0.0254 / 0.45;
inline constexpr double kInchMetres = 0.0254;
// "metres", "centimetres", "millimetres", "inches", "CMU units (0.05644 m)" or "<x> m per unit".
std::string bvh_units_name(double metres_per_unit);
// One line saying what infer_bvh_metres_per_unit chose and why ("centimetres (skeleton extent
// 183.2 units: 100-1000 -> cm)").
std::string describe_bvh_units_inference(const Bvh& bvh);

// Up-axis inference (docs/kinematics.md "Units and axes"): which file axis, +Y (the BVH
// convention) or +Z, points up. A human is taller than it is deep, so along the up axis the
// posed body's extent is the larger one; the zero-rotation rest pose cannot be trusted for that
// (LAFAN1's and Bandai's bones lie along their local X, so their rest pose is not upright):
//   1. posed extent: e_a = median over up to 64 evenly spaced frames of (max - min) of the
//      body's joint and End Site positions along a (the rest pose when the file has no frames);
//      the body is the subtree of the first joint with two or more children (Hips; Bandai's
//      floor-level joint_Root above it stays at the origin while the body walks away);
//      up = Z when e_z > 1.25 e_y, Y when e_y > 1.25 e_z;
//   2. else the root trajectory: the body's root travels over the ground, not up and down: with
//      its ranges r_y, r_z over the clip, up = the axis of the smaller range when the larger one is
//      over 2 times it and over half the body's extent;
//   3. else Y (the BVH convention), reported as ambiguous.
struct BvhUpAxisGuess {
  char axis = 'y';                    // 'y' or 'z'
  double extent_y = 0, extent_z = 0;  // rule 1, file units
  double travel_y = 0, travel_z = 0;  // rule 2, file units
  int frames = 0;                     // frames looked at (0: the rest pose)
  int rule = 1;                       // the rule that decided: 1, 2 or 3
  std::string describe() const;       // "y (posed extent y 132.8, z 53.7 units, median of 64 frames)"
};
BvhUpAxisGuess infer_bvh_up_axis(const Bvh& bvh);

}  // namespace mf::kin
