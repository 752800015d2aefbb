#!/usr/bin/env bash
# One idempotent setup step: Debian GL libraries for off-screen rendering, a .venv,
# and the package in editable mode. Quick (a few seconds) when already done.
set -euo pipefail
cd "$(dirname "$0")"

# Off-screen rendering needs Mesa's OSMesa and EGL (llvmpipe on CPU, the driver's EGL on GPU).
apt_pkgs=(libosmesa6 libegl1 libegl-mesa0 libgl1-mesa-dri)
missing=()
for p in "${apt_pkgs[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
    echo "[setup] installing Debian packages: ${missing[*]}"
    SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${missing[@]}"
fi

if [ ! -x .venv/bin/python ]; then
    echo "[setup] creating .venv"
    python3 -m venv .venv
fi

# Reinstall only when pyproject.toml changed since the last successful install.
stamp=.venv/.iris_vision_installed
if [ ! -f "$stamp" ] || [ pyproject.toml -nt "$stamp" ]; then
    echo "[setup] pip install -e .[dev]"
    .venv/bin/python -m pip install -q --upgrade pip
    .venv/bin/python -m pip install -q -e ".[dev]"
    touch "$stamp"
fi
