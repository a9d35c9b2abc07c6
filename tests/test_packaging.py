import subprocess
import sys
import zipfile

import pytest


@pytest.mark.slow
def test_wheel_ships_configs_and_corpus(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(tmp_path), "."],
        capture_output=True, text=True, timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    (wheel,) = tmp_path.glob("braille_twin-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    for required in ["conf/plates.yaml", "plates/corpus/corpus.yaml", "plates/cli.py", "twin/__init__.py",
                     "expert/__init__.py", "learn/__init__.py", "reconstruct/__init__.py"]:
        assert required in names
    assert not any(n.startswith("tests/") for n in names)
    entry = next(n for n in names if n.endswith("entry_points.txt"))
    assert "braille-plates = plates.cli:main" in zipfile.ZipFile(wheel).read(entry).decode()
