"""Tests of the `moreflow` Python module against the engine's own CLI.

Run by ctest ("python: the moreflow module (unittest)") with the build tree's module on
PYTHONPATH and MOREFLOW_CLI naming the `moreflow` program; by hand:

  PYTHONPATH=build/python MOREFLOW_CLI=build/cli/moreflow /usr/bin/python3 -m unittest -v test_moreflow

(from tests/python). The fixtures are the embedded defaults: synthesised human clips, the
small-humanoid robot, datasets by `moreflow prepare`, tokenizers and a flow trained through the
module itself for a few steps, so the whole file takes seconds. Without the module or NumPy
every test is skipped with the reason.
"""
import glob
import os
import shutil
import subprocess
import tempfile
import unittest

try:
    import numpy as np
    import moreflow
    IMPORT_ERROR = None
except ImportError as e:  # the module is optional (pybind11 absent)
    IMPORT_ERROR = e
    # ctest sets MOREFLOW_REQUIRE_MODULE=1 when CMake built the module: then a module that fails
    # to import (a bad link, a missing symbol) is a failure, not a skip
    if os.environ.get("MOREFLOW_REQUIRE_MODULE") == "1":
        raise

CLI = os.environ.get("MOREFLOW_CLI", "moreflow")


def read(path):
    with open(path, "rb") as f:
        return f.read()


