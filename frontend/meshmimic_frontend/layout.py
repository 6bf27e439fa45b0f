"""Writers (and a few readers) for the on-disk layout ``meshmimic import`` reads.

This module is the contract with the Rust importer. It uses numpy and Pillow only,
so it can be tested without torch by feeding it arrays of the layouts the models
produce.

Layout of an output folder ``DIR``::

    DIR/frames/00000.jpg ...        video frames, 0-based, 5 digits (SAM2's JPEG folder)
    DIR/pi3.npz                     points (N,H,W,3) f32, local_points (N,H,W,3) f32,
                                    conf (N,H,W,1) f32 raw logits,
                                    camera_poses (N,4,4) f32 camera-to-world, OpenCV
    DIR/masks/00000.png ...         palette PNG per frame at video resolution,
                                    pixel value = SAM2 object id, 0 = background
    DIR/sam3d/FFFFFF_PP.npz         one SAM 3D Body person dict per file
                                    (frame FFFFFF, 6 digits; person PP, 2 digits)
    DIR/sam3d/faces.npy             the estimator's mesh faces, int32 (F,3)
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Iterable, Mapping, Sequence

import numpy as np
from PIL import Image

from .errors import FrontendError

# --------------------------------------------------------------------------- names

FRAMES_DIR = "frames"
MASKS_DIR = "masks"
SAM3D_DIR = "sam3d"
PI3_FILE = "pi3.npz"
FACES_FILE = "faces.npy"

MAX_FRAMES = 100_000  # 5-digit frame names
MAX_PEOPLE = 100  # 2-digit person index

_FRAME_RE = re.compile(r"^(\d{5})\.jpg$")
_SAM3D_RE = re.compile(r"^(\d{6})_(\d{2})\.npz$")


def frame_name(index: int) -> str:
    """``frames/`` file name of the 0-based frame ``index`` (``00012.jpg``)."""
    if not 0 <= index < MAX_FRAMES:
        raise FrontendError(f"frame index {index} does not fit a 5-digit name (0..{MAX_FRAMES - 1})")
    return f"{index:05d}.jpg"


def mask_name(frame_file: str) -> str:
    """``masks/`` file name for a frame file: the JPEG's stem + ``.png``."""
    return f"{Path(frame_file).stem}.png"


def sam3d_name(frame_index: int, person: int) -> str:
    """``sam3d/`` file name of one person on one frame (``000012_01.npz``)."""
    if not 0 <= frame_index < 1_000_000:
        raise FrontendError(f"frame index {frame_index} does not fit a 6-digit SAM 3D Body file name")
    if not 0 <= person < MAX_PEOPLE:
        raise FrontendError(
            f"frame {frame_index}: person index {person} does not fit a 2-digit file name "
            f"(at most {MAX_PEOPLE} people per frame)"
        )
    return f"{frame_index:06d}_{person:02d}.npz"


def list_frames(frames_dir: Path | str) -> list[str]:
    """The frame files of ``frames_dir``, checked to be exactly ``00000.jpg .. {N-1}.jpg``.

    Raises :class:`FrontendError` naming the first unexpected or missing file.
    """
    frames_dir = Path(frames_dir)
    if not frames_dir.is_dir():
        raise FrontendError(f"{frames_dir}: expected a folder of JPEG frames, found none")
    names = sorted(p.name for p in frames_dir.iterdir())
    if not names:
        raise FrontendError(f"{frames_dir}: expected JPEG frames 00000.jpg, 00001.jpg, ...; the folder is empty")
    for name in names:
        if not _FRAME_RE.match(name):
            raise FrontendError(
                f"{frames_dir}: unexpected file {name!r}; only 5-digit 0-based JPEG frames "
                "(00000.jpg, 00001.jpg, ...) may be there (SAM2 and π³ read every image in it)"
            )
    for i, name in enumerate(names):
        if name != frame_name(i):
            raise FrontendError(
                f"{frames_dir}: frames are not contiguous: expected {frame_name(i)} at position {i}, found {name}"
            )
    return names


def image_size(path: Path | str) -> tuple[int, int]:
    """``(height, width)`` of an image file."""
    with Image.open(path) as im:
        width, height = im.size
    return height, width


# ------------------------------------------------------------------------ palette

def davis_palette() -> bytes:
    """The 256-colour palette of the DAVIS 2017 annotations (the PASCAL VOC colour map).

    It is the palette SAM2's ``tools/vos_inference.py`` writes its masks with:
    index 0 black, 1 (128,0,0), 2 (0,128,0), 3 (128,128,0), 4 (0,0,128), ...
    Built with the usual bit-interleaving rule rather than stored as a constant.
    """
    out = bytearray()
    for index in range(256):
        r = g = b = 0
        bits = index
        for shift in range(7, -1, -1):
            r |= (bits & 1) << shift
            g |= ((bits >> 1) & 1) << shift
            b |= ((bits >> 2) & 1) << shift
            bits >>= 3
        out += bytes((r, g, b))
    return bytes(out)


