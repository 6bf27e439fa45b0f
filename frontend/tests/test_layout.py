"""Tests of the front end's output layout with the models' inference replaced by arrays.

Run from the repository root with only numpy and Pillow installed:

    python3 -m unittest discover -s frontend/tests

The fakes below return what the official models return (π³'s dict with its batch
dimension, SAM2's (out_obj_ids, out_mask_logits (O,1,H,W)) per frame, SAM 3D Body's
per-person dicts with the estimator's key set and shapes), and everything else is
the real code: the same ``run_pipeline`` the command line runs.
"""

from __future__ import annotations

import io
import os
import shutil
import subprocess
import sys
import tempfile
import unittest
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import numpy as np
from PIL import Image

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from meshmimic_frontend import layout  # noqa: E402
from meshmimic_frontend.errors import FrontendError  # noqa: E402
from meshmimic_frontend.pipeline import (  # noqa: E402
    PipelineConfig,
    build_import_command,
    parse_box,
    resolve_meshmimic,
    run_pipeline,
)

# video and model resolutions of the fakes
N_FRAMES, VID_H, VID_W = 4, 48, 64
PI3_H, PI3_W = 28, 42  # π³ runs at multiples of 14
N_VERTS, N_FACES = 18439, 36874

# The per-person keys of SAM3DBodyEstimator.process_one_image (inference_type "full").
SAM3D_SHAPES = {
    "bbox": (4,),
    "focal_length": (),
    "pred_keypoints_3d": (70, 3),
    "pred_keypoints_2d": (70, 2),
    "pred_vertices": (N_VERTS, 3),
    "pred_cam_t": (3,),
    "pred_pose_raw": (266,),
    "global_rot": (3,),
    "body_pose_params": (133,),
    "hand_pose_params": (108,),
    "scale_params": (28,),
    "shape_params": (45,),
    "expr_params": (72,),
    "pred_joint_coords": (127, 3),
    "pred_global_rots": (127, 3, 3),
    "mhr_model_params": (204,),
    "lhand_bbox": (4,),
    "rhand_bbox": (4,),
}


def pinhole_points(rng: np.random.Generator, n: int) -> np.ndarray:
    """Camera-frame points of a pinhole camera (f = 40 px, centre in the middle) at random
    depths 1-3 m, shape (1, n, H, W, 3): what π³'s local_points are, rays and depths."""
    v, u = np.mgrid[0:PI3_H, 0:PI3_W].astype(np.float64)
    z = 1.0 + 2.0 * rng.random((n, PI3_H, PI3_W))
    x = (u - (PI3_W - 1) / 2) / 40.0 * z
    y = (v - (PI3_H - 1) / 2) / 40.0 * z
    return np.stack([x, y, z], axis=-1)[None].astype(np.float32)


def fake_person(rng: np.random.Generator, bbox) -> dict:
    person = {}
    for key, shape in SAM3D_SHAPES.items():
        person[key] = rng.standard_normal(shape).astype(np.float32)
    person["bbox"] = np.asarray(bbox, dtype=np.float32)
    person["pred_vertices"] *= np.float32(0.3)  # a body-sized blob ...
    person["pred_cam_t"] = np.array([0.1, 0.2, 5.0], dtype=np.float32)  # ... 5 m in front of the camera
    person["focal_length"] = np.float32(812.5)
    person["lhand_bbox"] = np.array([1.0, 2.0, 3.0, 4.0])  # float64, as the estimator builds it
    person["rhand_bbox"] = np.array([5.0, 6.0, 7.0, 8.0])
    person["mask"] = None  # process_one_image without masks
    return person


