"""Camera streams of an export: colour as MP4 video, depth as lossless 16-bit PNG frames.

Colour goes to one MP4 per camera with every episode back to back (LeRobot v3.0 finds an
episode by its from/to timestamps in the file). AV1 (SVT-AV1, LeRobot's own default) is used
where PyAV has that encoder, H.264 (libx264) otherwise; both are yuv420p with a keyframe every
2 frames, as LeRobot encodes, so a loader can seek to any frame cheaply. Video codecs are lossy
and decode to 8-bit RGB, so depth cannot go through them without loss: each depth frame is a
16-bit greyscale PNG, which LeRobot stores as an ``image`` feature inside the parquet file.
"""

from __future__ import annotations

import os
from fractions import Fraction
from pathlib import Path

import numpy as np

# --video-codec value -> (PyAV encoder, info.json "video.codec", encoder options)
CODECS: dict[str, tuple[str, str, dict[str, str]]] = {
    "av1": ("libsvtav1", "av1", {"crf": "30", "g": "2", "preset": "8"}),
    "h264": ("libx264", "h264", {"crf": "23", "g": "2", "preset": "veryfast"}),
}
# Below this colour PSNR (dB) against the source frames the export is not to be trusted; the
# codecs at the settings above stay well above it on camera images.
MIN_PSNR_DB = 30.0


def available(codec: str) -> bool:
    import av

    try:
        av.codec.Codec(CODECS[codec][0], "w")
    except Exception:  # noqa: BLE001 - PyAV raises several kinds for a missing encoder
        return False
    return True


def choose_codec(requested: str = "auto") -> str:
    """The codec to use: AV1 when this PyAV can encode it, else H.264; 'auto' picks."""
    if requested != "auto":
        if requested not in CODECS:
            raise ValueError(f"unknown video codec {requested!r}; choose auto, "
                             f"{', '.join(CODECS)}")
        if not available(requested):
            raise ValueError(f"this PyAV has no {CODECS[requested][0]} encoder for "
                             f"{requested}; try --video-codec auto")
        return requested
    for name in CODECS:
        if available(name):
            return name
    raise RuntimeError(f"PyAV can encode none of {[c[0] for c in CODECS.values()]}")


class VideoWriter:
    """Appends RGB frames (H, W, 3) uint8 of one camera to an MP4 at a fixed rate."""

    def __init__(self, path: Path, codec: str, fps: int, height: int, width: int) -> None:
        import av

        os.environ.setdefault("SVT_LOG", "1")  # SVT-AV1 prints its whole config otherwise
        encoder, _, options = CODECS[codec]
        path.parent.mkdir(parents=True, exist_ok=True)
        self.container = av.open(str(path), "w", format="mp4")
        self.stream = self.container.add_stream(encoder, rate=Fraction(fps))
        self.stream.width, self.stream.height = width, height
        self.stream.pix_fmt = "yuv420p"
        self.stream.options = dict(options)
        self.frames = 0

    def add(self, frames: np.ndarray) -> None:
        import av

        for img in frames:
            frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(img), format="rgb24")
            frame.pts = self.frames
            for packet in self.stream.encode(frame):
                self.container.mux(packet)
            self.frames += 1

    def close(self) -> None:
        for packet in self.stream.encode():
            self.container.mux(packet)
        self.container.close()


def read_video(path: Path | str) -> np.ndarray:
    """Every frame of an MP4 as (n, H, W, 3) uint8 RGB, in presentation order."""
    import av

    with av.open(str(path)) as c:
        stream = c.streams.video[0]
        frames = sorted(((f.pts, f.to_ndarray(format="rgb24")) for f in c.decode(stream)),
                        key=lambda pf: pf[0])
    return np.stack([f for _, f in frames])


def psnr_db(a: np.ndarray, b: np.ndarray) -> float:
    """Peak signal-to-noise ratio of 8-bit images (inf when identical)."""
    mse = float(np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2))
    return float("inf") if mse == 0 else 10.0 * float(np.log10(255.0 ** 2 / mse))


def encode_depth_png(depth: np.ndarray) -> bytes:
    """One (H, W) uint16 depth frame (mm) as a 16-bit greyscale PNG."""
    import cv2

    ok, buf = cv2.imencode(".png", np.ascontiguousarray(depth, dtype=np.uint16))
    if not ok:
        raise RuntimeError("PNG encoding of a depth frame failed")
    return buf.tobytes()


def decode_depth_png(data: bytes) -> np.ndarray:
    import cv2

    img = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    if img is None or img.dtype != np.uint16:
        raise ValueError("not a 16-bit PNG")
    return img
