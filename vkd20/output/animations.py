"""An animation to files: lossless WebP, APNG (.png), GIF, NPY (N x H x W x 4 float32, linear) or a folder of
numbered PNGs, with one JSON sidecar -- both or neither, like single frames (vkd20/output/images.py).

Frames are handed to a worker thread through a bounded queue and encoded there while the next one renders.
WebP is encoded frame by frame as the frames arrive (libwebp's animation encoder, through Pillow, pulls
each frame when it needs it), so a long turntable holds only the compressed stream; a folder is written
frame by frame into a hidden folder that is renamed into place at the end. APNG and GIF need every frame
at once (Pillow computes the differences between frames), and NPY is one array: those hold the frames in
memory, bounded by MAX_HELD_BYTES.
"""

from __future__ import annotations

import io
import os
import queue
import shutil
import threading
from pathlib import Path

import numpy as np
from PIL import Image

from vkd20.atomic import json_text, output_folder_is_dir, png_bytes, remove_quietly
from vkd20.errors import RenderError, UserError, show
from vkd20.output.images import commit_files

KINDS = {".webp": "webp", ".png": "apng", ".gif": "gif", ".npy": "npy"}
MAX_HELD_BYTES = 2 << 30      # APNG, GIF and NPY keep every frame until the file is written
SIDECAR = "animation.json"    # a folder output's sidecar, inside it


def animation_kind(path: Path) -> str:
    """webp, apng, gif, npy, or folder (a name ending in a slash or without a suffix, or an empty folder)."""
    text, path = str(path), Path(path)
    if text.endswith(("/", os.sep)) or output_folder_is_dir(path, path) or not path.suffix:
        if path.exists() and (not path.is_dir() or any(path.iterdir())):
            raise UserError(f"cannot write frames into {path}: it exists and is not an empty folder")
        if not output_folder_is_dir(path.parent, path):
            raise UserError(f"output folder does not exist: {path.parent}")
        return "folder"
    kind = KINDS.get(path.suffix.lower())
    if kind is None or not path.stem:
        raise UserError(f"an animation is written as {', '.join(KINDS)} or a folder (a name ending in /), "
                        f"got {show(text)}")
    if not output_folder_is_dir(path.parent, path):
        raise UserError(f"output folder does not exist: {path.parent}")
    return kind


def sidecar_of(path: Path, kind: str) -> Path:
    return Path(path) / SIDECAR if kind == "folder" else Path(f"{path}.json")


def check_size(kind: str, frames: int, width: int, height: int) -> None:
    """Refuse, before any frame, an APNG, GIF or NPY that would hold more than MAX_HELD_BYTES."""
    per_frame = width * height * (16 if kind == "npy" else 3)
    if kind in ("apng", "gif", "npy") and frames * per_frame > MAX_HELD_BYTES:
        raise UserError(f"{frames} frames of {width}x{height} as {kind} need {frames * per_frame / 2**30:.1f} GiB "
                        f"held at once (limit {MAX_HELD_BYTES / 2**30:g} GiB): write .webp or a folder instead")


class _End:
    """The queue's last item."""


class _Frames(Image.Image):
    """A multi-frame image whose frame i is taken from the queue when Pillow's encoder seeks to it, so the
    WebP animation encoder runs while the frames are still being rendered."""

    def __init__(self, take, n: int):
        super().__init__()
        self._take, self.n_frames, self.is_animated = take, n, n > 1
        self._first = take()
        self._show(self._first)
        self._index = 0

    def _show(self, img: Image.Image) -> None:
        self.im, self._mode, self._size = img.im, img.mode, img.size

    def seek(self, frame: int) -> None:
        if frame == self._index:
            return
        self._show(self._first if frame == 0 else self._take())
        self._index = frame

    def tell(self) -> int:
        return self._index


