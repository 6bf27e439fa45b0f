"""The real models: SAM 3D Body, SAM2 (video predictor, sam2.1 hiera large) and π³.

Nothing here is imported until inference runs: torch and the three official
repositories are imported inside the methods, and a missing package or
checkpoint raises :class:`FrontendError` naming it and saying how to get it.
Each method loads its model, runs it, and frees it again, so the three never sit
in GPU memory together.

The calls follow the official entry points:

* SAM 3D Body (github.com/facebookresearch/sam-3d-body): ``load_sam_3d_body`` /
  ``load_sam_3d_body_hf``, ``tools.build_detector.HumanDetector``,
  ``tools.build_fov_estimator.FOVEstimator``, ``SAM3DBodyEstimator.process_one_image``
  (as in its ``demo.py``).
* SAM2 (github.com/facebookresearch/sam2): ``build_sam2_video_predictor`` with
  ``configs/sam2.1/sam2.1_hiera_l.yaml`` + ``sam2.1_hiera_large.pt`` (or
  ``build_sam2_video_predictor_hf("facebook/sam2.1-hiera-large")``), then
  ``init_state``, ``add_new_points_or_box(box=...)``, ``propagate_in_video`` under
  ``torch.inference_mode()`` and bfloat16 autocast (as in ``tools/vos_inference.py``).
* π³ (github.com/yyfz/Pi3): ``Pi3.from_pretrained("yyfz233/Pi3")`` or a local
  ``model.safetensors``, ``pi3.utils.basic.load_images_as_tensor``, and the forward
  pass under ``torch.no_grad()`` and bf16/fp16 autocast (as in its ``example.py``).
"""

from __future__ import annotations

import contextlib
import gc
import importlib
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator, Sequence

from .errors import FrontendError

PI3_HF_REPO = "yyfz233/Pi3"
PI3_CKPT_URL = "https://huggingface.co/yyfz233/Pi3/resolve/main/model.safetensors"
SAM2_HF_MODEL = "facebook/sam2.1-hiera-large"
SAM2_CONFIG = "configs/sam2.1/sam2.1_hiera_l.yaml"
SAM2_CKPT_URL = "https://dl.fbaipublicfiles.com/segment_anything_2/092824/sam2.1_hiera_large.pt"
SAM3D_HF_REPO = "facebook/sam-3d-body-dinov3"

_HINTS = {
    "torch": "install PyTorch (>= 2.5.1 with CUDA) following https://pytorch.org/get-started/locally/",
    "pi3": (
        "install π³: git clone https://github.com/yyfz/Pi3 && pip install -e Pi3 "
        "&& pip install opencv-python plyfile huggingface_hub safetensors"
    ),
    "sam2": "install SAM2: git clone https://github.com/facebookresearch/sam2 && pip install -e sam2",
    "detectron2": (
        "SAM 3D Body's ViTDet detector needs detectron2: "
        "pip install 'git+https://github.com/facebookresearch/detectron2.git@a1ce2f9' --no-build-isolation --no-deps"
    ),
    "moge": "SAM 3D Body's FOV estimator needs MoGe: pip install git+https://github.com/microsoft/MoGe.git "
            "(or pass --sam3d-fov none)",
    "sam3": "the sam3 detector needs SAM3: git clone https://github.com/facebookresearch/sam3 && pip install -e sam3 "
            "(or use --sam3d-detector vitdet)",
    "sam_3d_body": (
        "SAM 3D Body is not pip-installable: git clone https://github.com/facebookresearch/sam-3d-body, "
        "install the dependencies of its INSTALL.md, and pass --sam3d-repo PATH_TO_THE_CLONE "
        "(or set SAM3D_BODY_REPO)"
    ),
}


def _import(module: str, package: str, purpose: str):
    """Import ``module``; on failure say which package is missing and how to get it."""
    try:
        return importlib.import_module(module)
    except ImportError as e:
        raise FrontendError(
            f"{purpose}: cannot import {module!r} ({type(e).__name__}: {e}). {_HINTS.get(package, '')}".rstrip()
        ) from e