class FakeInference:
    """Inference replaced by arrays of the models' documented layouts."""

    def __init__(self, seed: int = 0, people_per_frame=(2, 1, 0, 3), sam2_bool: bool = False):
        self.rng = np.random.default_rng(seed)
        self.people_per_frame = people_per_frame
        self.sam2_bool = sam2_bool
        self.calls: list[tuple] = []
        self.people: list[list[dict]] = []
        self.faces = self.rng.integers(0, N_VERTS, size=(N_FACES, 3), dtype=np.int64)  # .cpu().numpy() of a long tensor
        self.pi3_out: dict | None = None
        self.sam2_logits: dict[int, np.ndarray] = {}

    def sam3d(self, frame_paths):
        self.calls.append(("sam3d", [Path(p).name for p in frame_paths]))
        boxes = [[4, 4, 20, 30], [10, 8, 60, 46], [0, 0, 8, 8]]  # person 1 is the largest
        for i, _ in enumerate(frame_paths):
            n = self.people_per_frame[i % len(self.people_per_frame)]
            self.people.append([fake_person(self.rng, boxes[k % 3]) for k in range(n)])

        def frames():
            yield from self.people

        return self.faces, frames()

    def sam2(self, frames_dir, box, obj_id):
        self.calls.append(("sam2", Path(frames_dir).name, tuple(box), obj_id))
        n = len(os.listdir(frames_dir))
        h, w = layout.image_size(Path(frames_dir) / "00000.jpg")
        for frame_idx in range(n):
            logits = np.full((1, 1, h, w), -5.0, dtype=np.float32)  # (O,1,H,W) for out_obj_ids [obj_id]
            x0, y0 = 3 + frame_idx, 5
            logits[0, 0, y0:y0 + 10, x0:x0 + 7] = 4.0
            logits[0, 0, 0, 0] = 0.0  # exactly 0 is background (> 0.0 thresholding)
            self.sam2_logits[frame_idx] = logits
            yield frame_idx, [obj_id], (logits > 0.0) if self.sam2_bool else logits

    def pi3(self, frames_dir):
        self.calls.append(("pi3", Path(frames_dir).name))
        n = len(os.listdir(frames_dir))
        r = self.rng
        poses = np.tile(np.eye(4, dtype=np.float32), (1, n, 1, 1))
        poses[..., :3, 3] = r.standard_normal((1, n, 3))
        self.pi3_out = {
            "points": r.standard_normal((1, n, PI3_H, PI3_W, 3)).astype(np.float32),
            "local_points": pinhole_points(r, n),
            "conf": r.standard_normal((1, n, PI3_H, PI3_W, 1)).astype(np.float32),
            "camera_poses": poses,
        }
        return self.pi3_out


def fake_decode(n_frames=N_FRAMES, fps=30.0):
    """Stand-in for the ffmpeg decode: writes n JPEG frames at the video resolution."""

    def decode(video, frames_dir, fps_arg):
        frames_dir.mkdir(parents=True, exist_ok=True)
        for i in range(n_frames):
            img = np.zeros((VID_H, VID_W, 3), dtype=np.uint8)
            img[..., 0] = 40 * i
            Image.fromarray(img).save(frames_dir / f"{i:05d}.jpg", quality=95)
        return fps if fps_arg is None else fps_arg

    return decode


class Recorder:
    def __init__(self, rc=0):
        self.commands, self.rc = [], rc

    def __call__(self, cmd):
        self.commands.append(list(cmd))
        return self.rc


class TmpDirCase(unittest.TestCase):
    def setUp(self):
        self.tmp = Path(tempfile.mkdtemp(prefix="meshmimic_frontend_test_"))
        self.video = self.tmp / "video.mp4"
        self.video.write_bytes(b"not decoded by the fake decoder")
        self.bin = self.tmp / "meshmimic"
        self.bin.write_text("#!/bin/sh\nexit 0\n")
        self.bin.chmod(0o755)

    def tearDown(self):
        shutil.rmtree(self.tmp, ignore_errors=True)

    def run_fake(self, inference=None, out=None, **config):
        inference = inference or FakeInference()
        runner = Recorder()
        out = out or self.tmp / "out"
        cfg = PipelineConfig(video=self.video, out_dir=out, meshmimic=str(self.bin), **config)
        result = run_pipeline(cfg, inference, decode=fake_decode(), runner=runner, log=lambda s: None)
        return inference, runner, result, out


