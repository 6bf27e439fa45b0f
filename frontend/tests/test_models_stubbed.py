"""``models.ModelInference`` run against stand-in modules with the official signatures.

No GPU and no torch here: ``torch``, ``sam2.build_sam``, ``pi3.*``, ``sam_3d_body`` and
SAM 3D Body's ``tools.*`` are replaced (in ``sys.modules``, restored afterwards) by
small modules whose functions take exactly the parameters of the official ones
(read from facebookresearch/sam2 @2b90b9f, yyfz/Pi3 @9fa3ddb,
facebookresearch/sam-3d-body @b5c765a). A wrong keyword or a wrong call order in
models.py fails here with a TypeError / assertion; what the real models compute
is of course not tested.
"""

from __future__ import annotations

import contextlib
import shutil
import sys
import tempfile
import types
import unittest
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from meshmimic_frontend import layout  # noqa: E402
from meshmimic_frontend.errors import FrontendError  # noqa: E402
from meshmimic_frontend.models import ModelInference, ModelOptions  # noqa: E402
from meshmimic_frontend.pipeline import PipelineConfig, run_pipeline  # noqa: E402
from test_layout import N_FRAMES, VID_H, VID_W, fake_decode, fake_person  # noqa: E402

STUBBED = ["torch", "sam2", "sam2.build_sam", "pi3", "pi3.models", "pi3.models.pi3", "pi3.utils",
           "pi3.utils.basic", "safetensors", "safetensors.torch", "sam_3d_body", "tools",
           "tools.build_detector", "tools.build_fov_estimator", "detectron2", "moge", "sam3"]


class Tensor:
    """Just enough of a torch tensor for models.py, over a numpy array."""

    def __init__(self, a):
        self.a = np.asarray(a)

    def float(self):
        return Tensor(self.a.astype(np.float32))

    def cpu(self):
        return self

    def numpy(self):
        return self.a

    def to(self, *args, **kwargs):
        return self

    def numel(self):
        return self.a.size

    def __getitem__(self, index):
        return Tensor(self.a[index])

    def __gt__(self, other):
        return Tensor(self.a > other)


