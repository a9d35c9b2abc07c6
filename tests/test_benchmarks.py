"""The reading benchmark runs against the loop's current API and measures what it says (a smoke run)."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_read_benchmark_reconstructs_a_line_compares_lockstep_with_line_by_line_and_times_a_reading():
    small = ["plates=[en06]", "lines=[0]", "strategies=[single,oracle]", "decode.method=backtranslate",
             "figures=false"]
    proc = subprocess.run([sys.executable, "-m", "benchmarks.read", "--lines", "1", "--jobs", "1",
                           *[f"--override={o}" for o in small]],
                          cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(proc.stdout)
    assert out["benchmark"] == "read"
    assert out["reconstruct_exact"] is True  # the oracle's ideal line of en06 reads back exactly
    assert 0 < out["reconstruct_ms_per_line"] < 10_000
    step = out["lockstep"]
    # the same lines (four strategies × one line) read both ways: the same number of retained locations
    assert step["line_by_line_batch1"]["locations"] == step["lockstep_batch8"]["locations"] > 0
    assert step["speedup"] > 0
    run = out["reading"]["jobs=1"]  # the reading ran as asked: one line of en06, two strategies
    assert run["table2"].keys() == {"single", "oracle"}
    assert run["presses"]["asked"] >= run["presses"]["pressed"] > 0
    assert 0 < run["reading_s"] < run["wall_s"]
    assert "reading_target" not in out  # a reduced reading is not held against the target
    assert out["host"]["cores"] >= 1 and out["host"]["machine"]  # the host the numbers describe


def test_twin_benchmark_times_the_sensor_its_contact_solve_the_camera_and_presses():
    proc = subprocess.run([sys.executable, "-m", "benchmarks.twin", "--frames", "3", "--presses", "2"],
                          cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(proc.stdout)
    sensor = out["sensor"]
    for case in ("ideal_contact", "tilted_deep"):
        solve = sensor[f"contact_solve_{case}"]  # the solve of the interference the frame met
        assert solve["cells_in_reach"] > 0 and solve["auto_ms"] > 0 and solve["fft_only_ms"] > 0
        assert sensor[case]["frames_per_s"] > 0
    assert all(r > 0 for r in out["ratio_sensor_over_camera"].values())
    assert out["host"]["cores"] >= 1


def test_the_host_is_named_from_the_first_processor_of_cpuinfo(tmp_path):
    from benchmarks.host import host

    (tmp_path / "cpuinfo").write_text(
        "processor\t: 0\nvendor_id\t: GenuineIntel\ncpu family\t: 6\n"
        "model name\t: Intel(R) Xeon(R) CPU @ 2.00GHz\nflags\t\t: fpu sse2 avx2 fma avx512f avx512_vnni\n\n"
        "processor\t: 1\nmodel name\t: another\nflags\t\t: fpu amx_tile\n")
    h = host(tmp_path / "cpuinfo")
    assert h["cpu"] == "Intel(R) Xeon(R) CPU @ 2.00GHz" and h["cpu_family"] == 6
    assert h["simd"] == ["avx2", "fma", "avx512f", "avx512_vnni"]  # no bfloat16, no AMX: the first processor's
    assert host(tmp_path / "missing")["cpu"] is None and host(tmp_path / "missing")["simd"] == []
