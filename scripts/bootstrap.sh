#!/usr/bin/env bash
# Set up braille-twin on a fresh Debian machine (idempotent; safe to re-run).
#   1. system packages: liblouis and its official Python binding (python3-louis, pure ctypes,
#      installed into the *system* dist-packages), a CJK font for previews of Chinese plates;
#   2. a virtual environment in .venv (Python >= 3.11);
#   3. `pip install -e .[dev]`, redone only when pyproject.toml changes.
# The venv does not see the system dist-packages; plates/liblouis.py loads the `louis` package
# from there on purpose (and only that package). Set BRAILLE_TWIN_LOUIS_DIR to use another copy.
set -euo pipefail
cd "$(dirname "$0")/.."

APT_PACKAGES=(liblouis20 liblouis-data liblouis-bin python3-louis fonts-wqy-microhei)
missing=()
for p in "${APT_PACKAGES[@]}"; do
    dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p")
done
if ((${#missing[@]})); then
    echo "[bootstrap] installing system packages: ${missing[*]}"
    SUDO=""
    if [[ $(id -u) -ne 0 ]]; then SUDO="sudo"; fi
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${missing[@]}" >/dev/null
fi

PYTHON=${PYTHON:-python3}
if [[ ! -x .venv/bin/python ]]; then
    echo "[bootstrap] creating .venv with $($PYTHON --version)"
    $PYTHON -m venv .venv
fi

stamp=".venv/.bootstrap-stamp"
want=$(sha256sum pyproject.toml | cut -d' ' -f1)
if [[ ! -f $stamp || $(cat "$stamp") != "$want" ]]; then
    echo "[bootstrap] pip install -e .[dev]"
    .venv/bin/python -m pip install -q --upgrade pip >/dev/null
    .venv/bin/python -m pip install -q -e ".[dev]"
    echo "$want" >"$stamp"
fi
.venv/bin/python -c "import plates.liblouis as L; L.load_louis()" >/dev/null
echo "[bootstrap] ready: .venv ($(.venv/bin/python --version))"
