// An MJCF character's geoms and meshes from the compiled mjModel (robot_geometry.h).
#include "viz/robot_geometry.h"

#include <mujoco/mujoco.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <stdexcept>
#include <unordered_map>
#include <unordered_set>

#include "kinematics/character/mjcf_character.h"

namespace mf::viz {

namespace {

const char* shape_type(int mj_type) {
  switch (mj_type) {
    case mjGEOM_SPHERE: return "sphere";
    case mjGEOM_CAPSULE: return "capsule";
    case mjGEOM_ELLIPSOID: return "ellipsoid";
    case mjGEOM_CYLINDER: return "cylinder";
    case mjGEOM_BOX: return "box";
    case mjGEOM_MESH: return "mesh";
    default: return nullptr;  // plane, height field: not part of a robot's look
  }
}

// One clustering pass with `cells` cells along the longest side of the bounding box.
MeshData cluster(const MeshData& in, int cells) {
  float lo[3] = {in.vert[0], in.vert[1], in.vert[2]}, hi[3] = {lo[0], lo[1], lo[2]};
  for (int v = 0; v < in.num_vertices(); ++v)
    for (int k = 0; k < 3; ++k) {
      lo[k] = std::min(lo[k], in.vert[3 * v + k]);
      hi[k] = std::max(hi[k], in.vert[3 * v + k]);
    }
  const float extent = std::max({hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2], 1e-9f});
  // Vertex indices go into 21-bit fields below (the cluster key, the triangle key).
  if (in.num_vertices() >= (1 << 21)) throw std::invalid_argument("simplify_mesh: mesh '" + in.name + "' has more than 2^21 vertices");
  const float h = extent / static_cast<float>(cells);
  // cell key -> new vertex; the new vertex is the mean of the cell's vertices.
  std::unordered_map<uint64_t, int> cell_vertex;
  std::vector<int> remap(in.num_vertices());
  std::vector<double> sum;
  std::vector<int> count;
  for (int v = 0; v < in.num_vertices(); ++v) {
    uint64_t key = 0;
    for (int k = 0; k < 3; ++k) {
      const auto c = static_cast<uint64_t>(std::min(static_cast<float>(cells), std::floor((in.vert[3 * v + k] - lo[k]) / h)));
      key = key * 2097152u + c;  // 21 bits per axis
    }
    auto [it, fresh] = cell_vertex.emplace(key, static_cast<int>(count.size()));
    if (fresh) {
      sum.insert(sum.end(), {0.0, 0.0, 0.0});
      count.push_back(0);
    }
    remap[v] = it->second;
    for (int k = 0; k < 3; ++k) sum[3 * it->second + k] += in.vert[3 * v + k];
    ++count[it->second];
  }
  MeshData out;
  out.name = in.name;
  out.source_faces = in.source_faces;
  out.vert.resize(sum.size());
  for (size_t i = 0; i < count.size(); ++i)
    for (int k = 0; k < 3; ++k) out.vert[3 * i + k] = static_cast<float>(sum[3 * i + k] / count[i]);
  // Keep triangles whose three corners stay distinct; drop repeats (same corners, same turn).
  std::unordered_set<uint64_t> seen;
  for (int f = 0; f < in.num_faces(); ++f) {
    const int a = remap[in.face[3 * f]], b = remap[in.face[3 * f + 1]], c = remap[in.face[3 * f + 2]];
    if (a == b || b == c || a == c) continue;
    // Rotate so the smallest index leads: the same triangle, the same winding, one key.
    std::array<int, 3> t = {a, b, c};
    std::rotate(t.begin(), std::min_element(t.begin(), t.end()), t.end());
    const uint64_t key = (static_cast<uint64_t>(t[0]) << 42) | (static_cast<uint64_t>(t[1]) << 21) | static_cast<uint64_t>(t[2]);
    if (!seen.insert(key).second) continue;
    out.face.insert(out.face.end(), {a, b, c});
  }
  // Drop vertices no face uses any more.
  std::vector<int> used(out.num_vertices(), -1);
  std::vector<float> vert;
  for (int& i : out.face) {
    if (used[i] < 0) {
      used[i] = static_cast<int>(vert.size() / 3);
      vert.insert(vert.end(), out.vert.begin() + 3 * i, out.vert.begin() + 3 * i + 3);
    }
    i = used[i];
  }
  out.vert = std::move(vert);
  return out;
}

// Vertices at exactly the same position merged into one (MuJoCo 2.2.2 keeps an OBJ's
// per-face corners apart: Spot's meshes hold three vertices per triangle); faces renumbered.
void merge_equal_vertices(MeshData& m) {
  struct Key {
    float x, y, z;
    bool operator==(const Key& o) const { return x == o.x && y == o.y && z == o.z; }
  };
  struct Hash {
    size_t operator()(const Key& k) const {
      uint32_t b[3];
      std::memcpy(b, &k, sizeof b);
      return (static_cast<size_t>(b[0]) * 73856093u) ^ (static_cast<size_t>(b[1]) * 19349663u) ^ (static_cast<size_t>(b[2]) * 83492791u);
    }
  };
  std::unordered_map<Key, int, Hash> first;
  std::vector<int> remap(m.num_vertices());
  std::vector<float> vert;
  for (int v = 0; v < m.num_vertices(); ++v) {
    const Key k{m.vert[3 * v], m.vert[3 * v + 1], m.vert[3 * v + 2]};
    auto [it, fresh] = first.emplace(k, static_cast<int>(vert.size() / 3));
    if (fresh) vert.insert(vert.end(), {k.x, k.y, k.z});
    remap[v] = it->second;
  }
  for (int& i : m.face) i = remap[i];
  m.vert = std::move(vert);
}

}  // namespace

