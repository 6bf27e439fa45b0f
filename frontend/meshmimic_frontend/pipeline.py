"""The orchestration the command line runs, with inference injectable.

:func:`run_pipeline` decodes the video, runs SAM 3D Body, SAM2 and π³ through an
:class:`Inference` object, writes every file through :mod:`.layout` and finally
calls ``meshmimic import``. The real :class:`Inference` is
:class:`meshmimic_frontend.models.ModelInference`; the tests pass one that returns
arrays of the same layouts, so all of this runs without torch.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Iterator, Mapping, Protocol, Sequence

import numpy as np

from . import layout
from .errors import FrontendError
from .video import decode_video, format_fps

Box = tuple[float, float, float, float]


class Inference(Protocol):
    """What the pipeline needs from the three models (numpy in and out)."""

    def sam3d(self, frame_paths: Sequence[Path]) -> tuple[np.ndarray, Iterable[list[Mapping[str, object]]]]:
        """SAM 3D Body on every frame: ``(faces, people per frame)``.

        ``faces`` is ``estimator.faces`` (F,3); the iterable yields, frame by frame
        in order, the list ``process_one_image`` returns (one dict per person).
        """

    def sam2(self, frames_dir: Path, box: Box, obj_id: int) -> Iterable[tuple[int, Sequence[int], np.ndarray]]:
        """SAM2 video predictor on the JPEG folder, object ``obj_id`` prompted by
        ``box`` (x0,y0,x1,y1 pixels) on frame 0; yields ``(frame_idx,
        out_obj_ids, masks (O,1,H,W))`` per frame (logits or booleans)."""

    def pi3(self, frames_dir: Path) -> Mapping[str, np.ndarray]:
        """π³ on all frames: its output dict as numpy, batch dimension (1) kept."""

    # optional: ``preflight()``, called before anything is written, raises
    # FrontendError if a model cannot run (missing package or checkpoint).


@dataclass
class PipelineConfig:
    video: Path
    out_dir: Path
    fps: float | None = None  #: None: the video's own rate
    person_box: Box | None = None  #: None: the largest SAM 3D Body detection on frame 0
    meshmimic: str | None = None  #: the meshmimic binary; None: ``meshmimic`` on PATH
    run_import: bool = True
    overwrite: bool = False
    person_id: int = 1  #: SAM2 object id of the person (``--person`` of the import)


@dataclass
class PipelineResult:
    out_dir: Path
    fps: float
    frame_names: list[str]
    person_box: Box
    box_source: str  #: "--person-box" or "SAM 3D Body frame 0, person P"
    import_command: list[str]
    imported: bool
    files: dict[str, object] = field(default_factory=dict)


Decoder = Callable[[Path, Path, "float | None"], float]
Runner = Callable[[list[str]], int]


# ------------------------------------------------------------------ import step

def resolve_meshmimic(explicit: str | None) -> str:
    """The ``meshmimic`` binary: ``explicit`` (``--meshmimic``) if given, else from PATH."""
    if explicit:
        path = Path(explicit)
        if not path.is_file():
            raise FrontendError(f"--meshmimic {explicit}: no such file")
        if not os.access(path, os.X_OK):
            raise FrontendError(f"--meshmimic {explicit}: the file is not executable")
        return str(path)
    found = shutil.which("meshmimic")
    if found is None:
        raise FrontendError(
            "the meshmimic binary is not on PATH: pass --meshmimic PATH_TO_BINARY "
            "(e.g. target/release/meshmimic after `cargo build --release`), or --no-import to skip the import"
        )
    return found


def build_import_command(binary: str, out_dir: Path | str, fps: float, person_id: int = 1) -> list[str]:
    """``meshmimic import --video DIR/frames --fps F --pi3 DIR/pi3.npz --masks DIR/masks
    --sam3d DIR/sam3d --person 1 --out DIR/clip`` as an argument list."""
    d = Path(out_dir)
    return [
        str(binary), "import",
        "--video", str(d / layout.FRAMES_DIR),
        "--fps", format_fps(fps),
        "--pi3", str(d / layout.PI3_FILE),
        "--masks", str(d / layout.MASKS_DIR),
        "--sam3d", str(d / layout.SAM3D_DIR),
        "--person", str(person_id),
        "--out", str(d / "clip"),
    ]


def _run_subprocess(cmd: list[str]) -> int:
    return subprocess.run(cmd).returncode


# ------------------------------------------------------------- output folder

def _owned_files(out_dir: Path) -> list[Path]:
    """Files in ``out_dir`` this tool writes (and so may replace with --overwrite)."""
    found: list[Path] = []
    for sub, suffix in ((layout.FRAMES_DIR, ".jpg"), (layout.MASKS_DIR, ".png"), (layout.SAM3D_DIR, ".npz")):
        d = out_dir / sub
        if d.is_dir():
            found += sorted(p for p in d.iterdir() if p.is_file() and p.suffix == suffix)
    for p in (out_dir / layout.PI3_FILE, out_dir / layout.SAM3D_DIR / layout.FACES_FILE):
        if p.is_file():
            found.append(p)
    return found


def prepare_out_dir(out_dir: Path, overwrite: bool) -> None:
    """Create ``out_dir``; refuse (or with ``overwrite`` remove) earlier outputs, so
    that what is there afterwards is exactly this run's files."""
    out_dir.mkdir(parents=True, exist_ok=True)
    old = _owned_files(out_dir)
    if old and not overwrite:
        raise FrontendError(
            f"{out_dir} already holds {len(old)} front-end output files (e.g. {old[0]}); "
            "choose another --out or pass --overwrite to replace them"
        )
    for p in old:
        p.unlink()
    for sub in (layout.FRAMES_DIR, layout.MASKS_DIR, layout.SAM3D_DIR):
        d = out_dir / sub
        if d.is_dir() and any(d.iterdir()):
            raise FrontendError(
                f"{d}: holds files the front end did not write (e.g. {next(d.iterdir()).name}); "
                "SAM2 and π³ read every image in frames/, so use an empty --out"
            )


