#!/usr/bin/env bash
# Idempotent set-up of the project environment: system library for drjit's LLVM backend,
# a virtual environment in .venv with the project installed (editable) and its dev tools.
# Re-running is cheap: each step checks before it acts.
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=${VENV:-.venv}
PYTHON=${PYTHON:-python3.11}

find_libllvm() {
  # drjit 1.5 needs LLVM >= 16 (Debian's 14/15 abort with "Cannot select ... fminimum").
  local c
  for c in /usr/lib/*-linux-gnu/libLLVM-19.so /usr/lib/llvm-19/lib/libLLVM.so /usr/lib/llvm-19/lib/libLLVM-19.so \
           /usr/lib/*-linux-gnu/libLLVM-18.so /usr/lib/llvm-18/lib/libLLVM.so; do
    [ -e "$c" ] && { echo "$c"; return 0; }
  done
  return 1
}

if [ -n "${DRJIT_LIBLLVM_PATH:-}" ] && [ -e "$DRJIT_LIBLLVM_PATH" ]; then
  LLVM="$DRJIT_LIBLLVM_PATH"
elif LLVM=$(find_libllvm); then
  :
elif [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
  echo "[bootstrap] installing libllvm19 (drjit's LLVM backend) with apt-get" >&2
  apt-get update -qq >/dev/null
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libllvm19 >/dev/null
  LLVM=$(find_libllvm) || { echo "[bootstrap] libllvm19 installed but libLLVM-19.so not found" >&2; exit 1; }
else
  cat >&2 <<MSG
[bootstrap] drjit's LLVM backend needs libLLVM 19 (Debian/Ubuntu package: libllvm19).
Install it as root (apt-get install libllvm19), or set DRJIT_LIBLLVM_PATH to a libLLVM >= 16
shared library, then run make again.
MSG
  exit 1
fi

if [ ! -x "$VENV/bin/python" ]; then
  command -v "$PYTHON" >/dev/null || { echo "[bootstrap] $PYTHON not found: bpy 5.0.1 needs Python 3.11" >&2; exit 1; }
  echo "[bootstrap] creating $VENV with $PYTHON" >&2
  "$PYTHON" -m venv "$VENV"
fi

stamp="$VENV/.dtof-installed"
want=$(cat pyproject.toml | sha256sum | cut -c1-16)
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  echo "[bootstrap] installing dtof-studio and its pinned dependencies into $VENV (first time: a few minutes)" >&2
  "$VENV/bin/python" -m pip install -q --upgrade pip
  # torch first, by exact version, so that nothing later can ask the resolver for another build.
  "$VENV/bin/python" -m pip install -q "torch==2.13.0"
  "$VENV/bin/python" -m pip install -q -e ".[dev]"
  echo "$want" > "$stamp"
fi

# Make the library path part of the environment itself, so that `.venv/bin/python`, `dtof` and
# plain `import mitsuba` work without the Makefile around them.
site=$("$VENV/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')
pth="$site/dtof_libllvm.pth"
line="import os; os.environ.setdefault('DRJIT_LIBLLVM_PATH', '$LLVM')"
if [ ! -f "$pth" ] || [ "$(cat "$pth")" != "$line" ]; then
  echo "$line" > "$pth"
fi
