"""Digest of a pipeline run's outputs, to show that a refactor left them byte-identical.

    python scripts/outputs_digest.py outputs/quick-pipeline > before.json
    # ... change the code, re-run `braille-pipeline pipeline=quick out_dir=outputs/quick-pipeline force=true`
    python scripts/outputs_digest.py outputs/quick-pipeline > after.json && diff before.json after.json

What is compared: the dataset's data files (its ``checksums.json``) and its info/stats, every plate's
files, ``table1.json`` and ``table2.json`` (without wall-clock seconds), the training curves, the
weights of ``policy.pt``, and every retained set ``read/retained/*/*.npz`` (its arrays and decoded
images, so that the digest does not depend on how the images are stored). What is left out is what
legitimately differs between two runs of the same config: timings, the git commit and the paths in
provenance, figures (PNG metadata is byte-stable, but they are derived from the compared data).
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import numpy as np

from learn.closed_loop.retained import load_retained


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()[:16]


def _json_without(path: Path, drop: tuple[str, ...]) -> str:
    obj = json.loads(path.read_text(encoding="utf-8"))

    def strip(o):
        if isinstance(o, dict):
            return {k: strip(v) for k, v in o.items() if k not in drop}
        if isinstance(o, list):
            return [strip(v) for v in o]
        return o

    return _sha(json.dumps(strip(obj), sort_keys=True).encode())


def digest(root: Path) -> dict:
    """Name → short sha256 of every compared output under a pipeline's ``out_dir``."""
    out: dict[str, str] = {}
    ds = root / "collect" / "dataset"
    if ds.is_dir():
        out |= {f"dataset/{k}": v[:16] for k, v in json.loads((ds / "meta" / "checksums.json").read_text()).items()}
        out["dataset/meta/info.json"] = _sha((ds / "meta" / "info.json").read_bytes())
        out["dataset/meta/stats.json"] = _sha((ds / "meta" / "stats.json").read_bytes())
    for p in sorted((root / "plates").glob("*/*")):
        out[str(p.relative_to(root))] = _sha(p.read_bytes())
    if (root / "plates" / "plates.json").is_file():
        out["plates/plates.json"] = _json_without(root / "plates" / "plates.json", ("seconds",))
    for rel in ("train/table1.json", "read/table2.json"):
        if (root / rel).is_file():
            out[rel] = _json_without(root / rel, ("seconds",))
    if (root / "train" / "curves.csv").is_file():
        lines = (root / "train" / "curves.csv").read_text().splitlines()
        head = lines[0].split(",")
        keep = [i for i, h in enumerate(head) if "second" not in h]
        out["train/curves.csv"] = _sha("\n".join(",".join(r.split(",")[i] for i in keep) for r in lines).encode())
    if (root / "train" / "policy.pt").is_file():
        import torch

        ck = torch.load(root / "train" / "policy.pt", weights_only=True, map_location="cpu")
        h = hashlib.sha256()
        for k in sorted(ck["model"]):
            h.update(k.encode())
            h.update(ck["model"][k].numpy().tobytes())
        out["train/policy.pt[model]"] = h.hexdigest()[:16]
    for p in sorted((root / "read" / "retained").glob("*/*.npz")):
        z = load_retained(p)  # the decoded images: the same digest whichever way they are stored
        h = hashlib.sha256()
        for k in sorted(z):
            h.update(k.encode())
            h.update(np.ascontiguousarray(z[k]).tobytes())
        out[str(p.relative_to(root))] = h.hexdigest()[:16]
    return out


if __name__ == "__main__":
    if len(sys.argv) != 2 or not Path(sys.argv[1]).is_dir():
        sys.exit("usage: python scripts/outputs_digest.py <pipeline out_dir>")
    print(json.dumps(digest(Path(sys.argv[1])), indent=1, sort_keys=True))