def _need_file(path: str | os.PathLike, option: str, how: str) -> str:
    if not Path(path).is_file():
        raise FrontendError(f"{option}: no file at {path}; {how}")
    return str(path)


@dataclass
class ModelOptions:
    """Where the checkpoints are and how to run the models (the CLI's model options)."""

    device: str = "cuda"
    #: local π³ ``model.safetensors``; None: ``Pi3.from_pretrained("yyfz233/Pi3")`` (Hugging Face download)
    pi3_ckpt: str | None = None
    #: local ``sam2.1_hiera_large.pt``; None: Hugging Face ``facebook/sam2.1-hiera-large``
    sam2_ckpt: str | None = None
    sam2_config: str = SAM2_CONFIG
    #: clone of github.com/facebookresearch/sam-3d-body (put on sys.path); None: SAM3D_BODY_REPO or importable already
    sam3d_repo: str | None = None
    #: local ``model.ckpt`` (with ``model_config.yaml`` beside it); None: Hugging Face ``facebook/sam-3d-body-dinov3``
    sam3d_ckpt: str | None = None
    #: ``mhr_model.pt``; None: ``<folder of sam3d_ckpt>/assets/mhr_model.pt``
    sam3d_mhr: str | None = None
    sam3d_detector: str = "vitdet"  #: "vitdet" or "sam3", as in SAM 3D Body's demo.py
    sam3d_detector_path: str = ""  #: folder holding model_final_f05665.pkl; "": the official download URL
    sam3d_fov: str = "moge2"  #: "moge2" or "none" (the estimator's default FOV)
    sam3d_fov_path: str = ""  #: MoGe-2 model id or folder; "": Ruicheng/moge-2-vitl-normal
    sam3d_bbox_thresh: float = 0.8  #: demo.py's default --bbox_thresh