PALETTE = davis_palette()


def write_index_png(path: Path | str, labels: np.ndarray, palette: bytes = PALETTE) -> None:
    """Write a 2-D uint8 label image as an indexed (mode ``P``) PNG with ``palette``."""
    labels = np.asarray(labels)
    if labels.dtype != np.uint8 or labels.ndim != 2:
        raise FrontendError(
            f"{path}: a palette PNG needs a 2-D uint8 label image, got dtype {labels.dtype} shape {labels.shape}"
        )
    image = Image.fromarray(labels)  # mode "L"
    image.putpalette(palette)  # -> mode "P", pixel values unchanged
    image.save(path, format="PNG")


def read_index_png(path: Path | str) -> tuple[np.ndarray, bytes]:
    """Read an indexed PNG back as ``(labels uint8 (H,W), palette bytes)``."""
    with Image.open(path) as im:
        if im.mode != "P":
            raise FrontendError(f"{path}: expected a palette (mode P) PNG, found mode {im.mode}")
        palette = bytes(im.getpalette() or [])
        labels = np.array(im, dtype=np.uint8)
    return labels, palette


# ------------------------------------------------------------------------ masks

def labels_from_output(
    obj_ids: Sequence[int],
    masks: np.ndarray,
    height: int,
    width: int,
    score_thresh: float = 0.0,
    where: str = "SAM2 output",
) -> np.ndarray:
    """One frame of SAM2 video-predictor output -> a uint8 label image (H,W).

    ``obj_ids`` and ``masks`` are what ``SAM2VideoPredictor.propagate_in_video``
    yields for a frame: ``out_obj_ids`` (O ids) and ``out_mask_logits`` (O,1,H,W),
    already on the CPU as numpy. Float masks are logits and are thresholded at
    ``> score_thresh`` (0.0, as ``tools/vos_inference.py`` does); boolean masks are
    taken as already thresholded. Where objects overlap the smaller id wins, as in
    ``vos_inference.put_per_obj_mask``.
    """
    masks = np.asarray(masks)
    obj_ids = [int(i) for i in obj_ids]
    if masks.ndim == 3:
        masks = masks[:, None]
    if masks.ndim != 4 or masks.shape[1] != 1 or masks.shape[0] != len(obj_ids):
        raise FrontendError(
            f"{where}: expected masks of shape (O,1,H,W) with O = {len(obj_ids)} object ids, found shape {masks.shape}"
        )
    if masks.shape[2:] != (height, width):
        raise FrontendError(
            f"{where}: expected masks at the video resolution {height}x{width} (HxW), "
            f"found {masks.shape[2]}x{masks.shape[3]}"
        )
    if len(set(obj_ids)) != len(obj_ids):
        raise FrontendError(f"{where}: object ids repeat: {obj_ids}")
    for obj_id in obj_ids:
        if not 1 <= obj_id <= 255:
            raise FrontendError(f"{where}: object id {obj_id} does not fit a palette PNG (1..255; 0 is background)")
    if masks.dtype == np.bool_:
        binary = masks[:, 0]
    elif np.issubdtype(masks.dtype, np.floating):
        binary = masks[:, 0] > score_thresh
    else:
        raise FrontendError(f"{where}: expected boolean masks or float logits, found dtype {masks.dtype}")
    labels = np.zeros((height, width), dtype=np.uint8)
    for k in sorted(range(len(obj_ids)), key=lambda k: obj_ids[k], reverse=True):
        labels[binary[k]] = obj_ids[k]
    return labels