def make_stubs(log: list):
    m = {name: types.ModuleType(name) for name in STUBBED}

    # ---- torch
    torch = m["torch"]

    class device:
        def __init__(self, spec):
            self.type = str(spec).split(":")[0]

    torch.device = device
    torch.float32, torch.float16, torch.bfloat16 = "float32", "float16", "bfloat16"
    torch.cuda = types.SimpleNamespace(
        is_available=lambda: True, empty_cache=lambda: None, get_device_capability=lambda d=None: (9, 0))
    torch.autocast = lambda device_type, dtype=None, enabled=True, cache_enabled=None: contextlib.nullcontext()
    torch.amp = types.SimpleNamespace(
        autocast=lambda device_type, dtype=None, enabled=True, cache_enabled=None: contextlib.nullcontext())
    torch.inference_mode = lambda mode=True: contextlib.nullcontext()
    torch.no_grad = contextlib.nullcontext
    torch.tensor = lambda data, dtype=None, device=None: Tensor(np.asarray(data, dtype=np.float32))
    torch.is_tensor = lambda x: isinstance(x, Tensor)

    # ---- sam2.build_sam (sam2/build_sam.py, sam2/sam2_video_predictor.py)
    class Predictor:
        def init_state(self, video_path, offload_video_to_cpu=False, offload_state_to_cpu=False,
                       async_loading_frames=False):
            names = sorted(p.name for p in Path(video_path).iterdir())
            log.append(("sam2.init_state", Path(video_path).name, len(names)))
            return {"num_frames": len(names), "obj_ids": []}

        def add_new_points_or_box(self, inference_state, frame_idx, obj_id, points=None, labels=None,
                                  clear_old_points=True, normalize_coords=True, box=None):
            log.append(("sam2.add_new_points_or_box", frame_idx, obj_id, tuple(box.a.tolist())))
            inference_state["obj_ids"].append(obj_id)

        def propagate_in_video(self, inference_state, start_frame_idx=None, max_frame_num_to_track=None,
                               reverse=False):
            log.append(("sam2.propagate_in_video",))
            for i in range(inference_state["num_frames"]):
                logits = np.full((1, 1, VID_H, VID_W), -3.0, np.float32)
                logits[0, 0, 10:20, 5 + i:15 + i] = 2.0
                yield i, list(inference_state["obj_ids"]), Tensor(logits)

    def build_sam2_video_predictor(config_file, ckpt_path=None, device="cuda", mode="eval",
                                   hydra_overrides_extra=[], apply_postprocessing=True, vos_optimized=False,
                                   **kwargs):
        log.append(("sam2.build", config_file, Path(ckpt_path).name))
        return Predictor()

    def build_sam2_video_predictor_hf(model_id, **kwargs):
        log.append(("sam2.build_hf", model_id))
        return Predictor()

    m["sam2.build_sam"].build_sam2_video_predictor = build_sam2_video_predictor
    m["sam2.build_sam"].build_sam2_video_predictor_hf = build_sam2_video_predictor_hf

    # ---- pi3 (pi3/models/pi3.py, pi3/utils/basic.py)
    class Pi3:
        def __init__(self, pos_type="rope100", decoder_size="large"):
            pass

        @classmethod
        def from_pretrained(cls, pretrained_model_name_or_path, **kwargs):
            log.append(("pi3.from_pretrained", pretrained_model_name_or_path))
            return cls()

        def load_state_dict(self, state_dict, strict=True, assign=False):
            log.append(("pi3.load_state_dict", sorted(state_dict)))

        def to(self, *args, **kwargs):
            return self

        def eval(self):
            return self

        def __call__(self, imgs):
            b, n, _, h, w = imgs.a.shape
            log.append(("pi3.forward", imgs.a.shape))
            rng = np.random.default_rng(0)
            return {
                "points": Tensor(rng.standard_normal((b, n, h, w, 3))),  # float64: .float() must cast
                "local_points": Tensor(rng.standard_normal((b, n, h, w, 3))),
                "conf": Tensor(rng.standard_normal((b, n, h, w, 1))),
                "camera_poses": Tensor(np.tile(np.eye(4), (b, n, 1, 1))),
            }

    def load_images_as_tensor(path="data/truck", interval=1, PIXEL_LIMIT=255000, verbose=True):
        n = len(list(Path(path).iterdir()))
        log.append(("pi3.load_images_as_tensor", Path(path).name, interval))
        return Tensor(np.zeros((n, 3, 28, 42), np.float32))

    m["pi3.models.pi3"].Pi3 = Pi3
    m["pi3.utils.basic"].load_images_as_tensor = load_images_as_tensor
    m["safetensors.torch"].load_file = lambda filename, device="cpu": {"w": np.zeros(1)}

    # ---- sam_3d_body (sam_3d_body/build_models.py, sam_3d_body_estimator.py, tools/*.py)
    def load_sam_3d_body(checkpoint_path="", device="cuda", mhr_path=""):
        log.append(("sam3d.load", Path(checkpoint_path).name, Path(mhr_path).name))
        return "model", "cfg"

    def load_sam_3d_body_hf(repo_id, **kwargs):
        log.append(("sam3d.load_hf", repo_id))
        return "model", "cfg"

    class SAM3DBodyEstimator:
        def __init__(self, sam_3d_body_model, model_cfg, human_detector=None, human_segmentor=None,
                     fov_estimator=None):
            log.append(("sam3d.estimator", type(human_detector).__name__, human_segmentor,
                        type(fov_estimator).__name__))
            self.faces = np.array([[0, 1, 2], [2, 1, 3]], dtype=np.int64)
            self.rng = np.random.default_rng(2)

        def process_one_image(self, img, bboxes=None, masks=None, cam_int=None, det_cat_id=0, bbox_thr=0.5,
                              nms_thr=0.3, use_mask=False, inference_type="full"):
            assert isinstance(img, str), "pass the frame's path"
            log.append(("sam3d.process_one_image", Path(img).name, bbox_thr, use_mask))
            return [fake_person(self.rng, [5, 6, 40, 44])]

    class HumanDetector:
        def __init__(self, name="vitdet", device="cuda", **kwargs):
            log.append(("sam3d.detector", name, sorted(kwargs)))

    class FOVEstimator:
        def __init__(self, name="moge2", device="cuda", **kwargs):
            log.append(("sam3d.fov", name, sorted(kwargs)))

    m["sam_3d_body"].load_sam_3d_body = load_sam_3d_body
    m["sam_3d_body"].load_sam_3d_body_hf = load_sam_3d_body_hf
    m["sam_3d_body"].SAM3DBodyEstimator = SAM3DBodyEstimator
    m["tools.build_detector"].HumanDetector = HumanDetector
    m["tools.build_fov_estimator"].FOVEstimator = FOVEstimator
    return m