class PipelineLayoutTest(TmpDirCase):
    def test_files_have_exact_names(self):
        inf, _, result, out = self.run_fake()
        frames = [f"{i:05d}.jpg" for i in range(N_FRAMES)]
        self.assertEqual(sorted(os.listdir(out / "frames")), frames)
        self.assertEqual(sorted(os.listdir(out / "masks")), [f"{i:05d}.png" for i in range(N_FRAMES)])
        want_sam3d = ["faces.npy"] + [
            f"{f:06d}_{p:02d}.npz" for f in range(N_FRAMES) for p in range(inf.people_per_frame[f])
        ]
        self.assertEqual(sorted(os.listdir(out / "sam3d")), sorted(want_sam3d))
        self.assertEqual(sorted(os.listdir(out)), ["frames", "masks", "pi3.npz", "sam3d"])
        self.assertEqual(result.frame_names, frames)
        # models saw the frames in order, SAM3D first (its frame-0 detections give SAM2's box)
        self.assertEqual([c[0] for c in inf.calls], ["sam3d", "sam2", "pi3"])
        self.assertEqual(inf.calls[0][1], frames)

    def test_pi3_npz_batch_removed_float32_round_trip(self):
        inf, _, _, out = self.run_fake()
        with np.load(out / "pi3.npz", allow_pickle=False) as z:
            self.assertEqual(sorted(z.files), ["camera_poses", "conf", "local_points", "points"])
            self.assertEqual(z["points"].shape, (N_FRAMES, PI3_H, PI3_W, 3))
            self.assertEqual(z["local_points"].shape, (N_FRAMES, PI3_H, PI3_W, 3))
            self.assertEqual(z["conf"].shape, (N_FRAMES, PI3_H, PI3_W, 1))
            self.assertEqual(z["camera_poses"].shape, (N_FRAMES, 4, 4))
            for key in z.files:
                self.assertEqual(z[key].dtype, np.float32, key)
                np.testing.assert_array_equal(z[key], inf.pi3_out[key][0])

    def test_masks_are_palette_pngs_of_object_ids(self):
        inf, _, _, out = self.run_fake()
        for i in range(N_FRAMES):
            labels, palette = layout.read_index_png(out / "masks" / f"{i:05d}.png")
            self.assertEqual(labels.shape, (VID_H, VID_W))
            self.assertEqual(labels.dtype, np.uint8)
            self.assertEqual(set(np.unique(labels).tolist()), {0, 1})
            np.testing.assert_array_equal(labels == 1, inf.sam2_logits[i][0, 0] > 0.0)
            self.assertEqual(labels[0, 0], 0)  # a logit of exactly 0 is background
            self.assertEqual(palette[:15], bytes([0, 0, 0, 128, 0, 0, 0, 128, 0, 128, 128, 0, 0, 0, 128]))

    def test_boolean_masks_from_predictor_give_same_pngs(self):
        inf, _, _, out = self.run_fake(FakeInference(sam2_bool=True))
        for i in range(N_FRAMES):
            labels, _ = layout.read_index_png(out / "masks" / f"{i:05d}.png")
            np.testing.assert_array_equal(labels == 1, inf.sam2_logits[i][0, 0] > 0.0)

    def test_sam3d_npz_keys_shapes_dtypes_round_trip(self):
        inf, _, _, out = self.run_fake()
        for f, people in enumerate(inf.people):
            for p, person in enumerate(people):
                with np.load(out / "sam3d" / f"{f:06d}_{p:02d}.npz", allow_pickle=False) as z:
                    self.assertEqual(sorted(z.files), sorted(SAM3D_SHAPES))  # every key but mask
                    for key, shape in SAM3D_SHAPES.items():
                        self.assertEqual(z[key].shape, shape, key)
                        self.assertEqual(z[key].dtype, np.float32, key)
                        np.testing.assert_array_equal(z[key], np.asarray(person[key], dtype=np.float32))
                    self.assertEqual(float(z["focal_length"]), 812.5)
        faces = np.load(out / "sam3d" / "faces.npy", allow_pickle=False)
        self.assertEqual(faces.dtype, np.int32)
        self.assertEqual(faces.shape, (N_FACES, 3))
        np.testing.assert_array_equal(faces, inf.faces)

    def test_box_is_largest_frame0_detection_and_person_is_object_1(self):
        inf, _, result, _ = self.run_fake()
        sam2_call = [c for c in inf.calls if c[0] == "sam2"][0]
        self.assertEqual(sam2_call[2], (10.0, 8.0, 60.0, 46.0))
        self.assertEqual(sam2_call[3], 1)
        self.assertEqual(result.box_source, "SAM 3D Body frame 0, person 1")

    def test_person_box_overrides_detection(self):
        inf, _, result, _ = self.run_fake(person_box=(1.0, 2.0, 30.0, 40.0))
        self.assertEqual([c for c in inf.calls if c[0] == "sam2"][0][2], (1.0, 2.0, 30.0, 40.0))
        self.assertEqual(result.box_source, "--person-box")

    def test_no_person_on_frame0_without_box_is_an_error(self):
        with self.assertRaisesRegex(FrontendError, "nobody on frame 0.*--person-box"):
            self.run_fake(FakeInference(people_per_frame=(0, 1, 1, 1)))
        inf, _, _, _ = self.run_fake(FakeInference(people_per_frame=(0, 1, 1, 1)),
                                     out=self.tmp / "out2", person_box=(1, 2, 30, 40))
        self.assertEqual(inf.calls[1][2], (1, 2, 30, 40))

    def test_import_command_is_run(self):
        _, runner, result, out = self.run_fake()
        want = [str(self.bin), "import", "--video", str(out / "frames"), "--fps", "30",
                "--pi3", str(out / "pi3.npz"), "--masks", str(out / "masks"),
                "--sam3d", str(out / "sam3d"), "--person", "1", "--out", str(out / "clip")]
        self.assertEqual(runner.commands, [want])
        self.assertEqual(result.import_command, want)
        self.assertTrue(result.imported)

    def test_no_import_writes_files_but_runs_nothing(self):
        runner = Recorder()
        out = self.tmp / "out"
        cfg = PipelineConfig(video=self.video, out_dir=out, run_import=False, fps=12.5)
        result = run_pipeline(cfg, FakeInference(), decode=fake_decode(), runner=runner, log=lambda s: None)
        self.assertEqual(runner.commands, [])
        self.assertFalse(result.imported)
        self.assertTrue((out / "pi3.npz").is_file())
        self.assertEqual(result.import_command[:2], ["meshmimic", "import"])
        self.assertEqual(result.import_command[result.import_command.index("--fps") + 1], "12.5")

    def test_existing_output_refused_then_overwritten(self):
        self.run_fake()
        with self.assertRaisesRegex(FrontendError, "already holds .*--overwrite"):
            self.run_fake()
        (self.tmp / "out" / "frames" / "00099.jpg").write_bytes(b"stale")  # a longer earlier run
        (self.tmp / "out" / "sam3d" / "000099_00.npz").write_bytes(b"stale")
        self.run_fake(overwrite=True)
        self.assertEqual(len(os.listdir(self.tmp / "out" / "frames")), N_FRAMES)
        self.assertNotIn("000099_00.npz", os.listdir(self.tmp / "out" / "sam3d"))

    def test_failed_import_is_an_error(self):
        runner = Recorder(rc=3)
        cfg = PipelineConfig(video=self.video, out_dir=self.tmp / "out", meshmimic=str(self.bin))
        with self.assertRaisesRegex(FrontendError, "exit status 3"):
            run_pipeline(cfg, FakeInference(), decode=fake_decode(), runner=runner, log=lambda s: None)