def write_masks(
    masks_dir: Path | str,
    frame_names: Sequence[str],
    outputs: Iterable[tuple[int, Sequence[int], np.ndarray]],
    height: int,
    width: int,
    score_thresh: float = 0.0,
    progress=None,
) -> list[Path]:
    """Write SAM2's per-frame outputs as ``masks/<frame stem>.png`` palette PNGs.

    ``outputs`` yields ``(frame_idx, out_obj_ids, out_mask_logits)`` as the video
    predictor does (see :func:`labels_from_output`); frames are written as they
    arrive, so a long video is never held in memory. Every frame of
    ``frame_names`` must be covered exactly once.
    """
    masks_dir = Path(masks_dir)
    masks_dir.mkdir(parents=True, exist_ok=True)
    written: dict[int, Path] = {}
    for frame_idx, obj_ids, masks in outputs:
        frame_idx = int(frame_idx)
        if not 0 <= frame_idx < len(frame_names):
            raise FrontendError(
                f"SAM2 output: frame index {frame_idx} is outside the {len(frame_names)} frames of the video"
            )
        if frame_idx in written:
            raise FrontendError(f"SAM2 output: frame {frame_idx} ({frame_names[frame_idx]}) came twice")
        labels = labels_from_output(
            obj_ids, masks, height, width, score_thresh, where=f"SAM2 output for {frame_names[frame_idx]}"
        )
        path = masks_dir / mask_name(frame_names[frame_idx])
        write_index_png(path, labels)
        written[frame_idx] = path
        if progress is not None:
            progress(len(written), len(frame_names))
    missing = [frame_names[i] for i in range(len(frame_names)) if i not in written]
    if missing:
        raise FrontendError(
            f"SAM2 output: no masks for {len(missing)} of {len(frame_names)} frames "
            f"(first: {missing[0]}); expected one output per frame from propagate_in_video"
        )
    return [written[i] for i in range(len(frame_names))]


# ------------------------------------------------------------------------- π³

#: key -> shape after the batch dimension: letters must agree across keys, digits are fixed sizes
PI3_KEYS: dict[str, tuple[str, ...]] = {
    "points": ("N", "H", "W", "3"),
    "local_points": ("N", "H", "W", "3"),
    "conf": ("N", "H", "W", "1"),
    "camera_poses": ("N", "4", "4"),
}


def write_pi3(out_dir: Path | str, out: Mapping[str, np.ndarray], num_frames: int | None = None) -> Path:
    """Write π³'s output dict as ``pi3.npz`` with the batch dimension removed.

    ``out`` is the model's output with every tensor as numpy
    (``v.float().cpu().numpy()``), still with its batch dimension of 1:
    ``points`` / ``local_points`` (1,N,H,W,3), ``conf`` (1,N,H,W,1) raw logits,
    ``camera_poses`` (1,N,4,4). Exactly these four keys are written, as float32;
    any other key is left out. ``num_frames``, if given, must equal N.
    """
    out_dir = Path(out_dir)
    arrays: dict[str, np.ndarray] = {}
    dims: dict[str, int] = {}
    for key, spec in PI3_KEYS.items():
        if key not in out:
            raise FrontendError(f"π³ output: key {key!r} is missing; found keys {sorted(out)}")
        value = np.asarray(out[key])
        want = "(1," + ",".join(spec) + ")"
        if value.ndim != len(spec) + 1 or value.shape[0] != 1:
            raise FrontendError(
                f"π³ output {key!r}: expected shape {want} (batch dimension of 1 included), found {value.shape}"
            )
        if not np.issubdtype(value.dtype, np.floating):
            raise FrontendError(f"π³ output {key!r}: expected floating point values, found dtype {value.dtype}")
        for size, name in zip(value.shape[1:], spec):
            if name.isdigit():
                if size != int(name):
                    raise FrontendError(f"π³ output {key!r}: expected shape {want}, found {value.shape}")
            elif dims.setdefault(name, size) != size:
                raise FrontendError(
                    f"π³ output {key!r}: dimension {name} is {size} but an earlier key had {dims[name]} "
                    f"(shape {value.shape})"
                )
        arrays[key] = np.ascontiguousarray(value[0], dtype=np.float32)
    if num_frames is not None and dims["N"] != num_frames:
        raise FrontendError(f"π³ output: expected {num_frames} frames (one per JPEG in frames/), found {dims['N']}")
    path = out_dir / PI3_FILE
    _savez_atomic(path, arrays)
    return path


# ----------------------------------------------------------------- SAM 3D Body

#: keys every person dict must carry, with their shape (-1 = any length);
#: ``focal_length`` is a scalar (stored with shape ()).
SAM3D_REQUIRED: dict[str, tuple[int, ...]] = {
    "bbox": (4,),
    "focal_length": (),
    "pred_vertices": (-1, 3),
    "pred_keypoints_3d": (-1, 3),
    "pred_keypoints_2d": (-1, 2),
    "pred_cam_t": (3,),
    "pred_joint_coords": (-1, 3),
}

#: keys never written: ``mask`` is None when the estimator runs without masks (as here)
#: and otherwise an image-sized copy of what masks/ already holds.
SAM3D_DROPPED = frozenset({"mask"})


def _shape_ok(shape: tuple[int, ...], spec: tuple[int, ...]) -> bool:
    return len(shape) == len(spec) and all(s == want or want == -1 for s, want in zip(shape, spec))


