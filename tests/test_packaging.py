import subprocess
import sys
import zipfile
from pathlib import Path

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
    for required in ["conf/plates.yaml", "plates/corpus/corpus.yaml", "plates/cli.py"]:
        assert required in names
    # every package of the checkout (each sub-package too) is in the wheel
    root = Path(__file__).resolve().parents[1]
    packages = [d for d in root.iterdir() if (d / "__init__.py").is_file() and d.name not in ("tests", "benchmarks")]
    assert {"common", "plates", "twin", "expert", "learn", "reconstruct", "conf"} <= {d.name for d in packages}
    for pkg in packages:
        for init in pkg.glob("**/__init__.py"):
            assert init.relative_to(root).as_posix() in names, init
    assert not any(n.startswith("tests/") for n in names)
    entry = next(n for n in names if n.endswith("entry_points.txt"))
    text = zipfile.ZipFile(wheel).read(entry).decode()
    scripts = [line.split(" = ")[1] for line in text.splitlines() if " = " in line]
    assert "plates.cli:main" in scripts and "reconstruct.cli:main" in scripts and len(scripts) == 8
    for target in scripts:  # each console script's module is shipped
        assert target.split(":")[0].replace(".", "/") + ".py" in names, target
