// The kinematics half of the Python module: raw BVH files (Bvh, read_bvh, write_bvh), characters
// (Character: bodies, joints, forward kinematics, the motion-feature layout, features and
// condition features Phi), motions of a character (Motion: frames as the native file's rows,
// saved as .bvh / qpos .csv / qpos .npz) and dataset files (Dataset: parts, clips, windows).
#include <filesystem>
#include <stdexcept>

#include "kinematics/character/conditions.h"
#include "kinematics/character/motion_features.h"
#include "kinematics/dataset/dataset.h"
#include "kinematics/formats/bvh.h"
#include "python/bindings.h"
#include "vq/motion_io.h"

namespace mf::py_module {

int64_t check_matrix(const py::array& a, int64_t cols, const std::string& what) {
  if (a.ndim() != 2 || (cols >= 0 && a.shape(1) != cols)) {
    std::string got = "(";
    for (py::ssize_t i = 0; i < a.ndim(); ++i) got += (i ? ", " : "") + std::to_string(a.shape(i));
    got += a.ndim() == 1 ? ",)" : ")";
    throw std::invalid_argument(what + ": expected an array of shape (frames, " +
                                (cols >= 0 ? std::to_string(cols) : std::string("columns")) + "), got shape " + got);
  }
  return a.shape(0);
}

Tensor numpy_to_tensor(const CArray<float>& a, int64_t cols, const std::string& what) {
  const int64_t rows = check_matrix(a, cols, what);
  return Tensor::from({rows, a.shape(1)}, a.data());
}

PyMotion motion_from_rows(const std::shared_ptr<const kin::LoadedCharacter>& lc, const CArray<double>& rows, double fps) {
  const kin::Character& c = *lc->character;
  const int64_t T = check_matrix(rows, int64_t(c.motion_row_columns().size()), c.name() + " motion rows");
  if (!(fps > 0)) throw std::invalid_argument("Motion: fps must be positive, got " + std::to_string(fps));
  return {c.motion_from_rows(rows.data(), int(T), fps, kin::MotionRows::File, "array"), lc};
}

PyMotion motion_argument(const py::object& motion_or_path, const std::shared_ptr<const kin::LoadedCharacter>& lc,
                         double fps, const std::string& what) {
  if (py::isinstance<PyMotion>(motion_or_path)) {
    PyMotion m = motion_or_path.cast<PyMotion>();
    if (m.lc->character->name() != lc->character->name())
      throw std::invalid_argument(what + ": a motion of " + m.lc->character->name() + ", expected one of " +
                                  lc->character->name());
    return m;
  }
  const std::string path = py::str(motion_or_path);
  return {vq::read_character_motion(*lc, path, fps), lc};
}

namespace {

std::shared_ptr<const kin::LoadedCharacter> load_character(const std::string& name, const std::vector<std::string>& roots) {
  std::vector<std::filesystem::path> extra(roots.begin(), roots.end());
  return std::make_shared<kin::LoadedCharacter>(kin::load_character_by_name(name, kin::search_paths_with_env(extra)));
}

// [T, B, 3] positions and [T, B, 4] (w, x, y, z) rotations of every body, world frame.
py::tuple forward_kinematics(const kin::Character& c, const kin::Motion& m) {
  const size_t T = m.frames.size(), B = size_t(c.num_bodies());
  std::vector<double> pos(T * B * 3), rot(T * B * 4);
  kin::BodyFrames f;
  for (size_t t = 0; t < T; ++t) {
    c.forward_kinematics(m.frames[t], f);
    for (size_t b = 0; b < B; ++b) {
      for (int k = 0; k < 3; ++k) pos[(t * B + b) * 3 + k] = f.position[b][k];
      const Eigen::Quaterniond& q = f.rotation[b];
      double* r = &rot[(t * B + b) * 4];
      r[0] = q.w(), r[1] = q.x(), r[2] = q.y(), r[3] = q.z();
    }
  }
  const auto Ts = py::ssize_t(T), Bs = py::ssize_t(B);
  return py::make_tuple(vector_to_numpy(std::move(pos), {Ts, Bs, 3}), vector_to_numpy(std::move(rot), {Ts, Bs, 4}));
}

kin::ConditionTerm condition_term(const kin::LoadedCharacter& lc, const std::string& name) {
  return kin::resolve_condition(lc, name);
}

py::dict layout_dict(const kin::FeatureLayout& l) {
  py::dict d;
  d["dim"] = l.dim;
  d["names"] = l.names;
  d["num_bodies"] = l.num_bodies;
  d["position_offset"] = l.position_offset;
  d["root_tilt_offset"] = l.root_tilt_offset;
  d["rotation_offset"] = l.rotation_offset;
  d["rotation_count"] = l.rotation_count;
  d["joint_offset"] = l.joint_offset;
  d["joint_width"] = l.joint_width;
  d["root_velocity_offset"] = l.root_velocity_offset;
  d["yaw_rate_offset"] = l.yaw_rate_offset;
  d["root_height_offset"] = l.root_height_offset;
  d["contact_offset"] = l.contact_offset;
  d["contact_count"] = l.contact_count;
  return d;
}

void bind_bvh(py::module_& m) {
  py::class_<kin::Bvh>(m, "Bvh", "A BVH file as read: the joint tree, the channels and the raw frame values "
                                 "(degrees and file units, the file's own axes; no unit conversion).")
      .def_readonly("source", &kin::Bvh::source, "the file it was read from")
      .def_property_readonly("joint_names",
                             [](const kin::Bvh& b) {
                               std::vector<std::string> n;
                               for (const auto& j : b.joints) n.push_back(j.name);
                               return n;
                             })
      .def_property_readonly("parents",
                             [](const kin::Bvh& b) {
                               std::vector<int> p;
                               for (const auto& j : b.joints) p.push_back(j.parent);
                               return p;
                             }, "parent joint index per joint (-1 for the root), depth-first file order")
      .def_property_readonly("channels",
                             [](const kin::Bvh& b) {
                               std::vector<std::string> c;
                               for (const auto& j : b.joints)
                                 for (kin::BvhChannel ch : j.channels) c.push_back(j.name + "." + kin::bvh_channel_name(ch));
                               return c;
                             }, "column names of values: '<joint>.<channel>' ('Hips.Xposition')")
      .def_property_readonly("offsets",
                             [](const kin::Bvh& b) {
                               std::vector<double> o;
                               for (const auto& j : b.joints) o.insert(o.end(), j.offset.data(), j.offset.data() + 3);
                               return vector_to_numpy(std::move(o), {py::ssize_t(b.joints.size()), 3});
                             }, "[joints, 3] OFFSET of each joint in its parent's frame (file units)")
      .def_readwrite("frame_time", &kin::Bvh::frame_time, "seconds per frame")
      .def_property_readonly("fps", &kin::Bvh::fps)
      .def_readonly("num_frames", &kin::Bvh::num_frames)
      .def_readonly("num_channels", &kin::Bvh::num_channels)
      .def_property_readonly(
          "values",
          [](py::object self) {
            kin::Bvh& b = self.cast<kin::Bvh&>();
            return py::array_t<double>({py::ssize_t(b.num_frames), py::ssize_t(b.num_channels)}, b.values.data(), self);
          },
          "[frames, channels] float64 view of the frame values (no copy; writes change the file written next)")
      .def("format", &kin::format_bvh, "The file's text (numbers in the shortest form that reads back exactly).")
      .def("__repr__", [](const kin::Bvh& b) {
        return "<moreflow.Bvh " + b.source + ": " + std::to_string(b.joints.size()) + " joints, " +
               std::to_string(b.num_frames) + " frames>";
      });
  m.def("read_bvh", &kin::read_bvh, py::arg("path"),
        "Reads a BVH file (any channel and rotation order). Raises moreflow.Error naming the file and line.");
  m.def("write_bvh", &kin::write_bvh, py::arg("bvh"), py::arg("path"),
        "Writes a Bvh; read_bvh gives back the same values exactly.");
}

void bind_character(py::module_& m) {
  py::class_<PyCharacter>(m, "Character",
                          "A character: a built-in name ('human', 'small-humanoid', 't1', ...) or a spec .json file.\n"
                          "World frame Z up, X forward, metres. Bodies in a fixed order, body 0 the root.")
      .def(py::init([](const std::string& name, const std::vector<std::string>& models_root) {
             return PyCharacter{load_character(name, models_root)};
           }),
           py::arg("name"), py::arg("models_root") = std::vector<std::string>{},
           "models_root: folders the spec's model paths are resolved against (t1, spot: a MuJoCo Menagerie "
           "checkout); $MOREFLOW_MODELS_ROOT is searched too.")
      .def_property_readonly("name", [](const PyCharacter& c) { return c.character().name(); })
      .def_property_readonly("kind",
                             [](const PyCharacter& c) {
                               return c.character().motion_file_format() == kin::MotionFileFormat::Bvh ? "skeleton" : "mjcf";
                             }, "'skeleton' (BVH motions) or 'mjcf' (qpos motions)")
      .def_property_readonly("body_names", [](const PyCharacter& c) { return c.character().body_names(); })
      .def_property_readonly("body_parents", [](const PyCharacter& c) { return c.character().body_parent(); })
      .def_property_readonly("joint_names",
                             [](const PyCharacter& c) {
                               std::vector<std::string> n;
                               for (const auto& j : c.character().joints()) n.push_back(j.name);
                               return n;
                             }, "the joints besides the free root, in pose order")
      .def_property_readonly("end_effectors",
                             [](const PyCharacter& c) {
                               std::vector<std::string> n;
                               for (const auto& e : c.character().end_effectors()) n.push_back(e.name);
                               return n;
                             })
      .def_property_readonly("row_columns", [](const PyCharacter& c) { return c.character().motion_row_columns(); },
                             "column names of Motion.rows: BVH channels or qpos names (MuJoCo order)")
      .def_property_readonly("feature_layout", [](const PyCharacter& c) { return layout_dict(kin::make_feature_layout(c.character())); },
                             "the per-frame motion feature layout x = [p ; r ; v ; c]: dim, names and block offsets")
      .def("feature_layout_summary",
           [](const PyCharacter& c) { return kin::feature_layout_summary(c.character(), kin::make_feature_layout(c.character())); })
      .def("read_motion",
           [](const PyCharacter& c, const std::string& path, double fps) {
             return PyMotion{vq::read_character_motion(*c.lc, path, fps), c.lc};
           },
           py::arg("path"), py::arg("fps") = 0.0,
           "Reads a .bvh (skeleton) or qpos .csv (MJCF) file of this character, resampled to fps (0: the file's rate).")
      .def("motion", [](const PyCharacter& c, const CArray<double>& rows, double fps) { return motion_from_rows(c.lc, rows, fps); },
           py::arg("rows"), py::arg("fps") = 30.0,
           "A Motion from frame rows [T, len(row_columns)] of the native file (BVH channels / qpos).")
      .def("rest_pose",
           [](const PyCharacter& c) {
             kin::Motion m;
             m.frames.push_back(c.character().rest_pose());
             return PyMotion{m, c.lc};
           }, "A one-frame Motion of the rest pose.")
      .def("forward_kinematics", [](const PyCharacter& c, const PyMotion& m) { return forward_kinematics(c.character(), m.motion); },
           py::arg("motion"),
           "World positions [T, bodies, 3] (m) and rotations [T, bodies, 4] (w, x, y, z) of every body.")
      .def("encode_features",
           [](const PyCharacter& c, const PyMotion& m) {
             return tensor_to_numpy(kin::encode_motion(c.character(), m.motion, c.lc->contact));
           },
           py::arg("motion"), "Motion features [T, D] float32 (not normalised; feature_layout names the channels).")
      .def("decode_features",
           [](const PyCharacter& c, const CArray<float>& features, double fps, const py::object& start) {
             const int64_t D = kin::make_feature_layout(c.character()).dim;
             const Tensor f = numpy_to_tensor(features, D, c.character().name() + " features");
             kin::TrajectoryStart s;
             if (!start.is_none()) s = kin::trajectory_start(c.character(), start.cast<PyMotion>().motion);
             return PyMotion{kin::decode_motion(c.character(), f, fps, s), c.lc};
           },
           py::arg("features"), py::arg("fps") = 30.0, py::arg("start") = py::none(),
           "Features [T, D] -> Motion, the root trajectory integrated from the start of `start` (a Motion; default "
           "the origin, heading +X).")
      .def("condition_columns",
           [](const PyCharacter& c, const std::string& condition) {
             return condition_term(*c.lc, condition).column_names(c.character());
           },
           py::arg("condition"))
      .def("condition_features",
           [](const PyCharacter& c, const PyMotion& m, const std::string& condition, int window, int stride) {
             const kin::ConditionTerm term = condition_term(*c.lc, condition);
             const TensorD phi = kin::condition_windows(c.character(), m.motion, term, window, stride);
             return tensor_to_numpy(phi);
           },
           py::arg("motion"), py::arg("condition"), py::arg("window") = 32, py::arg("stride") = 1,
           "Condition features Phi(x, c) of every window: [windows, dim] float64, the rows `moreflow features` prints "
           "(conditions: 'root-vel', 'root-vel-planar', 'local-ee:<set>', 'world-ee:<set>', 'world-xy', 'world-z').")
      .def("__repr__", [](const PyCharacter& c) {
        return "<moreflow.Character " + c.character().name() + ": " + std::to_string(c.character().num_bodies()) + " bodies>";
      });
}

void bind_motion(py::module_& m) {
  py::class_<PyMotion>(m, "Motion", "A clip of poses of one character at a fixed frame rate.")
      .def_property_readonly("character", [](const PyMotion& mo) { return PyCharacter{mo.lc}; })
      .def_property("fps", [](const PyMotion& mo) { return mo.motion.fps; }, [](PyMotion& mo, double fps) {
        if (!(fps > 0)) throw std::invalid_argument("Motion.fps must be positive");
        mo.motion.fps = fps;
      })
      .def("__len__", [](const PyMotion& mo) { return mo.motion.frames.size(); })
      .def_property_readonly("num_frames", [](const PyMotion& mo) { return mo.motion.frames.size(); })
      .def_property_readonly("duration", [](const PyMotion& mo) { return mo.motion.duration(); }, "(frames - 1) / fps seconds")
      .def_property_readonly(
          "rows",
          [](const PyMotion& mo) {
            const size_t C = mo.lc->character->motion_row_columns().size();
            return vector_to_numpy(mo.lc->character->motion_to_rows(mo.motion, kin::MotionRows::File),
                                   {py::ssize_t(mo.motion.frames.size()), py::ssize_t(C)});
          },
          "[T, columns] float64: the frames as rows of the native file (Character.row_columns): BVH channels, or "
          "for MJCF characters the qpos in MuJoCo's order (root x y z, root quaternion w x y z, joints)")
      .def_property_readonly(
          "qpos",
          [](const PyMotion& mo) {
            if (mo.lc->character->motion_file_format() != kin::MotionFileFormat::QposCsv)
              throw std::invalid_argument(mo.lc->character->name() + " is not an MJCF character: it has no qpos");
            const size_t C = mo.lc->character->motion_row_columns().size();
            return vector_to_numpy(mo.lc->character->motion_to_rows(mo.motion, kin::MotionRows::File),
                                   {py::ssize_t(mo.motion.frames.size()), py::ssize_t(C)});
          },
          "[T, nq] float64 qpos in MuJoCo's order (MJCF characters)")
      .def_property_readonly("root_positions",
                             [](const PyMotion& mo) {
                               std::vector<double> v;
                               for (const auto& p : mo.motion.frames) v.insert(v.end(), p.root_position.data(), p.root_position.data() + 3);
                               return vector_to_numpy(std::move(v), {py::ssize_t(mo.motion.frames.size()), 3});
                             }, "[T, 3] world root positions (m)")
      .def_property_readonly("root_quaternions",
                             [](const PyMotion& mo) {
                               std::vector<double> v;
                               for (const auto& p : mo.motion.frames) {
                                 const Eigen::Quaterniond& q = p.root_rotation;
                                 v.insert(v.end(), {q.w(), q.x(), q.y(), q.z()});
                               }
                               return vector_to_numpy(std::move(v), {py::ssize_t(mo.motion.frames.size()), 4});
                             }, "[T, 4] world root rotations, component order w, x, y, z")
      .def("slice",
           [](const PyMotion& mo, int64_t start, int64_t stop) {
             const int64_t T = int64_t(mo.motion.frames.size());
             if (start < 0 || stop > T || start >= stop)
               throw std::invalid_argument("Motion.slice: [" + std::to_string(start) + ", " + std::to_string(stop) +
                                           ") is not a non-empty range of " + std::to_string(T) + " frames");
             PyMotion out{kin::Motion{}, mo.lc};
             out.motion.fps = mo.motion.fps;
             out.motion.frames.assign(mo.motion.frames.begin() + start, mo.motion.frames.begin() + stop);
             return out;
           },
           py::arg("start"), py::arg("stop"), "Frames [start, stop) as a new Motion.")
      .def("save",
           [](const PyMotion& mo, const std::string& path, const std::string& layout) {
             vq::write_character_motion(*mo.lc, mo.motion, path, layout);
           },
           py::arg("path"), py::arg("layout") = "",
           "Writes .bvh (skeleton characters), qpos .csv or qpos .npz (MJCF characters). The .npz schema "
           "('moreflow.qpos.v1'): fps [1]; qpos [T, nq] and qpos_names; root_pos [T, 3]; root_quat [T, 4] in w, x, y, z "
           "order (root_quat_order 'wxyz'); joint_names [J] and joint_pos [T, J] (radians) in the MJCF's order; "
           "joint_vel; body_names, body_pos_w, body_quat_w (wxyz), body_lin_vel_w, body_ang_vel_w (world frame) -- the "
           "arrays a BeyondMimic-style motion loader reads.\n\n"
           "layout (MJCF characters): 'moreflow' (the default: .npz above, qpos .csv), 'gmr' (the default for .pkl: "
           "GMR's pickle, a dict fps, root_pos [T, 3], root_rot [T, 4] in x, y, z, w order, dof_pos [T, J], "
           "local_body_pos [T, B, 3] in the root's frame, link_body_list; .npz: the same keys) or 'beyondmimic' "
           "(.csv: BeyondMimic's csv_to_npz input, no header, x y z qx qy qz qw then the joints per row; .npz: the "
           "schema above).")
      .def("__repr__", [](const PyMotion& mo) {
        return "<moreflow.Motion of " + mo.lc->character->name() + ": " + std::to_string(mo.motion.frames.size()) +
               " frames at " + std::to_string(mo.motion.fps) + " fps>";
      });
}

// The Python handle of a dataset file: the dataset and its character (loaded on first use).
struct PyDataset {
  std::shared_ptr<const kin::Dataset> ds;
  std::vector<std::string> roots;
  std::shared_ptr<const kin::LoadedCharacter> lc;
  const kin::LoadedCharacter& character() {
    if (!lc) lc = load_character(ds->character(), roots);
    return *lc;
  }
  int clip_index(const py::object& clip) const {
    if (py::isinstance<py::str>(clip)) {
      const std::string name = clip.cast<std::string>();
      const int i = ds->find_clip(name);
      if (i < 0) throw std::invalid_argument(ds->source_path() + ": no clip named '" + name + "'");
      return i;
    }
    const int i = clip.cast<int>();
    if (i < 0 || i >= int(ds->clips().size()))
      throw std::invalid_argument(ds->source_path() + ": clip index " + std::to_string(i) + " out of range (" +
                                  std::to_string(ds->clips().size()) + " clips)");
    return i;
  }
};

void bind_dataset(py::module_& m) {
  py::class_<PyDataset>(m, "Dataset", "A dataset file (moreflow prepare): clips of one character's features, raw "
                                      "tracks, normalisation statistics and the split.")
      .def(py::init([](const std::string& path, const std::vector<std::string>& models_root) {
             return PyDataset{std::make_shared<const kin::Dataset>(kin::Dataset::load(path)), models_root, nullptr};
           }),
           py::arg("path"), py::arg("models_root") = std::vector<std::string>{})
      .def_property_readonly("character_name", [](const PyDataset& d) { return d.ds->character(); })
      .def_property_readonly("character", [](PyDataset& d) {
        d.character();
        return PyCharacter{d.lc};
      })
      .def_property_readonly("feature_names", [](const PyDataset& d) { return d.ds->layout().names; })
      .def_property_readonly("stats_mean",
                             [](const PyDataset& d) {
                               std::vector<double> v = d.ds->stats().mean;
                               return vector_to_numpy(std::move(v), {py::ssize_t(v.size())});
                             }, "[D] the normalisation mean (windows are (x - mean) / std)")
      .def_property_readonly("stats_std",
                             [](const PyDataset& d) {
                               std::vector<double> v = d.ds->stats().std;
                               return vector_to_numpy(std::move(v), {py::ssize_t(v.size())});
                             }, "[D] the normalisation standard deviation")
      .def_property_readonly("categories", [](const PyDataset& d) { return d.ds->categories(); })
      .def("__len__", [](const PyDataset& d) { return d.ds->clips().size(); })
      .def("clips",
           [](const PyDataset& d, const std::string& part, const std::string& category) {
             py::list out;
             for (int i : d.ds->clip_indices(kin::parse_split_part(part), category)) {
               const kin::DatasetClip& c = d.ds->clips()[i];
               py::dict e;
               e["index"] = i;
               e["name"] = c.name;
               e["category"] = c.category;
               e["fps"] = c.fps;
               e["frames"] = c.num_frames();
               e["part"] = kin::split_part_name(d.ds->part_of(i));
               out.append(e);
             }
             return out;
           },
           py::arg("part") = "all", py::arg("category") = "",
           "The clips of a split part ('all', 'source', 'target', 'eval', 'train', 'unassigned') and category, as "
           "dicts (index, name, category, fps, frames, part).")
      .def("features",
           [](py::object self, const py::object& clip) {
             const PyDataset& d = self.cast<const PyDataset&>();
             const Tensor& f = d.ds->clips()[d.clip_index(clip)].features;
             py::array_t<float> a({py::ssize_t(f.size(0)), py::ssize_t(f.size(1))}, f.data(), self);
             a.attr("flags").attr("writeable") = false;
             return a;
           },
           py::arg("clip"), "A clip's features [T, D] float32, not normalised (a read-only view: no copy).")
      .def("motion",
           [](PyDataset& d, const py::object& clip) {
             const int i = d.clip_index(clip);
             return PyMotion{kin::motion_from_raw_track(*d.character().character, *d.ds, i), d.lc};
           },
           py::arg("clip"), "A clip's Motion rebuilt from its raw track.")
      .def("windows",
           [](const PyDataset& d, const std::string& part, int window, int stride, const std::string& category) {
             return tensor_to_numpy(d.ds->windows(kin::parse_split_part(part), window, stride, category).data);
           },
           py::arg("part") = "train", py::arg("window") = 32, py::arg("stride") = 1, py::arg("category") = "",
           "Normalised windows [N, D, window] float32 (channel-first, as the tokenizer eats them).")
      .def("__repr__", [](const PyDataset& d) {
        return "<moreflow.Dataset " + d.ds->source_path() + ": " + d.ds->character() + ", " +
               std::to_string(d.ds->clips().size()) + " clips>";
      });
}

}  // namespace

void bind_kinematics(py::module_& m) {
  bind_bvh(m);
  bind_character(m);
  bind_motion(m);
  bind_dataset(m);
}

}  // namespace mf::py_module
