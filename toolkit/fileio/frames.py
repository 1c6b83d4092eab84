"""The one frame reader for image files and videos, and the PNG options of written frames.

Part of :mod:`toolkit.fileio`; import from there.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from ..checks import MAX_IMAGE_PIXELS, check_image_size
from .reading import mode_problem, read_bytes


def png_params(*, level: int = 1, huffman: bool = False) -> list[int]:
    """``cv2.imwrite`` / ``cv2.imencode`` parameters for a camera image written as PNG.

    Every row is filtered by PNG's "up" predictor instead of libpng's per-row choice
    among all five filters, which costs more than it gains on camera images. Measured on
    this project's 2-core VM (OpenCV 5.1, ``docs/EXPERIMENTS.md``, "PNG frames"): a
    simulated 480 px frame with sensor noise 25.8 ms / 343 KB at zlib level 3 with every
    filter tried, 9.1 ms / 373 KB at level 1 with "up", 6.3 ms / 317 KB with Huffman
    coding alone; a real 1920x1080 frame (Pose2Sim's) 131 ms / 1103 KB, 43 ms / 1081 KB,
    56 ms / 1960 KB. PNG is lossless: the pixels read back are the same whichever is used.

    Parameters
    ----------
    level : int, default 1
        zlib compression level, 0 (stored) to 9.
    huffman : bool, default False
        Huffman coding alone, no string matching (``IMWRITE_PNG_STRATEGY_HUFFMAN_ONLY``):
        smaller and faster on images whose noise leaves no repeated strings (simulated
        footage), larger on smooth real footage.

    Returns
    -------
    list of int
    """
    import cv2

    params = [cv2.IMWRITE_PNG_COMPRESSION, int(level)]
    if huffman:
        params += [cv2.IMWRITE_PNG_STRATEGY, cv2.IMWRITE_PNG_STRATEGY_HUFFMAN_ONLY]
    if hasattr(cv2, "IMWRITE_PNG_FILTER"):  # builds without the option choose per row, as before
        params += [cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_UP]
    return params


def read_image(path: str | os.PathLike, *, grey: bool = False, error: type[ValueError] = ValueError) -> np.ndarray:
    """Read an image file as RGB ``(h, w, 3)`` uint8, or grey ``(h, w)`` uint8 with ``grey``.

    A grey file is returned as grey RGB. Raises ``error`` naming the file: missing,
    not a regular file, larger than ``toolkit.checks.check_image_size`` allows (read from
    the file's header before anything is decoded: a 400 KB PNG can hold 20000 x 20000
    pixels, 1.2 GB decoded), or not a decodable image.
    """
    import cv2

    raw = read_bytes(path, error=error)
    _check_header_size(raw, path, error=error)
    data = np.frombuffer(raw, dtype=np.uint8)
    img = cv2.imdecode(data, cv2.IMREAD_GRAYSCALE if grey else cv2.IMREAD_COLOR) if data.size else None
    if img is None:
        raise error(f"{os.fspath(path)}: unreadable image (not a valid image file)")
    return img if grey else cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def _check_header_size(raw: bytes, path: str | os.PathLike, *, error: type[ValueError]) -> None:
    """Refuse an image whose header declares more pixels than studiocap reads, before decoding.

    The header is read by Pillow (``Image.open`` parses it and decodes nothing); a file Pillow
    cannot parse is left to OpenCV's decoder, which says whether it is an image at all.
    """
    import io

    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(io.BytesIO(raw)) as im:
            size = im.size
    except Image.DecompressionBombError:  # Pillow's own limit (179 Mpx) is above ours
        raise error(f"{os.fspath(path)}: the image declares more pixels than Pillow opens (a decompression bomb?), "
                    f"more than the {MAX_IMAGE_PIXELS // 2**20} Mpx studiocap accepts") from None
    except (UnidentifiedImageError, OSError, ValueError, SyntaxError):
        return
    try:
        check_image_size(size, name="image")
    except (TypeError, ValueError) as exc:
        raise error(f"{os.fspath(path)}: {exc}") from None


def _have_av() -> bool:
    try:
        import av  # noqa: F401
    except ImportError:
        return False
    return True


class VideoReader:
    """A video file read frame by frame: PyAV (``pip install av``) where installed, else OpenCV.

    Parameters
    ----------
    path : path-like
    reader : {'auto', 'av', 'opencv'}
    error : ValueError subclass

    Attributes
    ----------
    size : (int, int)
        ``(width, height)`` [px].
    fps : float
        The stream's average rate [1/s] (0 if unknown).
    frame_count : int
        Frames the container announces (0 if unknown; decoding may give fewer or more).
    """

    def __init__(self, path: str | os.PathLike, *, reader: str = "auto", error: type[ValueError] = ValueError) -> None:
        self.path = Path(os.fspath(path))
        self.error = error
        if reader not in ("auto", "av", "opencv"):
            raise ValueError(f"reader must be one of {{'auto', 'av', 'opencv'}}, got {reader!r}")
        try:  # a pipe or a device is never opened: a decoder would block on it
            problem = mode_problem(os.stat(self.path).st_mode)
        except FileNotFoundError:
            problem = "no such video file"
        except OSError as exc:
            problem = f"cannot read: {exc.strerror or exc}"
        if problem:
            raise error(f"{self.path}: {problem}")
        self.reader = ("av" if _have_av() else "opencv") if reader == "auto" else reader
        if self.reader == "av":
            import av

            try:
                with av.open(str(self.path)) as c:
                    s = c.streams.video[0]
                    self.size = (int(s.codec_context.width), int(s.codec_context.height))
                    self.fps = float(s.average_rate or 0)
                    self.frame_count = int(s.frames or 0)
            except (av.FFmpegError, IndexError) as exc:
                raise error(f"{self.path}: not a readable video: {exc}") from None
        else:
            import cv2

            cap = cv2.VideoCapture(str(self.path))
            try:
                if not cap.isOpened():
                    raise error(f"{self.path}: not a readable video (OpenCV)")
                self.size = (int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)))
                self.fps = float(cap.get(cv2.CAP_PROP_FPS) or 0)
                self.frame_count = max(int(cap.get(cv2.CAP_PROP_FRAME_COUNT)), 0)
            finally:
                cap.release()
        if self.size[0] > 0 and self.size[1] > 0:  # bounded before a frame is decoded (0: not announced)
            try:
                check_image_size(self.size, name="its frames")
            except (TypeError, ValueError) as exc:
                raise error(f"{self.path}: {exc}") from None

    def frames(self, *, grey: bool = False) -> Iterator[tuple[np.ndarray, int | None]]:
        """Yield ``(image, time_ns)`` per decoded frame: RGB ``(h, w, 3)`` (or grey
        ``(h, w)``) uint8 and the presentation time [ns] from the stream's start (None
        if unknown)."""
        import cv2

        if self.reader == "av":
            import av

            with av.open(str(self.path)) as c:
                try:
                    for fr in c.decode(video=0):
                        t = None if fr.time is None else int(round(fr.time * 1e9))
                        yield fr.to_ndarray(format="gray" if grey else "rgb24"), t
                except av.FFmpegError:
                    return  # a damaged tail ends the stream: callers count what they got
            return
        cap = cv2.VideoCapture(str(self.path))
        try:
            while True:
                ok, bgr = cap.read()
                if not ok:
                    return
                t = int(round(cap.get(cv2.CAP_PROP_POS_MSEC) * 1e6))
                yield cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY if grey else cv2.COLOR_BGR2RGB), t
        finally:
            cap.release()


def iter_video_frames(path: str | os.PathLike, *, grey: bool = False, reader: str = "auto",
                      error: type[ValueError] = ValueError) -> Iterator[np.ndarray]:
    """Yield the frames of a video as RGB ``(h, w, 3)`` (or grey ``(h, w)``) uint8."""
    for img, _ in VideoReader(path, reader=reader, error=error).frames(grey=grey):
        yield img


def read_video_frame(path: str | os.PathLike, index: int, *, error: type[ValueError] = ValueError) -> np.ndarray:
    """Frame ``index`` (0-based) of a video as RGB ``(h, w, 3)`` uint8 (OpenCV seek)."""
    import cv2

    cap = cv2.VideoCapture(os.fspath(path))
    try:
        if not cap.isOpened():
            raise error(f"{os.fspath(path)}: cannot open the video")
        cap.set(cv2.CAP_PROP_POS_FRAMES, int(index))
        ok, img = cap.read()
    finally:
        cap.release()
    if not ok:
        raise error(f"{os.fspath(path)}: cannot read frame {index}")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