# --------------------------------------------------------------------- helpers

def largest_person_box(people: Sequence[Mapping[str, object]]) -> tuple[Box, int] | None:
    """The ``bbox`` (x0,y0,x1,y1) of largest area among SAM 3D Body's people, and its index."""
    best = None
    for index, person in enumerate(people):
        bbox = np.asarray(person["bbox"], dtype=np.float64).reshape(-1)
        area = max(bbox[2] - bbox[0], 0.0) * max(bbox[3] - bbox[1], 0.0)
        if best is None or area > best[0]:
            best = (area, tuple(float(v) for v in bbox[:4]), index)
    return None if best is None else (best[1], best[2])


def parse_box(text: str) -> Box:
    """``"x0,y0,x1,y1"`` -> a box in pixels, with x1 > x0 and y1 > y0."""
    parts = [p.strip() for p in text.split(",")]
    try:
        values = [float(p) for p in parts]
    except ValueError:
        values = []
    if len(values) != 4:
        raise FrontendError(f"--person-box: expected four numbers x0,y0,x1,y1 in pixels, got {text!r}")
    x0, y0, x1, y1 = values
    if not (x1 > x0 and y1 > y0):
        raise FrontendError(f"--person-box: expected x1 > x0 and y1 > y0, got {text!r}")
    return (x0, y0, x1, y1)


def _check_box_in_image(box: Box, height: int, width: int) -> None:
    x0, y0, x1, y1 = box
    if x1 <= 0 or y1 <= 0 or x0 >= width or y0 >= height:
        raise FrontendError(
            f"--person-box {x0:g},{y0:g},{x1:g},{y1:g} lies outside the {width}x{height} (WxH) frames"
        )