class AnimationWriter:
    """with AnimationWriter(path, kind, n, fps) as w: w.add(result) per frame; w.finish(sidecar)."""

    def __init__(self, path: Path, kind: str, frames: int, fps: float):
        self.path, self.kind, self.frames, self.fps = Path(path), kind, frames, float(fps)
        self._queue: queue.Queue = queue.Queue(maxsize=3)       # bounded: rendering waits for a slow encoder
        self._error: BaseException | None = None
        self._data: bytes | None = None
        self._folder = self.path.with_name(f".{self.path.name}.tmp{os.getpid()}") if kind == "folder" else None
        if self._folder is not None:
            self._folder.mkdir()
        self._added = 0
        self._thread = threading.Thread(target=self._work, name="vkd20-encode", daemon=True)
        self._thread.start()

    # ---- the rendering side ---------------------------------------------------------------------------
    def add(self, result) -> None:
        """One frame (a RenderResult: its 8-bit pixels, or its float image for NPY)."""
        self.add_pixels(result.image if self.kind == "npy" else result.rgba8[..., :3])

    def add_pixels(self, pixels: np.ndarray) -> None:
        """One frame as an array: uint8 (H, W, 3) sRGB, or float32 (H, W, 4) linear for NPY."""
        if self._error is not None:
            raise self._failure()
        self._put(np.ascontiguousarray(pixels))
        self._added += 1

    def finish(self, sidecar: dict | None) -> None:
        """Wait for the encoder, then put the file (or folder) and its sidecar in place, both or neither
        (sidecar None: the file alone, e.g. a figure)."""
        if self._added != self.frames:
            raise RenderError(f"{self._added} of {self.frames} frames were rendered")
        self._put(_End)
        self._thread.join()
        if self._error is not None:
            raise self._failure()
        try:
            if self._folder is not None:
                if sidecar is not None:
                    (self._folder / SIDECAR).write_text(json_text(sidecar))
                if self.path.is_dir():
                    self.path.rmdir()         # an empty folder named as the output: replaced whole
                os.replace(self._folder, self.path)
                self._folder = None
            else:
                side = [] if sidecar is None else [(sidecar_of(self.path, self.kind), json_text(sidecar).encode())]
                commit_files(self.path, [(self.path, self._data), *side])
        except OSError as exc:
            raise RenderError(f"cannot write {self.path}: {exc.strerror or exc}") from None
        finally:
            self.abort()

    def abort(self) -> None:
        """Stop the encoder and remove whatever was written (safe to call twice)."""
        if self._thread.is_alive():
            self._error = self._error or RenderError("aborted")
            while self._thread.is_alive():
                try:
                    self._queue.put(_End, timeout=0.05)
                except queue.Full:
                    try:
                        self._queue.get_nowait()
                    except queue.Empty:
                        pass
            self._thread.join()
        if self._folder is not None:
            shutil.rmtree(self._folder, ignore_errors=True)
            remove_quietly(self._folder)
            self._folder = None

    def __enter__(self) -> AnimationWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.abort()

    def _put(self, item) -> None:
        while True:
            try:
                self._queue.put(item, timeout=0.1)
                return
            except queue.Full:
                if self._error is not None or not self._thread.is_alive():
                    raise self._failure() from None

    def _failure(self) -> RenderError:
        exc = self._error
        if isinstance(exc, RenderError | UserError):
            return exc
        return RenderError(f"cannot write {self.path}: {getattr(exc, 'strerror', None) or exc}")

    # ---- the encoding side (worker thread) ------------------------------------------------------------
    def _take(self):
        item = self._queue.get()
        if item is _End or self._error is not None:
            raise _Stop
        return item

    def _work(self) -> None:
        try:
            {"webp": self._webp, "apng": self._held, "gif": self._held, "npy": self._npy,
             "folder": self._png_folder}[self.kind]()
            if self._queue.get() is not _End:          # a frame more than announced
                raise RenderError("more frames than announced")
        except _Stop:
            pass
        except BaseException as exc:                   # reported on the rendering side by add()/finish()
            self._error = exc

    def _image(self) -> Image.Image:
        return Image.fromarray(self._take())

    def _webp(self) -> None:
        buf = io.BytesIO()
        frames = _Frames(self._image, self.frames)
        # lossless; quality and method 0 are the encoder's least effort: 4 ms a 256x256 frame instead of 35 at
        # 100/1, for files about 25 % larger (measured on a turntable of the default scene)
        frames.save(buf, "WEBP", save_all=self.frames > 1, lossless=True, quality=0, method=0,
                    duration=round(1000 / self.fps), loop=0)
        self._data = buf.getvalue()

    def _held(self) -> None:
        images = [self._image() for _ in range(self.frames)]
        buf = io.BytesIO()
        fmt = "PNG" if self.kind == "apng" else "GIF"
        images[0].save(buf, fmt, save_all=True, append_images=images[1:], duration=round(1000 / self.fps),
                       loop=0, **({"optimize": False} if fmt == "GIF" else {}))
        self._data = buf.getvalue()

    def _npy(self) -> None:
        first = self._take()
        stack = np.empty((self.frames, *first.shape), np.float32)
        stack[0] = first
        for i in range(1, self.frames):
            stack[i] = self._take()
        buf = io.BytesIO()
        np.save(buf, stack)
        self._data = buf.getvalue()

    def _png_folder(self) -> None:
        digits = max(4, len(str(self.frames - 1)))
        for i in range(self.frames):
            (self._folder / f"frame_{i:0{digits}d}.png").write_bytes(png_bytes(self._take(), compress_level=3))


class _Stop(Exception):
    """The rendering side ended the run early."""