def cli(*args):
    subprocess.run([CLI, *args], check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


class Fixture:
    """Datasets, tokenizers and one flow run, made once for the whole file."""

    work = None

    @classmethod
    def make(cls):
        if cls.work:
            return cls
        root = os.environ.get("MOREFLOW_TEST_WORK") or tempfile.mkdtemp(prefix="moreflow-py-")
        shutil.rmtree(root, ignore_errors=True)
        os.makedirs(root)
        cls.work = root
        w = lambda *p: os.path.join(root, *p)
        cli("synth", "--clips", "12", "--seed", "1", "--seconds", "4", "--out", w("synth"))
        split = "ratio=0.3:0.5:0.2,seed=1"
        cli("prepare", "--source", w("synth"), "--character", "human", "--split", split, "--keep", "source,eval",
            "--out", w("human.mfd"))
        cli("prepare", "--source", w("synth"), "--character", "small-humanoid", "--split", split, "--keep",
            "target,eval", "--out", w("sh.mfd"))
        cls.steps = []
        moreflow.train_vq(w("human.mfd"), w("vq-human"), config="demo", iterations=3, verbose=False,
                          callback=lambda step, total, values: cls.steps.append((step, total, dict(values))))
        moreflow.train_vq(w("sh.mfd"), w("vq-sh"), config="demo", iterations=3, verbose=False)
        cls.flow_steps = []
        moreflow.train_flow(w("vq-human"), w("vq-sh"), w("human.mfd"), w("sh.mfd"), w("flow"), config="demo",
                            iterations=4, verbose=False,
                            callback=lambda step, total, values: cls.flow_steps.append((step, values["L_FM"])))
        cls.clip = sorted(glob.glob(w("synth", "*.bvh")))[0]
        return cls


@unittest.skipIf(IMPORT_ERROR is not None, f"moreflow Python module not available: {IMPORT_ERROR}")
class MoreflowTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.f = Fixture.make()
        cls.human = moreflow.Character("human")
        cls.robot = moreflow.Character("small-humanoid")

    def path(self, *p):
        return os.path.join(self.f.work, *p)

    # --- files and characters ---

    def test_bvh_write_read_is_exact(self):
        b = moreflow.read_bvh(self.f.clip)
        self.assertEqual(b.values.shape, (b.num_frames, b.num_channels))
        self.assertEqual(len(b.channels), b.num_channels)
        out = self.path("copy.bvh")
        moreflow.write_bvh(b, out)
        c = moreflow.read_bvh(out)
        self.assertEqual(c.joint_names, b.joint_names)
        self.assertEqual(c.parents, b.parents)
        np.testing.assert_array_equal(c.values, b.values)
        b.values[0, 0] += 1.0  # a view: the next write sees it
        moreflow.write_bvh(b, out)
        self.assertEqual(moreflow.read_bvh(out).values[0, 0], c.values[0, 0] + 1.0)

    def test_character_layout_and_forward_kinematics(self):
        self.assertEqual(self.human.feature_layout["dim"], 195)
        self.assertEqual(self.robot.feature_layout["dim"], 111)
        self.assertEqual(self.robot.kind, "mjcf")
        m = self.human.read_motion(self.f.clip)
        pos, rot = self.human.forward_kinematics(m)
        self.assertEqual(pos.shape, (len(m), len(self.human.body_names), 3))
        self.assertEqual(rot.shape, (len(m), len(self.human.body_names), 4))
        np.testing.assert_allclose(np.linalg.norm(rot, axis=2), 1.0, atol=1e-12)
        np.testing.assert_allclose(pos[:, 0], m.root_positions, atol=1e-12)
        # the p block of the features: bodies relative to the root, heading frame -> same distances
        feats = self.human.encode_features(m)
        off = self.human.feature_layout["position_offset"]
        p = feats[:, off:off + 3 * (len(self.human.body_names) - 1)].reshape(len(m), -1, 3)
        np.testing.assert_allclose(np.linalg.norm(p, axis=2), np.linalg.norm(pos[:, 1:] - pos[:, :1], axis=2),
                                   atol=1e-5)

    def test_condition_features_equal_the_cli(self):
        m = self.human.read_motion(self.f.clip, fps=30)
        for condition in ["root-vel", "local-ee:both-arms", "world-z"]:
            out = self.path("phi.csv")
            cli("features", "--character", "human", "--motion", self.f.clip, "--condition", condition, "-o", out)
            expected = np.loadtxt(out, delimiter=",", skiprows=1)[:, 2:]
            phi = self.human.condition_features(m, condition)
            self.assertEqual(phi.shape, expected.reshape(len(phi), -1).shape)
            np.testing.assert_array_equal(phi, expected.reshape(len(phi), -1))

    def test_motion_rows_and_qpos_files(self):
        m = self.human.read_motion(self.f.clip)
        again = self.human.motion(m.rows, fps=m.fps)
        np.testing.assert_allclose(again.rows, m.rows, atol=1e-9)
        q = self.robot.rest_pose()
        self.assertEqual(q.qpos.shape, (1, len(self.robot.row_columns)))
        out = self.path("rest.csv")
        q.save(out)
        np.testing.assert_array_equal(self.robot.read_motion(out).qpos, q.qpos)

    def test_dataset(self):
        d = moreflow.Dataset(self.path("human.mfd"))
        self.assertEqual(d.character_name, "human")
        clips = d.clips("source")
        self.assertTrue(clips and all(c["part"] == "source" for c in clips))
        f = d.features(clips[0]["name"])
        self.assertEqual(f.shape, (clips[0]["frames"], 195))
        self.assertFalse(f.flags.writeable)
        m = d.motion(clips[0]["index"])
        self.assertEqual(len(m), clips[0]["frames"])
        np.testing.assert_allclose(self.human.encode_features(m), f, atol=1e-4)
        self.assertEqual(d.windows("source", 32, 8).shape[1:], (195, 32))

    def test_errors_carry_the_engine_message(self):
        with self.assertRaises(moreflow.Error) as e:
            moreflow.read_bvh(self.path("missing.bvh"))
        self.assertIn("missing.bvh", str(e.exception))
        with self.assertRaises(Exception) as e:
            moreflow.Character("no-such-character")
        self.assertIn("no-such-character", str(e.exception))
        with self.assertRaises(ValueError) as e:
            self.human.motion(np.zeros((3, 5)))
        self.assertIn("expected an array of shape", str(e.exception))
        with self.assertRaises(ValueError) as e:
            moreflow.Retargeter(self.path("flow")).retarget(self.f.clip, condition="no-such-condition")
        self.assertIn("no-such-condition", str(e.exception))

    def test_help_is_readable(self):
        import pydoc
        text = pydoc.render_doc(moreflow, renderer=pydoc.plaintext)
        for name in ["Retargeter", "train_flow", "Character", "forward_kinematics", "root_quat"]:
            self.assertIn(name, text)

    # --- training ---

    def test_training_callback_steps(self):
        self.assertEqual([s for s, _, _ in self.f.steps], [1, 2, 3])
        self.assertTrue(all(total == 3 for _, total, _ in self.f.steps))
        self.assertIn("loss", self.f.steps[0][2])
        self.assertEqual([s for s, _ in self.f.flow_steps], [1, 2, 3, 4])

    def test_callback_exception_stops_training(self):
        class Stop(Exception):
            pass

        seen = []

        def stop_at_2(step, total, values):
            seen.append(step)
            if step == 2:
                raise Stop("enough")

        with self.assertRaises(Stop):
            moreflow.train_vq(self.path("human.mfd"), self.path("vq-stopped"), config="demo", iterations=5,
                              verbose=False, callback=stop_at_2)
        self.assertEqual(seen, [1, 2])

    def test_ctrl_c_stops_training(self):
        import signal
        import threading
        timer = threading.Timer(0.5, lambda: os.kill(os.getpid(), signal.SIGINT))
        timer.start()
        try:
            with self.assertRaises(KeyboardInterrupt):
                moreflow.train_vq(self.path("human.mfd"), self.path("vq-interrupted"), config="demo", iterations=100000,
                                  verbose=False)
        finally:
            timer.cancel()

    # --- models ---

    def test_tokenizer(self):
        t = moreflow.Tokenizer(self.path("vq-human"))
        self.assertEqual(t.character.name, "human")
        m = self.human.read_motion(self.f.clip, fps=t.fps)
        codes = t.encode(m)
        self.assertEqual(codes.shape, (len(m) // t.frames_per_token,))
        self.assertTrue(((codes >= 0) & (codes < t.codebook_size)).all())
        decoded = t.decode(codes, start=m)
        self.assertEqual(len(decoded), len(codes) * t.frames_per_token)
        rc, rm, mpjpe = t.reconstruct(m)
        np.testing.assert_array_equal(rc, codes)
        np.testing.assert_allclose(rm.rows, decoded.rows, atol=1e-9)
        self.assertGreater(mpjpe, 0)

    def test_retarget_equals_the_cli(self):
        r = moreflow.Retargeter(self.path("flow"))
        self.assertEqual((r.source.name, r.target.name), ("human", "small-humanoid"))
        out = r.retarget(self.f.clip, condition="root-vel", guidance=2.0)
        self.assertEqual(out.character.name, "small-humanoid")
        out.save(self.path("py.csv"))
        cli("retarget", "--model", self.path("flow"), "--input", self.f.clip, "--condition", "root-vel",
            "--guidance", "2", "--out", self.path("cli.csv"))
        self.assertEqual(read(self.path("py.csv")), read(self.path("cli.csv")))
        # variations: --samples 2 --seed 5
        vs = r.variations(self.f.clip, 2, seed=5)
        cli("retarget", "--model", self.path("flow"), "--input", self.f.clip, "--samples", "2", "--seed", "5",
            "--out", self.path("cli_v.csv"))
        for i, v in enumerate(vs):
            v.save(self.path(f"py_v_{i}.csv"))
            self.assertEqual(read(self.path(f"py_v_{i}.csv")), read(self.path(f"cli_v_{i}.csv")))

    def test_reverse_and_chain(self):
        r = moreflow.Retargeter(self.path("flow"))
        robot_motion = r.retarget(self.f.clip)
        back = r.retarget(robot_motion, reverse=True)
        self.assertEqual(back.character.name, "human")
        self.assertEqual(len(back), len(robot_motion))
        chained = r.retarget(self.f.clip, via=r)  # human -> robot, then robot -> human through the same run
        chained.save(self.path("py_chain.bvh"))
        cli("retarget", "--model", self.path("flow"), "--via", self.path("flow"), "--input", self.f.clip,
            "--out", self.path("cli_chain.bvh"))
        self.assertEqual(read(self.path("py_chain.bvh")), read(self.path("cli_chain.bvh")))

    def test_retarget_window(self):
        r = moreflow.Retargeter(self.path("flow"))
        m = self.human.read_motion(self.f.clip, fps=r.fps)
        window = self.human.encode_features(m)[:r.window]
        out, codes_in, codes_out = r.retarget_window(window, condition="root-vel", guidance=2.0)
        self.assertEqual(out.shape, (r.window, 111))
        self.assertEqual(codes_in.shape, codes_out.shape)
        self.assertTrue(np.isfinite(out).all())

    def test_qpos_npz_schema_and_round_trip(self):
        r = moreflow.Retargeter(self.path("flow"))
        t1 = r.retarget(self.f.clip, condition="root-vel", guidance=2.0)
        t1.save(self.path("py.npz"))
        z = np.load(self.path("py.npz"))
        self.assertEqual(str(z["schema"]), "moreflow.qpos.v1")
        self.assertEqual(z["fps"].tolist(), [t1.fps])
        self.assertEqual(str(z["root_quat_order"]), "wxyz")
        qpos = t1.qpos
        np.testing.assert_array_equal(z["qpos"], qpos)
        np.testing.assert_array_equal(z["root_pos"], qpos[:, :3])
        np.testing.assert_array_equal(z["root_quat"], qpos[:, 3:7])
        np.testing.assert_array_equal(z["joint_pos"], qpos[:, 7:])
        self.assertEqual(list(z["joint_names"]), self.robot.row_columns[7:])
        self.assertEqual(list(z["qpos_names"]), self.robot.row_columns)
        pos, rot = self.robot.forward_kinematics(t1)
        np.testing.assert_array_equal(z["body_pos_w"], pos)
        np.testing.assert_array_equal(z["body_quat_w"], rot)
        np.testing.assert_allclose(z["joint_vel"][1:-1], (qpos[2:, 7:] - qpos[:-2, 7:]) * t1.fps / 2, atol=1e-9)
        np.testing.assert_allclose(z["body_lin_vel_w"][1:-1], (pos[2:] - pos[:-2]) * t1.fps / 2, atol=1e-9)
        # world angular velocity against 2 dq/dt q* (the same to O(dt^2))
        flips = np.cumprod(np.sign(np.einsum("tbk,tbk->tb", rot[1:], rot[:-1])), axis=0)  # one hemisphere
        q = np.concatenate([rot[:1], rot[1:] * flips[..., None]])
        dq = (q[2:] - q[:-2]) * t1.fps / 2
        w, x, y, zz = np.moveaxis(dq, -1, 0)
        qw, qx, qy, qz = np.moveaxis(q[1:-1], -1, 0)
        omega = 2 * np.stack([-w * qx + x * qw - y * qz + zz * qy,
                              -w * qy + x * qz + y * qw - zz * qx,
                              -w * qz - x * qy + y * qx + zz * qw], -1)
        ang = z["body_ang_vel_w"][1:-1]
        np.testing.assert_allclose(ang, omega, atol=0.05 * max(1.0, np.abs(omega).max()))
        back = self.robot.motion(z["qpos"], fps=float(z["fps"][0]))  # round trip: npz -> Motion
        np.testing.assert_array_equal(back.qpos, qpos)
        cli("retarget", "--model", self.path("flow"), "--input", self.f.clip, "--condition", "root-vel",
            "--guidance", "2", "--out", self.path("cli.npz"))
        self.assertEqual(read(self.path("py.npz")), read(self.path("cli.npz")))

    def test_gmr_and_beyondmimic_layouts(self):
        import pickle
        r = moreflow.Retargeter(self.path("flow"))
        t1 = r.retarget(self.f.clip, condition="root-vel", guidance=2.0)
        qpos = t1.qpos
        t1.save(self.path("py.pkl"))  # .pkl: the gmr layout by default
        t1.save(self.path("py-gmr.npz"), layout="gmr")
        t1.save(self.path("py-bm.csv"), layout="beyondmimic")
        with open(self.path("py.pkl"), "rb") as f:
            g = pickle.load(f)
        self.assertEqual(list(g), ["fps", "root_pos", "root_rot", "dof_pos", "local_body_pos", "link_body_list"])
        self.assertEqual(g["fps"], int(t1.fps))
        np.testing.assert_array_equal(g["root_pos"], qpos[:, :3])
        np.testing.assert_array_equal(g["root_rot"], qpos[:, [4, 5, 6, 3]])  # x y z w
        np.testing.assert_array_equal(g["dof_pos"], qpos[:, 7:])
        self.assertEqual(g["link_body_list"], self.robot.body_names)
        z = np.load(self.path("py-gmr.npz"))
        for k in ["root_pos", "root_rot", "dof_pos", "local_body_pos"]:
            np.testing.assert_array_equal(z[k], g[k])
        c = np.loadtxt(self.path("py-bm.csv"), delimiter=",")
        np.testing.assert_array_equal(c[:, :3], qpos[:, :3])
        np.testing.assert_array_equal(c[:, [6, 3, 4, 5]], qpos[:, 3:7])
        np.testing.assert_array_equal(c[:, 7:], qpos[:, 7:])
        with self.assertRaisesRegex(ValueError, "expected moreflow, gmr or beyondmimic"):
            t1.save(self.path("x.npz"), layout="amass")
        cli("retarget", "--model", self.path("flow"), "--input", self.f.clip, "--condition", "root-vel",
            "--guidance", "2", "--out", self.path("cli.pkl"))
        self.assertEqual(read(self.path("py.pkl")), read(self.path("cli.pkl")))
        cli("retarget", "--model", self.path("flow"), "--input", self.f.clip, "--condition", "root-vel",
            "--guidance", "2", "--out", self.path("cli-bm.csv"), "--layout", "beyondmimic")
        self.assertEqual(read(self.path("py-bm.csv")), read(self.path("cli-bm.csv")))
        out = self.path("export-gmr")
        cli("export", self.path("sh.mfd"), "--motions", out, "--layout", "gmr", "--split", "target")
        d = moreflow.Dataset(self.path("sh.mfd"))
        clip = d.clips("target")[0]
        with open(os.path.join(out, clip["name"] + ".pkl"), "rb") as f:
            np.testing.assert_array_equal(pickle.load(f)["dof_pos"], d.motion(clip["index"]).qpos[:, 7:])

    def test_export_motions_npz(self):
        out = self.path("export-npz")
        cli("export", self.path("sh.mfd"), "--motions", out, "--motions-npz", "--split", "target")
        d = moreflow.Dataset(self.path("sh.mfd"))
        clips = d.clips("target")
        self.assertEqual(sorted(os.listdir(out)), sorted(c["name"] + ".npz" for c in clips))
        z = np.load(os.path.join(out, clips[0]["name"] + ".npz"))
        m = d.motion(clips[0]["index"])
        np.testing.assert_array_equal(z["qpos"], m.qpos)
        self.assertEqual(z["fps"][0], m.fps)
        pos, _ = self.robot.forward_kinematics(m)
        np.testing.assert_array_equal(z["body_pos_w"], pos)  # the CLI's FK = the module's

    def test_model_file(self):
        cli("export-model", self.path("flow"), "--out", self.path("flow.mfm"))
        f = moreflow.ModelFile(self.path("flow.mfm"))
        self.assertEqual((f.character("source"), f.character("target")), ("human", "small-humanoid"))
        self.assertEqual(len(f.feature_names("target")), 111)
        r = moreflow.Retargeter(self.path("flow.mfm"))
        m = r.retarget(self.f.clip)
        self.assertEqual(m.character.name, "small-humanoid")
        self.assertTrue(np.isfinite(m.qpos).all())
        feats = self.human.encode_features(self.human.read_motion(self.f.clip, fps=f.fps))
        out = f.retarget_frames(feats[:f.window])
        self.assertEqual(out.shape, (f.window, 111))


if __name__ == "__main__":
    unittest.main()