class StubbedModelsTest(unittest.TestCase):
    def setUp(self):
        self.saved = {name: sys.modules.get(name) for name in STUBBED}
        self.log: list = []
        sys.modules.update(make_stubs(self.log))
        self.tmp = Path(tempfile.mkdtemp(prefix="meshmimic_frontend_stub_"))
        self.video = self.tmp / "v.mp4"
        self.video.write_bytes(b"")

    def tearDown(self):
        for name, module in self.saved.items():
            if module is None:
                sys.modules.pop(name, None)
            else:
                sys.modules[name] = module
        shutil.rmtree(self.tmp, ignore_errors=True)

    def run_models(self, options: ModelOptions):
        cfg = PipelineConfig(video=self.video, out_dir=self.tmp / "out", run_import=False)
        return run_pipeline(cfg, ModelInference(options), decode=fake_decode(), log=lambda s: None)

    def test_default_hf_models_and_call_order(self):
        self.run_models(ModelOptions())
        names = [entry[0] for entry in self.log]
        self.assertEqual(names[:4], ["sam3d.load_hf", "sam3d.detector", "sam3d.fov", "sam3d.estimator"])
        self.assertIn(("sam3d.load_hf", "facebook/sam-3d-body-dinov3"), self.log)
        self.assertIn(("sam3d.detector", "vitdet", ["path"]), self.log)
        self.assertIn(("sam3d.estimator", "HumanDetector", None, "FOVEstimator"), self.log)
        calls = [e for e in self.log if e[0] == "sam3d.process_one_image"]
        self.assertEqual(calls, [("sam3d.process_one_image", f"{i:05d}.jpg", 0.8, False) for i in range(N_FRAMES)])
        self.assertIn(("sam2.build_hf", "facebook/sam2.1-hiera-large"), self.log)
        self.assertIn(("sam2.add_new_points_or_box", 0, 1, (5.0, 6.0, 40.0, 44.0)), self.log)
        self.assertIn(("pi3.from_pretrained", "yyfz233/Pi3"), self.log)
        self.assertIn(("pi3.load_images_as_tensor", "frames", 1), self.log)
        self.assertIn(("pi3.forward", (1, N_FRAMES, 3, 28, 42)), self.log)

        out = self.tmp / "out"
        with np.load(out / "pi3.npz") as z:
            self.assertEqual(z["points"].dtype, np.float32)
            self.assertEqual(z["points"].shape, (N_FRAMES, 28, 42, 3))
        labels, _ = layout.read_index_png(out / "masks" / "00002.png")
        self.assertEqual(labels[15, 8], 1)
        self.assertEqual(labels[0, 0], 0)
        self.assertEqual(np.load(out / "sam3d" / "faces.npy").dtype, np.int32)
        self.assertEqual(len(list((out / "sam3d").glob("*_00.npz"))), N_FRAMES)

    def test_local_checkpoints(self):
        ck = self.tmp / "ck"
        (ck / "sam3d" / "assets").mkdir(parents=True)
        for p in ("pi3.safetensors", "sam2.1_hiera_large.pt", "sam3d/model.ckpt", "sam3d/model_config.yaml",
                  "sam3d/assets/mhr_model.pt"):
            (ck / p).write_bytes(b"")
        self.run_models(ModelOptions(
            pi3_ckpt=str(ck / "pi3.safetensors"), sam2_ckpt=str(ck / "sam2.1_hiera_large.pt"),
            sam3d_ckpt=str(ck / "sam3d" / "model.ckpt"), sam3d_fov="none", sam3d_detector="sam3"))
        self.assertIn(("sam3d.load", "model.ckpt", "mhr_model.pt"), self.log)
        self.assertIn(("sam3d.detector", "sam3", ["path"]), self.log)
        self.assertNotIn("sam3d.fov", [e[0] for e in self.log])
        self.assertIn(("sam2.build", "configs/sam2.1/sam2.1_hiera_l.yaml", "sam2.1_hiera_large.pt"), self.log)
        self.assertIn(("pi3.load_state_dict", ["w"]), self.log)

    def test_missing_checkpoint_named_before_any_work(self):
        with self.assertRaisesRegex(FrontendError, r"--sam2-ckpt: no file at .*nope\.pt; download it from https://dl"):
            self.run_models(ModelOptions(sam2_ckpt=str(self.tmp / "nope.pt")))
        self.assertEqual(self.log, [])
        self.assertFalse((self.tmp / "out").exists())

    def test_sam3d_needs_cuda(self):
        with self.assertRaisesRegex(FrontendError, "--device must be a CUDA device"):
            self.run_models(ModelOptions(device="cpu"))

    def test_missing_detector_package_is_named(self):
        sys.modules["detectron2"] = None
        with self.assertRaisesRegex(FrontendError, "vitdet: cannot import 'detectron2'.*--no-build-isolation"):
            self.run_models(ModelOptions())
        self.assertEqual(self.log, [])

    def test_missing_package_is_named(self):
        sys.modules["pi3.models.pi3"] = None  # makes `import pi3.models.pi3` raise ImportError
        with self.assertRaisesRegex(FrontendError, r"π³: cannot import 'pi3.models.pi3'.*git clone https://github.com/yyfz/Pi3"):
            self.run_models(ModelOptions())


if __name__ == "__main__":
    unittest.main()
