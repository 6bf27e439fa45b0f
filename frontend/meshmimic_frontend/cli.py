"""``meshmimic-frontend VIDEO --out DIR ...``: the command line."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .errors import FrontendError
from .pipeline import PipelineConfig, parse_box, run_pipeline

DESCRIPTION = """\
Run π³, SAM2 (video predictor, sam2.1 hiera large) and SAM 3D Body on a video,
write frames/, pi3.npz, masks/ and sam3d/ under --out, then run
`meshmimic import` on them (unless --no-import). Needs a CUDA GPU and the three
official repositories installed; see the README."""


def _box_arg(text: str):
    try:
        return parse_box(text)
    except FrontendError as e:  # argparse reports ArgumentTypeError as a usage error
        raise argparse.ArgumentTypeError(str(e).removeprefix("--person-box: ")) from None


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="meshmimic-frontend", description=DESCRIPTION,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("video", type=Path, help="input video file (anything ffmpeg decodes)")
    p.add_argument("--out", type=Path, required=True, help="output folder DIR")
    p.add_argument("--fps", type=float, default=None, help="decode at this rate (default: the video's own rate)")
    p.add_argument("--device", default="cuda", help="torch device (default: cuda; SAM 3D Body needs CUDA)")
    p.add_argument("--person-box", type=_box_arg, default=None, metavar="x0,y0,x1,y1",
                   help="the person's box on frame 0 in pixels, SAM2's prompt for object 1 "
                        "(default: the largest SAM 3D Body detection on frame 0)")
    p.add_argument("--meshmimic", default=None, metavar="PATH_TO_BINARY",
                   help="the meshmimic binary (default: `meshmimic` on PATH)")
    p.add_argument("--no-import", action="store_true", help="write the files but do not run `meshmimic import`")
    p.add_argument("--overwrite", action="store_true",
                   help="replace the front-end files of an earlier run in --out (else such a folder is refused)")

    m = p.add_argument_group("models (defaults: the official Hugging Face downloads)")
    m.add_argument("--pi3-ckpt", default=None, metavar="FILE",
                   help="π³ model.safetensors (default: Pi3.from_pretrained('yyfz233/Pi3'))")
    m.add_argument("--sam2-ckpt", default=None, metavar="FILE",
                   help="sam2.1_hiera_large.pt (default: Hugging Face facebook/sam2.1-hiera-large)")
    m.add_argument("--sam2-config", default=None, metavar="NAME",
                   help="SAM2 config name (default: configs/sam2.1/sam2.1_hiera_l.yaml)")
    m.add_argument("--sam3d-repo", default=None, metavar="DIR",
                   help="clone of facebookresearch/sam-3d-body, put on sys.path (default: $SAM3D_BODY_REPO)")
    m.add_argument("--sam3d-ckpt", default=None, metavar="FILE",
                   help="SAM 3D Body model.ckpt, model_config.yaml beside it "
                        "(default: Hugging Face facebook/sam-3d-body-dinov3)")
    m.add_argument("--sam3d-mhr", default=None, metavar="FILE",
                   help="mhr_model.pt (default: assets/mhr_model.pt beside --sam3d-ckpt)")
    m.add_argument("--sam3d-detector", default="vitdet", choices=["vitdet", "sam3"],
                   help="SAM 3D Body's human detector (default: vitdet)")
    m.add_argument("--sam3d-detector-path", default="", metavar="DIR",
                   help="folder holding ViTDet's model_final_f05665.pkl (default: its official URL)")
    m.add_argument("--sam3d-fov", default="moge2", choices=["moge2", "none"],
                   help="field-of-view estimator for SAM 3D Body (default: moge2; none: the estimator's default FOV)")
    m.add_argument("--sam3d-fov-path", default="", metavar="ID_OR_DIR",
                   help="MoGe-2 model (default: Ruicheng/moge-2-vitl-normal)")
    m.add_argument("--sam3d-bbox-thresh", type=float, default=0.8,
                   help="SAM 3D Body detection threshold (default: 0.8, as its demo.py)")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from .models import SAM2_CONFIG, ModelInference, ModelOptions  # no torch import happens here

    options = ModelOptions(
        device=args.device,
        pi3_ckpt=args.pi3_ckpt,
        sam2_ckpt=args.sam2_ckpt,
        sam2_config=args.sam2_config or SAM2_CONFIG,
        sam3d_repo=args.sam3d_repo,
        sam3d_ckpt=args.sam3d_ckpt,
        sam3d_mhr=args.sam3d_mhr,
        sam3d_detector=args.sam3d_detector,
        sam3d_detector_path=args.sam3d_detector_path,
        sam3d_fov=args.sam3d_fov,
        sam3d_fov_path=args.sam3d_fov_path,
        sam3d_bbox_thresh=args.sam3d_bbox_thresh,
    )
    config = PipelineConfig(
        video=args.video,
        out_dir=args.out,
        fps=args.fps,
        person_box=args.person_box,
        meshmimic=args.meshmimic,
        run_import=not args.no_import,
        overwrite=args.overwrite,
    )
    try:
        result = run_pipeline(config, ModelInference(options))
    except FrontendError as e:
        print(f"meshmimic-frontend: error: {e}", file=sys.stderr)
        return 2
    print(f"done: {len(result.frame_names)} frames in {result.out_dir}"
          + (f", clip in {result.out_dir / 'clip'}" if result.imported else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