def sam3d_arrays(person: Mapping[str, object], where: str) -> dict[str, np.ndarray]:
    """One person dict of ``SAM3DBodyEstimator.process_one_image`` -> the arrays written.

    Every value becomes a numpy array under its own key; floating values are stored
    as float32 (the estimator's hand boxes come as float64), integers and booleans
    keep their dtype. ``mask`` is dropped; other ``None`` values are left out.
    The keys of :data:`SAM3D_REQUIRED` must be present with those shapes.
    """
    arrays: dict[str, np.ndarray] = {}
    for key, value in person.items():
        if key in SAM3D_DROPPED or value is None:
            continue
        array = np.asarray(value)
        if array.dtype == object or array.dtype.kind in "USV":
            raise FrontendError(
                f"{where}: value of {key!r} is not numeric (dtype {array.dtype}); "
                "only numeric arrays can be written without pickling"
            )
        if np.issubdtype(array.dtype, np.floating):
            array = array.astype(np.float32)
        arrays[key] = np.ascontiguousarray(array)
    for key, spec in SAM3D_REQUIRED.items():
        if key not in arrays:
            raise FrontendError(f"{where}: key {key!r} is missing or None; found keys {sorted(person)}")
        array = arrays[key]
        if key == "focal_length" and array.size == 1:
            array = arrays[key] = array.reshape(())
        if not _shape_ok(array.shape, spec):
            want = "(" + ",".join("n" if s == -1 else str(s) for s in spec) + ("," if len(spec) == 1 else "") + ")"
            raise FrontendError(f"{where}: {key!r} should have shape {want}, found {array.shape}")
    if arrays["pred_keypoints_3d"].shape[0] != arrays["pred_keypoints_2d"].shape[0]:
        raise FrontendError(
            f"{where}: pred_keypoints_3d has {arrays['pred_keypoints_3d'].shape[0]} keypoints but "
            f"pred_keypoints_2d has {arrays['pred_keypoints_2d'].shape[0]}"
        )
    return arrays


def write_sam3d(sam3d_dir: Path | str, frame_index: int, people: Sequence[Mapping[str, object]]) -> list[Path]:
    """Write SAM 3D Body's people of one frame: ``sam3d/{frame:06d}_{person:02d}.npz``.

    ``people`` is the list ``process_one_image`` returns for the frame, in its
    order (person index = position in that list). A frame without people writes
    nothing.
    """
    sam3d_dir = Path(sam3d_dir)
    sam3d_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for person, data in enumerate(people):
        name = sam3d_name(frame_index, person)
        arrays = sam3d_arrays(data, where=f"SAM 3D Body output for frame {frame_index}, person {person} ({name})")
        path = sam3d_dir / name
        _savez_atomic(path, arrays)
        paths.append(path)
    return paths


def write_faces(sam3d_dir: Path | str, faces: np.ndarray, num_vertices: int | None = None) -> Path:
    """Write the estimator's mesh faces (``estimator.faces``) as ``sam3d/faces.npy``, int32 (F,3)."""
    sam3d_dir = Path(sam3d_dir)
    sam3d_dir.mkdir(parents=True, exist_ok=True)
    faces = np.asarray(faces)
    if faces.ndim != 2 or faces.shape[1] != 3 or faces.shape[0] == 0:
        raise FrontendError(f"SAM 3D Body faces: expected shape (F,3) with F > 0, found {faces.shape}")
    if not np.issubdtype(faces.dtype, np.integer):
        raise FrontendError(f"SAM 3D Body faces: expected integer vertex indices, found dtype {faces.dtype}")
    low, high = int(faces.min()), int(faces.max())
    if low < 0 or high > np.iinfo(np.int32).max:
        raise FrontendError(f"SAM 3D Body faces: vertex indices span {low}..{high}, which int32 cannot hold")
    if num_vertices is not None and high >= num_vertices:
        raise FrontendError(
            f"SAM 3D Body faces: index {high} refers past the {num_vertices} vertices of pred_vertices"
        )
    path = sam3d_dir / FACES_FILE
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        np.save(f, faces.astype(np.int32))
    os.replace(tmp, path)
    return path


def list_sam3d(sam3d_dir: Path | str) -> list[tuple[int, int, str]]:
    """``(frame, person, file name)`` of every person file in ``sam3d_dir``, sorted."""
    found = []
    for p in Path(sam3d_dir).iterdir():
        m = _SAM3D_RE.match(p.name)
        if m:
            found.append((int(m.group(1)), int(m.group(2)), p.name))
    return sorted(found)


# -------------------------------------------------------------------- helpers

def _savez_atomic(path: Path, arrays: Mapping[str, np.ndarray]) -> None:
    """``np.savez`` (uncompressed, no pickles) to ``path`` via a temporary file."""
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:  # a file object: np.savez would append .npz to a name
        np.savez(f, **arrays)
    os.replace(tmp, path)