int RobotGeometry::triangles() const {
  int n = 0;
  for (const MeshData& m : meshes) n += m.num_faces();
  return n;
}

int RobotGeometry::source_triangles() const {
  int n = 0;
  for (const MeshData& m : meshes) n += m.source_faces;
  return n;
}

MeshData simplify_mesh(const MeshData& mesh, int max_faces) {
  if (mesh.num_faces() <= max_faces || mesh.num_vertices() == 0) return mesh;
  // Finer grids keep more faces (not strictly monotone, so keep the best that fits).
  int lo = 1, hi = 1024;
  MeshData best = cluster(mesh, lo);
  while (hi - lo > 1) {
    const int mid = (lo + hi) / 2;
    MeshData m = cluster(mesh, mid);
    if (m.num_faces() <= max_faces) {
      lo = mid;
      if (m.num_faces() >= best.num_faces()) best = std::move(m);
    } else {
      hi = mid;
    }
  }
  return best;
}

RobotGeometry robot_geometry(const kin::MjcfCharacter& character, const RobotGeometryOptions& options) {
  const mjModel* m = character.model().raw();
  RobotGeometry g;
  // Per character body, its drawable geoms split into visible groups (0-2) and the rest.
  const int nbody = character.num_bodies();
  std::vector<std::vector<int>> visible(nbody), hidden(nbody);
  for (int i = 0; i < m->ngeom; ++i) {
    if (!shape_type(m->geom_type[i])) continue;
    const int body = character.character_body(m->geom_bodyid[i]);
    if (body < 0) continue;  // outside the character's root subtree (the floor, another robot)
    if (m->geom_rgba[4 * i + 3] <= 0.0f) continue;
    if (m->geom_type[i] == mjGEOM_MESH && m->geom_dataid[i] < 0) continue;
    (m->geom_group[i] <= 2 ? visible : hidden)[body].push_back(i);
  }
  std::vector<int> mesh_index(m->nmesh, -1);  // MuJoCo mesh id -> index in g.meshes
  for (int body = 0; body < nbody; ++body) {
    for (int i : visible[body].empty() ? hidden[body] : visible[body]) {
      GeomShape s;
      s.type = shape_type(m->geom_type[i]);
      const char* name = mj_id2name(m, mjOBJ_GEOM, i);
      s.name = name ? name : "";
      s.body = body;
      s.mujoco_geom = i;
      for (int k = 0; k < 3; ++k) s.size[k] = m->geom_size[3 * i + k];
      for (int k = 0; k < 3; ++k) s.pos[k] = m->geom_pos[3 * i + k];
      for (int k = 0; k < 4; ++k) s.quat[k] = m->geom_quat[4 * i + k];
      // MuJoCo's rule: a material's colour shows unless the geom sets an rgba of its own
      // (the compiled model keeps the default 0.5 0.5 0.5 1 then).
      const float* rgba = m->geom_rgba + 4 * i;
      const bool default_rgba = rgba[0] == 0.5f && rgba[1] == 0.5f && rgba[2] == 0.5f && rgba[3] == 1.0f;
      if (m->geom_matid[i] >= 0 && default_rgba) rgba = m->mat_rgba + 4 * m->geom_matid[i];
      for (int k = 0; k < 4; ++k) s.rgba[k] = rgba[k];
      if (m->geom_type[i] == mjGEOM_MESH) {
        const int id = m->geom_dataid[i];
        if (mesh_index[id] < 0) {
          MeshData md;
          const char* mname = mj_id2name(m, mjOBJ_MESH, id);
          md.name = mname ? mname : "mesh" + std::to_string(id);
          const float* v = m->mesh_vert + 3 * m->mesh_vertadr[id];
          md.vert.assign(v, v + 3 * m->mesh_vertnum[id]);
          const int* f = m->mesh_face + 3 * m->mesh_faceadr[id];
          md.face.assign(f, f + 3 * m->mesh_facenum[id]);
          md.source_faces = m->mesh_facenum[id];
          merge_equal_vertices(md);
          mesh_index[id] = static_cast<int>(g.meshes.size());
          g.meshes.push_back(std::move(md));
        }
        s.mesh = mesh_index[id];
      }
      g.geoms.push_back(std::move(s));
    }
  }
  if (g.geoms.empty())
    throw std::invalid_argument("robot geometry: model '" + character.model().label() + "' has no geom to draw on the bodies of '" +
                                character.name() + "'");
  const int total = g.source_triangles();
  if (options.max_triangles > 0 && total > options.max_triangles) {
    for (MeshData& md : g.meshes) {
      const int share = std::max(12, static_cast<int>(static_cast<double>(options.max_triangles) * md.source_faces / total));
      md = simplify_mesh(md, share);
    }
  }
  return g;
}

}  // namespace mf::viz