class _Progress:
    """Prints ``label: i/n`` about every 10 % (and at the end)."""

    def __init__(self, log: Callable[[str], None], label: str, total: int):
        self.log, self.label, self.total = log, label, total
        self.step = max(1, total // 10)

    def __call__(self, done: int, total: int | None = None) -> None:
        if done % self.step == 0 or done == self.total:
            self.log(f"  {self.label}: {done}/{self.total} frames")


# --------------------------------------------------------------------- pipeline

def run_pipeline(
    config: PipelineConfig,
    inference: Inference,
    decode: Decoder = decode_video,
    runner: Runner = _run_subprocess,
    log: Callable[[str], None] = print,
) -> PipelineResult:
    """Run the front end: decode, SAM 3D Body, SAM2, π³, then ``meshmimic import``.

    Models run one after the other (SAM 3D Body first: its frame-0 detections give
    SAM2's box when ``person_box`` is None), and ``inference`` frees each before the
    next. Raises :class:`FrontendError` on anything a user can fix.
    """
    out_dir = Path(config.out_dir)
    # fail before hours of GPU work
    binary = resolve_meshmimic(config.meshmimic) if config.run_import else None
    preflight = getattr(inference, "preflight", None)
    if preflight is not None:
        preflight()

    prepare_out_dir(out_dir, config.overwrite)
    frames_dir = out_dir / layout.FRAMES_DIR

    log(f"[1/5] decoding {config.video} -> {frames_dir}")
    fps = float(decode(Path(config.video), frames_dir, config.fps))
    frame_names = layout.list_frames(frames_dir)
    height, width = layout.image_size(frames_dir / frame_names[0])
    log(f"  {len(frame_names)} frames, {width}x{height}, {format_fps(fps)} fps")
    if config.person_box is not None:
        _check_box_in_image(config.person_box, height, width)

    # ---- SAM 3D Body
    sam3d_dir = out_dir / layout.SAM3D_DIR
    log(f"[2/5] SAM 3D Body on {len(frame_names)} frames -> {sam3d_dir}")
    faces, people_iter = inference.sam3d([frames_dir / n for n in frame_names])
    faces_path = layout.write_faces(sam3d_dir, faces)
    max_face_index = int(np.asarray(faces).max())
    progress = _Progress(log, "SAM 3D Body", len(frame_names))
    frame0_people: list[Mapping[str, object]] = []
    people_count = 0
    done = 0
    for frame_index, people in enumerate(_bounded(people_iter, len(frame_names), "SAM 3D Body")):
        people = list(people)
        if frame_index == 0:
            frame0_people = people
        layout.write_sam3d(sam3d_dir, frame_index, people)
        for person, data in enumerate(people):
            num_vertices = np.shape(data["pred_vertices"])[0]
            if max_face_index >= num_vertices:
                raise FrontendError(
                    f"SAM 3D Body output for frame {frame_index}, person {person}: faces.npy refers to vertex "
                    f"{max_face_index} but pred_vertices has {num_vertices}"
                )
        people_count += len(people)
        done = frame_index + 1
        progress(done)
    if done != len(frame_names):
        raise FrontendError(f"SAM 3D Body output: results for {done} frames, expected {len(frame_names)}")
    log(f"  {people_count} person detections written")

    # ---- the person's box on frame 0
    if config.person_box is not None:
        box, source = config.person_box, "--person-box"
    else:
        found = largest_person_box(frame0_people)
        if found is None:
            raise FrontendError(
                f"SAM 3D Body detected nobody on frame 0 ({frames_dir / frame_names[0]}), so there is no box "
                "to prompt SAM2 with; pass --person-box x0,y0,x1,y1"
            )
        box, index = found
        source = f"SAM 3D Body frame 0, person {index}"
    log(f"  person box {', '.join(f'{v:.1f}' for v in box)} ({source})")

    # ---- SAM2
    masks_dir = out_dir / layout.MASKS_DIR
    log(f"[3/5] SAM2 video predictor, object {config.person_id} from the box on frame 0 -> {masks_dir}")
    layout.write_masks(
        masks_dir, frame_names, inference.sam2(frames_dir, box, config.person_id), height, width,
        progress=_Progress(log, "SAM2", len(frame_names)),
    )

    # ---- π³
    log(f"[4/5] π³ on {len(frame_names)} frames -> {out_dir / layout.PI3_FILE}")
    pi3_path = layout.write_pi3(out_dir, inference.pi3(frames_dir), num_frames=len(frame_names))

    # ---- import
    cmd = build_import_command(binary or "meshmimic", out_dir, fps, config.person_id)
    imported = False
    if config.run_import:
        log("[5/5] " + " ".join(cmd))
        rc = runner(cmd)
        if rc != 0:
            raise FrontendError(f"meshmimic import failed with exit status {rc}; the front-end files in {out_dir} are complete")
        imported = True
    else:
        log("[5/5] skipped (--no-import); to import later run:\n  " + " ".join(cmd))

    return PipelineResult(
        out_dir=out_dir, fps=fps, frame_names=frame_names, person_box=tuple(box), box_source=source,
        import_command=cmd, imported=imported,
        files={"faces": faces_path, "pi3": pi3_path},
    )


def _bounded(items: Iterable, limit: int, what: str) -> Iterator:
    """Yield from ``items``, failing if it yields more than ``limit`` things."""
    for count, item in enumerate(items):
        if count >= limit:
            raise FrontendError(f"{what} output: more results than the {limit} frames")
        yield item
