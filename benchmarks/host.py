"""The machine a benchmark ran on, for its JSON: timings from two hosts compare only beside this.

Our 2-core machines differ by more than their core count (a Zen 1, a Zen 3 and a Zen 5 EPYC, a
2.0 GHz Xeon): the policy's convolutions follow the vector units (AVX-512, VNNI, bfloat16), the
twin's presses the scalar core. :func:`host` names the CPU, the cores this process may use and the
vector extensions the kernel reports, so a result says which host it describes.
"""

from __future__ import annotations

import os
import platform
from pathlib import Path

SIMD = ("avx2", "fma", "avx512f", "avx512_vnni", "avx512_bf16", "amx_tile")  # in the order they arrived


def host(cpuinfo: str | Path = "/proc/cpuinfo") -> dict:
    """``{"cpu", "cpu_family", "cores", "simd", "python", "machine"}`` of this machine.

    ``cpu`` and ``cpu_family`` come from the first processor of ``cpuinfo`` (``None`` where it cannot
    be read: not Linux); ``cores`` is the number this process may run on; ``simd`` the extensions of
    :data:`SIMD` its flags list.
    """
    first: dict[str, str] = {}
    try:
        for line in Path(cpuinfo).read_text(encoding="utf-8", errors="replace").splitlines():
            if not line.strip():
                if first:
                    break  # the first processor's block is enough
                continue
            key, _, value = line.partition(":")
            first.setdefault(key.strip(), value.strip())
    except OSError:
        pass
    flags = set(first.get("flags", "").split())
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        cores = os.cpu_count()
    family = first.get("cpu family")
    return {"cpu": first.get("model name"), "cpu_family": int(family) if family and family.isdigit() else None,
            "cores": cores, "simd": [f for f in SIMD if f in flags], "python": platform.python_version(),
            "machine": platform.machine()}
