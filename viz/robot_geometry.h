// What an MJCF character looks like, for drawing: its geoms (box, sphere, capsule, cylinder,
// ellipsoid, mesh) each attached to a character body with its offset in that body's frame, and
// the triangle meshes they use, taken from the compiled mjModel (mesh_vert / mesh_face: the
// vertices as MuJoCo loaded them, already centred and rotated into the mesh frame the compiled
// geom_pos / geom_quat refer to). Per frame the page places each geom at
// body pose * geom offset, with the body poses from MuJoCo FK (stick_figure.h).
//
// Which geoms: those of the bodies in the character's root subtree, with alpha > 0 and in
// MuJoCo's default-visible groups 0-2; a body whose geoms are all in groups >= 3 (collision
// geoms only, e.g. Spot's legs once the rewrite has removed the visual geoms whose mesh files
// are missing) shows those instead, so that no body goes blank. Planes and height fields are
// left out (they belong to the world, not the robot).
//
// Mesh vertices at exactly the same position are merged (MuJoCo keeps an OBJ's face corners
// apart). Meshes above a triangle budget are simplified by vertex clustering (Rossignac & Borrel 1993:
// vertices snapped to a grid and merged per cell, collapsed and repeated triangles dropped),
// the grid as fine as the budget allows. Not here: HTML or JSON (viewer_page.cpp), MuJoCo
// headers (only robot_geometry.cpp includes them).
#pragma once
#include <string>
#include <vector>

namespace mf::kin {
class MjcfCharacter;
}

namespace mf::viz {

struct GeomShape {
  std::string type;       // "box", "sphere", "capsule", "cylinder", "ellipsoid", "mesh"
  std::string name;       // MuJoCo geom name ("" when unnamed)
  int body = -1;          // character body index the geom moves with
  int mujoco_geom = -1;   // the geom's id in the compiled model
  double size[3] = {0, 0, 0};  // MuJoCo geom_size: box half-sizes; sphere r; capsule/cylinder r, half-length (along local z); ellipsoid radii
  double pos[3] = {0, 0, 0};   // offset in the body frame, metres
  double quat[4] = {1, 0, 0, 0};  // rotation in the body frame (w, x, y, z)
  float rgba[4] = {0.5f, 0.5f, 0.5f, 1.0f};  // the material's colour when the geom keeps MuJoCo's default rgba
  int mesh = -1;          // index into RobotGeometry::meshes for type "mesh"
};

struct MeshData {
  std::string name;             // MuJoCo mesh name
  std::vector<float> vert;      // [num_vertices, 3] in the mesh frame, metres (equal positions merged)
  std::vector<int> face;        // [num_faces, 3] vertex indices, counter-clockwise seen from outside
  int source_faces = 0;         // faces in the compiled model before simplification
  int num_vertices() const { return static_cast<int>(vert.size() / 3); }
  int num_faces() const { return static_cast<int>(face.size() / 3); }
};

struct RobotGeometry {
  std::vector<GeomShape> geoms;
  std::vector<MeshData> meshes;  // each mesh once, however many geoms use it
  int triangles() const;         // total faces over meshes (as simplified)
  int source_triangles() const;  // total faces before simplification
};

struct RobotGeometryOptions {
  // Meshes are simplified when their faces together exceed this; each mesh then gets a share
  // in proportion to its own face count. 0: never simplify.
  int max_triangles = 40000;
};

// The character's geoms and meshes (see above). Throws std::invalid_argument naming the model
// when no geom is left to draw.
RobotGeometry robot_geometry(const kin::MjcfCharacter& character, const RobotGeometryOptions& options = {});

// Vertex clustering of one mesh to at most `max_faces` faces (the finest grid, by bisection on
// the number of cells along the longest box side, that gets there). A mesh already within the
// budget is returned unchanged.
MeshData simplify_mesh(const MeshData& mesh, int max_faces);

}  // namespace mf::viz