class ImportCommandTest(TmpDirCase):
    def test_command_line(self):
        cmd = build_import_command("/opt/mm/meshmimic", "/data/run1", 30000 / 1001)
        self.assertEqual(cmd, [
            "/opt/mm/meshmimic", "import", "--video", "/data/run1/frames", "--fps", "29.97002997",
            "--pi3", "/data/run1/pi3.npz", "--masks", "/data/run1/masks", "--sam3d", "/data/run1/sam3d",
            "--person", "1", "--out", "/data/run1/clip",
        ])

    def test_missing_binary_is_a_clear_error_before_inference(self):
        inf = FakeInference()
        old = os.environ.get("PATH", "")
        os.environ["PATH"] = str(self.tmp / "empty")
        try:
            with self.assertRaisesRegex(FrontendError, "meshmimic binary is not on PATH.*--meshmimic.*--no-import"):
                run_pipeline(PipelineConfig(video=self.video, out_dir=self.tmp / "o"), inf,
                             decode=fake_decode(), runner=Recorder(), log=lambda s: None)
        finally:
            os.environ["PATH"] = old
        self.assertEqual(inf.calls, [])  # failed before any model ran
        with self.assertRaisesRegex(FrontendError, "--meshmimic .*nope: no such file"):
            resolve_meshmimic(str(self.tmp / "nope"))
        self.assertEqual(resolve_meshmimic(str(self.bin)), str(self.bin))

    def test_parse_box(self):
        self.assertEqual(parse_box("1,2.5, 30,40"), (1.0, 2.5, 30.0, 40.0))
        for bad in ("1,2,3", "a,b,c,d", "10,2,5,40"):
            with self.assertRaises(FrontendError):
                parse_box(bad)

    def test_cli_help_and_bad_box_need_no_torch(self):
        from meshmimic_frontend import cli
        with redirect_stdout(io.StringIO()) as out, self.assertRaises(SystemExit) as e:
            cli.main(["--help"])
        self.assertEqual(e.exception.code, 0)
        self.assertIn("--person-box", out.getvalue())
        with redirect_stderr(io.StringIO()) as err, self.assertRaises(SystemExit) as e:
            cli.main([str(self.video), "--out", str(self.tmp / "o"), "--person-box", "1,2,3"])
        self.assertEqual(e.exception.code, 2)
        self.assertIn("four numbers", err.getvalue())
        self.assertNotIn("torch", sys.modules)


