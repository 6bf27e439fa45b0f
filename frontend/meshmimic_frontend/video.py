"""Decoding the video into ``frames/00000.jpg ...`` with the ``ffmpeg`` binary."""

from __future__ import annotations

import json
import shutil
import subprocess
from fractions import Fraction
from pathlib import Path

from .errors import FrontendError
from .layout import MAX_FRAMES, list_frames


def _binary(name: str) -> str:
    path = shutil.which(name)
    if path is None:
        raise FrontendError(
            f"the {name!r} binary is not on PATH; the front end decodes the video with ffmpeg "
            "(install it, e.g. `apt-get install ffmpeg` or `conda install ffmpeg`)"
        )
    return path


def _rate(text: str) -> Fraction | None:
    try:
        rate = Fraction(text)
    except (ValueError, ZeroDivisionError):
        return None
    return rate if rate > 0 else None


def probe_fps(video: Path | str) -> Fraction:
    """The frame rate of the first video stream (ffprobe's ``avg_frame_rate``,
    else ``r_frame_rate``), as an exact fraction such as 30000/1001."""
    cmd = [
        _binary("ffprobe"), "-v", "error", "-select_streams", "v:0",
        "-show_entries", "stream=avg_frame_rate,r_frame_rate", "-of", "json", str(video),
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise FrontendError(f"{video}: ffprobe could not read the video: {proc.stderr.strip() or 'no message'}")
    try:
        streams = json.loads(proc.stdout).get("streams", [])
    except json.JSONDecodeError as e:
        raise FrontendError(f"{video}: ffprobe printed no JSON ({e}): {proc.stdout[:200]!r}") from None
    if not streams:
        raise FrontendError(f"{video}: ffprobe found no video stream")
    for key in ("avg_frame_rate", "r_frame_rate"):
        rate = _rate(str(streams[0].get(key, "")))
        if rate is not None:
            return rate
    raise FrontendError(
        f"{video}: ffprobe reports no usable frame rate (avg_frame_rate={streams[0].get('avg_frame_rate')!r}, "
        f"r_frame_rate={streams[0].get('r_frame_rate')!r}); pass --fps"
    )


def format_fps(fps: float) -> str:
    """The frame rate as written on a command line: ``30``, ``29.97002997``."""
    return "%.12g" % float(fps)


def decode_video(video: Path | str, frames_dir: Path | str, fps: float | None = None) -> float:
    """Decode ``video`` into ``frames_dir/00000.jpg, 00001.jpg, ...`` and return the rate used.

    ``fps`` None keeps the video's own rate (probed with ffprobe); either way the
    frames are resampled to a constant rate with ffmpeg's ``fps`` filter, so frame
    ``i`` is at time ``i / fps``. JPEG quality ``-q:v 2`` and ``-start_number 0``
    follow SAM2's instructions for its JPEG-folder input.
    """
    video = Path(video)
    frames_dir = Path(frames_dir)
    if not video.is_file():
        raise FrontendError(f"{video}: no such video file")
    if fps is None:
        rate = probe_fps(video)
        rate_text = f"{rate.numerator}/{rate.denominator}"
        fps_used = float(rate)
    else:
        if not fps > 0:
            raise FrontendError(f"--fps must be positive, got {fps}")
        rate_text = format_fps(fps)
        fps_used = float(fps)
    frames_dir.mkdir(parents=True, exist_ok=True)
    cmd = [
        _binary("ffmpeg"), "-nostdin", "-hide_banner", "-loglevel", "error", "-y",
        "-i", str(video), "-map", "0:v:0", "-vf", f"fps={rate_text}",
        "-q:v", "2", "-start_number", "0", str(frames_dir / "%05d.jpg"),
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise FrontendError(f"{video}: ffmpeg failed (exit {proc.returncode}): {proc.stderr.strip() or 'no message'}")
    names = list_frames(frames_dir)
    if len(names) >= MAX_FRAMES:
        raise FrontendError(f"{video}: {len(names)} frames do not fit 5-digit names; lower --fps")
    return fps_used