class ModelInference:
    """:class:`meshmimic_frontend.pipeline.Inference` backed by the official models."""

    def __init__(self, options: ModelOptions | None = None):
        self.options = options or ModelOptions()

    # -------------------------------------------------------------- shared

    def _torch(self, purpose: str):
        torch = _import("torch", "torch", purpose)
        device = torch.device(self.options.device)
        if device.type == "cuda" and not torch.cuda.is_available():
            raise FrontendError(f"{purpose}: --device {self.options.device} asked for CUDA, but torch sees no CUDA GPU")
        return torch, device

    @staticmethod
    def _free(torch) -> None:
        gc.collect()
        if torch.cuda.is_available():
            torch.cuda.empty_cache()

    def preflight(self) -> None:
        """Check, before any work, that torch, the three repositories and the given
        checkpoint files are there, so a missing piece does not surface hours in."""
        o = self.options
        _, device = self._torch("preflight")
        self._sam3d_needs_cuda(device)
        self._sam3d_on_path()
        modules = [
            ("sam_3d_body", "sam_3d_body", "SAM 3D Body"),
            ("tools.build_detector", "sam_3d_body", "SAM 3D Body detector"),
            {"vitdet": ("detectron2", "detectron2", "SAM 3D Body detector vitdet"),
             "sam3": ("sam3", "sam3", "SAM 3D Body detector sam3")}[o.sam3d_detector],
            ("sam2.build_sam", "sam2", "SAM2"),
            ("pi3.models.pi3", "pi3", "π³"),
            ("pi3.utils.basic", "pi3", "π³"),
        ]
        if o.sam3d_fov == "moge2":
            modules.append(("moge", "moge", "SAM 3D Body FOV estimator moge2"))
        for module, package, purpose in modules:
            _import(module, package, purpose)
        if o.pi3_ckpt:
            _need_file(o.pi3_ckpt, "--pi3-ckpt", f"download it from {PI3_CKPT_URL}")
        if o.sam2_ckpt:
            _need_file(o.sam2_ckpt, "--sam2-ckpt", f"download it from {SAM2_CKPT_URL}")
        if o.sam3d_ckpt:
            _need_file(o.sam3d_ckpt, "--sam3d-ckpt",
                       f"download it with `hf download {SAM3D_HF_REPO} --local-dir checkpoints/sam-3d-body-dinov3`")

    # --------------------------------------------------------- SAM 3D Body

    def _sam3d_on_path(self) -> None:
        """Put the SAM 3D Body clone (--sam3d-repo / $SAM3D_BODY_REPO) first on sys.path:
        the repository has no installer, and its ``tools`` package sits at its root."""
        repo = self.options.sam3d_repo or os.environ.get("SAM3D_BODY_REPO")
        if not repo:
            return
        if not (Path(repo) / "sam_3d_body").is_dir() or not (Path(repo) / "tools" / "build_detector.py").is_file():
            raise FrontendError(
                f"--sam3d-repo {repo}: expected a clone of github.com/facebookresearch/sam-3d-body "
                "(with sam_3d_body/ and tools/build_detector.py in it)"
            )
        repo = str(Path(repo).resolve())
        if repo not in sys.path:
            sys.path.insert(0, repo)

    def _sam3d_needs_cuda(self, device) -> None:
        if device.type != "cuda":
            raise FrontendError(
                "SAM 3D Body: its estimator moves every batch to 'cuda' (sam_3d_body_estimator.py), "
                f"so --device must be a CUDA device, got {self.options.device!r}"
            )

    def _sam3d_estimator(self, torch, device):
        o = self.options
        purpose = "SAM 3D Body"
        self._sam3d_needs_cuda(device)
        self._sam3d_on_path()
        sam3d = _import("sam_3d_body", "sam_3d_body", purpose)
        build_detector = _import("tools.build_detector", "sam_3d_body", purpose + " detector")

        if o.sam3d_ckpt:
            ckpt = _need_file(o.sam3d_ckpt, "--sam3d-ckpt",
                              f"download it with `hf download {SAM3D_HF_REPO} --local-dir checkpoints/sam-3d-body-dinov3`")
            folder = Path(ckpt).parent
            if not (folder / "model_config.yaml").is_file() and not (folder.parent / "model_config.yaml").is_file():
                raise FrontendError(
                    f"--sam3d-ckpt {ckpt}: load_sam_3d_body expects model_config.yaml beside the checkpoint "
                    f"or one folder up; found neither {folder / 'model_config.yaml'} nor {folder.parent / 'model_config.yaml'}"
                )
            mhr = o.sam3d_mhr or str(folder / "assets" / "mhr_model.pt")
            _need_file(mhr, "--sam3d-mhr", f"it comes with the checkpoint ({SAM3D_HF_REPO}: assets/mhr_model.pt)")
            model, model_cfg = sam3d.load_sam_3d_body(ckpt, device=device, mhr_path=mhr)
        else:
            try:
                model, model_cfg = sam3d.load_sam_3d_body_hf(SAM3D_HF_REPO)
            except Exception as e:  # most often the gated download: no access, no login, no network
                raise FrontendError(
                    f"SAM 3D Body: load_sam_3d_body_hf({SAM3D_HF_REPO!r}) failed ({type(e).__name__}: {e}). "
                    f"If the download was refused: request access at https://huggingface.co/{SAM3D_HF_REPO} and "
                    "log in with `hf auth login`, or download it and pass --sam3d-ckpt .../model.ckpt"
                ) from e

        detector = build_detector.HumanDetector(
            name=o.sam3d_detector, device=device, path=o.sam3d_detector_path
        )
        fov = None
        if o.sam3d_fov != "none":
            build_fov = _import("tools.build_fov_estimator", "sam_3d_body", purpose + " FOV estimator")
            try:
                fov = build_fov.FOVEstimator(name=o.sam3d_fov, device=device, path=o.sam3d_fov_path)
            except ImportError as e:
                raise FrontendError(
                    f"SAM 3D Body FOV estimator {o.sam3d_fov!r}: cannot import MoGe ({e}); "
                    "pip install git+https://github.com/microsoft/MoGe.git, or pass --sam3d-fov none"
                ) from e
        return sam3d.SAM3DBodyEstimator(
            sam_3d_body_model=model, model_cfg=model_cfg,
            human_detector=detector, human_segmentor=None, fov_estimator=fov,
        )

    def sam3d(self, frame_paths: Sequence[Path]):
        torch, device = self._torch("SAM 3D Body")
        estimator = self._sam3d_estimator(torch, device)
        faces = estimator.faces
        thresh = self.options.sam3d_bbox_thresh

        def people() -> Iterator[list]:
            nonlocal estimator
            try:
                for path in frame_paths:
                    # a path (not an array): the estimator reads it as BGR and converts itself
                    yield estimator.process_one_image(str(path), bbox_thr=thresh, use_mask=False)
            finally:
                estimator = None
                self._free(torch)

        return faces, people()

    # ---------------------------------------------------------------- SAM2

    def sam2(self, frames_dir: Path, box, obj_id: int):
        o = self.options
        torch, device = self._torch("SAM2")
        build_sam = _import("sam2.build_sam", "sam2", "SAM2")
        if o.sam2_ckpt:
            ckpt = _need_file(o.sam2_ckpt, "--sam2-ckpt", f"download it from {SAM2_CKPT_URL}")
            predictor = build_sam.build_sam2_video_predictor(o.sam2_config, ckpt, device=device)
        else:
            predictor = build_sam.build_sam2_video_predictor_hf(SAM2_HF_MODEL, device=device)

        def frames():
            nonlocal predictor
            autocast = (
                torch.autocast(device_type="cuda", dtype=torch.bfloat16)
                if device.type == "cuda" else contextlib.nullcontext()
            )
            try:
                with torch.inference_mode(), autocast:
                    state = predictor.init_state(video_path=str(frames_dir))
                    predictor.add_new_points_or_box(
                        inference_state=state, frame_idx=0, obj_id=int(obj_id),
                        box=torch.tensor(box, dtype=torch.float32),
                    )
                    for frame_idx, obj_ids, mask_logits in predictor.propagate_in_video(state):
                        # threshold on the GPU as vos_inference does (> 0.0); ship booleans
                        yield int(frame_idx), [int(i) for i in obj_ids], (mask_logits > 0.0).cpu().numpy()
                    del state
            finally:
                predictor = None
                self._free(torch)

        return frames()

    # ------------------------------------------------------------------ π³

    def pi3(self, frames_dir: Path):
        o = self.options
        torch, device = self._torch("π³")
        pi3_model = _import("pi3.models.pi3", "pi3", "π³")
        pi3_basic = _import("pi3.utils.basic", "pi3", "π³")
        if o.pi3_ckpt:
            ckpt = _need_file(o.pi3_ckpt, "--pi3-ckpt", f"download it from {PI3_CKPT_URL}")
            model = pi3_model.Pi3()
            if ckpt.endswith(".safetensors"):
                safetensors_torch = _import("safetensors.torch", "safetensors", "π³ checkpoint")
                weights = safetensors_torch.load_file(ckpt)
            else:
                weights = torch.load(ckpt, map_location="cpu", weights_only=True)
            model.load_state_dict(weights)
        else:
            model = pi3_model.Pi3.from_pretrained(PI3_HF_REPO)
        model = model.to(device).eval()
        try:
            imgs = pi3_basic.load_images_as_tensor(str(frames_dir), interval=1).to(device)  # (N,3,H,W) in [0,1]
            if imgs.numel() == 0:
                raise FrontendError(f"π³: load_images_as_tensor found no images in {frames_dir}")
            if device.type == "cuda":
                dtype = torch.bfloat16 if torch.cuda.get_device_capability(device)[0] >= 8 else torch.float16
                autocast = torch.amp.autocast("cuda", dtype=dtype)
            else:
                autocast = contextlib.nullcontext()
            with torch.no_grad(), autocast:
                res = model(imgs[None])  # batch dimension of 1
            return {k: v.float().cpu().numpy() for k, v in res.items() if torch.is_tensor(v)}
        finally:
            model = None
            self._free(torch)