class LayoutWriterTest(TmpDirCase):
    def test_palette_is_davis(self):
        pal = layout.PALETTE
        self.assertEqual(len(pal), 768)
        colour = lambda i: tuple(pal[3 * i:3 * i + 3])  # noqa: E731
        self.assertEqual([colour(i) for i in range(9)], [
            (0, 0, 0), (128, 0, 0), (0, 128, 0), (128, 128, 0), (0, 0, 128),
            (128, 0, 128), (0, 128, 128), (128, 128, 128), (64, 0, 0)])
        self.assertEqual(colour(255), (224, 224, 192))

    def test_multi_object_labels_smaller_id_wins(self):
        h, w = 6, 8
        logits = np.full((3, 1, h, w), -1.0, dtype=np.float32)
        logits[0, 0, :, :4] = 1.0  # object 2: left half
        logits[1, 0, :3, :] = 1.0  # object 1: top half (overlaps object 2 top-left)
        logits[2, 0, 5, 7] = 1.0  # object 7: one pixel
        labels = layout.labels_from_output([2, 1, 7], logits, h, w)
        self.assertEqual(labels[0, 0], 1)
        self.assertEqual(labels[4, 0], 2)
        self.assertEqual(labels[0, 7], 1)
        self.assertEqual(labels[5, 7], 7)
        self.assertEqual(labels[4, 6], 0)
        path = self.tmp / "00000.png"
        layout.write_index_png(path, labels)
        with Image.open(path) as im:
            self.assertEqual(im.mode, "P")
        back, _ = layout.read_index_png(path)
        np.testing.assert_array_equal(back, labels)

    def test_write_masks_errors(self):
        names = ["00000.jpg", "00001.jpg"]
        m = np.zeros((1, 1, 4, 4), dtype=bool)
        with self.assertRaisesRegex(FrontendError, r"no masks for 1 of 2 frames \(first: 00001.jpg\)"):
            layout.write_masks(self.tmp / "m", names, [(0, [1], m)], 4, 4)
        with self.assertRaisesRegex(FrontendError, "video resolution 5x4"):
            layout.write_masks(self.tmp / "m", names, [(0, [1], m)], 5, 4)
        with self.assertRaisesRegex(FrontendError, r"\(O,1,H,W\) with O = 2"):
            layout.labels_from_output([1, 2], m, 4, 4)
        with self.assertRaisesRegex(FrontendError, "object id 300"):
            layout.labels_from_output([300], m, 4, 4)
        with self.assertRaisesRegex(FrontendError, "came twice"):
            layout.write_masks(self.tmp / "m", names, [(0, [1], m), (0, [1], m)], 4, 4)

    def test_write_pi3_errors(self):
        good = {
            "points": np.zeros((1, 2, 14, 28, 3), np.float32),
            "local_points": np.zeros((1, 2, 14, 28, 3), np.float32),
            "conf": np.zeros((1, 2, 14, 28, 1), np.float32),
            "camera_poses": np.zeros((1, 2, 4, 4), np.float32),
        }
        layout.write_pi3(self.tmp, dict(good, extra=np.zeros(3)), num_frames=2)
        with np.load(self.tmp / "pi3.npz") as z:
            self.assertNotIn("extra", z.files)
        no_batch = dict(good, points=good["points"][0])
        with self.assertRaisesRegex(FrontendError, r"'points': expected shape \(1,N,H,W,3\).*found \(2, 14, 28, 3\)"):
            layout.write_pi3(self.tmp, no_batch)
        with self.assertRaisesRegex(FrontendError, "'conf' is missing"):
            layout.write_pi3(self.tmp, {k: v for k, v in good.items() if k != "conf"})
        with self.assertRaisesRegex(FrontendError, "dimension W is 14 but an earlier key had 28"):
            layout.write_pi3(self.tmp, dict(good, conf=np.zeros((1, 2, 14, 14, 1), np.float32)))
        with self.assertRaisesRegex(FrontendError, "expected 3 frames .* found 2"):
            layout.write_pi3(self.tmp, good, num_frames=3)

    def test_write_sam3d_errors(self):
        rng = np.random.default_rng(1)
        person = fake_person(rng, [0, 0, 5, 5])
        missing = {k: v for k, v in person.items() if k != "pred_cam_t"}
        with self.assertRaisesRegex(FrontendError, "frame 3, person 0 .*'pred_cam_t' is missing"):
            layout.write_sam3d(self.tmp, 3, [missing])
        bad = dict(person, pred_vertices=np.zeros((10, 2), np.float32))
        with self.assertRaisesRegex(FrontendError, r"'pred_vertices' should have shape \(n,3\), found \(10, 2\)"):
            layout.write_sam3d(self.tmp, 3, [bad])
        with self.assertRaisesRegex(FrontendError, "not numeric"):
            layout.write_sam3d(self.tmp, 3, [dict(person, note="text")])
        with_mask = dict(person, mask=np.ones((VID_H, VID_W, 1), np.uint8))
        (path,) = layout.write_sam3d(self.tmp, 3, [with_mask])
        self.assertEqual(path.name, "000003_00.npz")
        with np.load(path) as z:
            self.assertNotIn("mask", z.files)
        with self.assertRaisesRegex(FrontendError, r"expected shape \(F,3\)"):
            layout.write_faces(self.tmp, np.zeros((4, 4), np.int64))
        with self.assertRaisesRegex(FrontendError, "person index 100"):
            layout.sam3d_name(0, 100)

    def test_list_frames_rejects_gaps_and_strangers(self):
        d = self.tmp / "frames"
        d.mkdir()
        for n in ("00000.jpg", "00002.jpg"):
            (d / n).write_bytes(b"")
        with self.assertRaisesRegex(FrontendError, "expected 00001.jpg at position 1, found 00002.jpg"):
            layout.list_frames(d)
        (d / "notes.txt").write_text("x")
        with self.assertRaisesRegex(FrontendError, "unexpected file 'notes.txt'"):
            layout.list_frames(d)


