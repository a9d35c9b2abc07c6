"""The reading's rerun recording: each line's retained images and poses, its fused maps and decoded text."""

from __future__ import annotations

import numpy as np

from learn.closed_loop.reconstruction import LineResult
from learn.closed_loop.retained import png


def log_line(rec, lr: LineResult, index: int) -> None:
    """Log one line (the ``index``-th of the run) to the recording stream ``rec``."""
    import rerun as rr

    base = f"read/{lr.plate_id}/line{lr.line}"
    for i, r in enumerate(lr.reading.retained):
        rec.set_time("location", sequence=index * 100 + i)
        rec.log(f"{base}/retained", rr.EncodedImage(contents=png(r.image), media_type="image/png"))
        rec.log(f"{base}/pose", rr.Transform3D(translation=r.T_BS_measured[:3, 3], mat3x3=r.T_BS_measured[:3, :3]))
    rec.set_time("location", sequence=index * 100 + 99)
    rec.log(f"{base}/M", rr.Image((np.clip(lr.fused.M, 0, 1) * 255).astype(np.uint8)))
    rec.log(f"{base}/M_r", rr.Image(lr.M_r))
    d = lr.decoded
    rec.log(f"{base}/decoded", rr.TextLog(f"{d.braille} → {d.text}" + (f" ({d.pinyin})" if d.pinyin else "")
                                          + f" [{d.method}{', uncertain: ' + d.reason if d.uncertain else ''}]"
                                          + f" · plate: {lr.truth_text}"))
