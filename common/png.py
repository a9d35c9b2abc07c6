"""Fast lossless PNG for the twin's 8-bit tactile images (recordings and retained sets).

:func:`encode` stores each row as its difference to the row's previous pixel (the Sub filter) and
Huffman-codes it without zlib's match search. A tactile image is sensor noise on a smooth field, where
the match search finds little: on the main job's retained images 3.4 ms and 115 kB an image, against
5.2 ms and 116 kB with OpenCV's defaults (adaptive filters, run-length matches). OpenCV before 4.11 has
no filter flag and takes its default filters (the bytes differ, the pixels do not). The bytes are a
function of the pixels alone, so equal images give equal files.

(The dataset's shards use :func:`expert.dataset.encode_png`, zlib's run-length strategy: their images
are read far more often than they are written, and that format is the one LeRobot users expect.)
"""

from __future__ import annotations

import numpy as np


def encode(image: np.ndarray) -> bytes:
    """Lossless PNG bytes of a uint8 image (2-D grey, or 3-D with 3 or 4 channels)."""
    import cv2

    flags = [cv2.IMWRITE_PNG_COMPRESSION, 1, cv2.IMWRITE_PNG_STRATEGY, cv2.IMWRITE_PNG_STRATEGY_HUFFMAN_ONLY]
    if hasattr(cv2, "IMWRITE_PNG_FILTER"):
        flags += [cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_SUB]
    ok, buf = cv2.imencode(".png", image, flags)
    if not ok:
        raise RuntimeError(f"PNG encoding of a {image.shape} {image.dtype} image failed")
    return buf.tobytes()


def try_decode(data: bytes | None) -> np.ndarray | None:
    """The image of PNG (or other OpenCV-readable) bytes, as stored (grey stays 2-D); None if they are none."""
    import cv2

    return cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED) if data else None


def decode(data: bytes, what: str = "PNG") -> np.ndarray:
    """The image of PNG bytes, as stored (uint8; grey stays 2-D).

    Raises:
        ValueError: naming ``what`` when the bytes are not an image.
    """
    img = try_decode(data)
    if img is None:
        raise ValueError(f"{what}: {len(data)} bytes that are not a PNG image")
    return img