@unittest.skipUnless(shutil.which("ffmpeg") and shutil.which("ffprobe"), "ffmpeg/ffprobe not on PATH")
class FfmpegDecodeTest(TmpDirCase):
    def make_video(self, rate="10", seconds=1):
        video = self.tmp / "test.mp4"
        subprocess.run(
            ["ffmpeg", "-nostdin", "-loglevel", "error", "-y", "-f", "lavfi",
             "-i", f"testsrc=size=64x48:rate={rate}:duration={seconds}", "-pix_fmt", "yuv420p", str(video)],
            check=True)
        return video

    def test_decode_native_rate_and_resampled(self):
        from meshmimic_frontend.video import decode_video
        video = self.make_video()
        fps = decode_video(video, self.tmp / "f1", None)
        self.assertEqual(fps, 10.0)
        self.assertEqual(sorted(os.listdir(self.tmp / "f1")), [f"{i:05d}.jpg" for i in range(10)])
        self.assertEqual(layout.image_size(self.tmp / "f1" / "00000.jpg"), (48, 64))
        fps = decode_video(video, self.tmp / "f2", 5.0)
        self.assertEqual(fps, 5.0)
        self.assertEqual(len(os.listdir(self.tmp / "f2")), 5)

    def test_ntsc_rate_probed_exactly(self):
        from meshmimic_frontend.video import probe_fps
        from fractions import Fraction
        self.assertEqual(probe_fps(self.make_video(rate="30000/1001")), Fraction(30000, 1001))

    def test_pipeline_with_real_decode(self):
        video = self.make_video()
        cfg = PipelineConfig(video=video, out_dir=self.tmp / "out", run_import=False)
        result = run_pipeline(cfg, FakeInference(), runner=Recorder(), log=lambda s: None)
        self.assertEqual(len(result.frame_names), 10)
        self.assertEqual(len(os.listdir(self.tmp / "out" / "masks")), 10)
        labels, _ = layout.read_index_png(self.tmp / "out" / "masks" / "00000.png")
        self.assertEqual(labels.shape, (48, 64))


@unittest.skipUnless(os.environ.get("MESHMIMIC_BIN"), "MESHMIMIC_BIN is not set (path of the meshmimic binary)")
class RealImportTest(TmpDirCase):
    def test_meshmimic_imports_fake_output(self):
        """The Rust importer reads what the front end writes (fake inference, real files)."""
        out = self.tmp / "out"
        cfg = PipelineConfig(video=self.video, out_dir=out, meshmimic=os.environ["MESHMIMIC_BIN"])
        result = run_pipeline(
            cfg, FakeInference(), decode=fake_decode(),
            runner=lambda cmd: subprocess.run(cmd).returncode, log=lambda s: None)
        self.assertTrue(result.imported)
        self.assertTrue((out / "clip").exists())


if __name__ == "__main__":
    unittest.main()
