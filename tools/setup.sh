#!/usr/bin/env bash
# One-time, idempotent set-up: a libLLVM >= 17 for Dr.Jit's CPU backend and the .venv with craneval.
# Quick when already done: the venv is rebuilt only when pyproject.toml is newer than its stamp.
set -euo pipefail
cd "$(dirname "$0")/.."

have_llvm() {
  local f v
  for f in /usr/lib/*-linux-gnu/libLLVM*.so* /usr/lib/llvm-*/lib/libLLVM*.so*; do
    [ -e "$f" ] || continue
    v=$(basename "$f" | sed -E 's/^libLLVM-?([0-9]+).*/\1/')
    [[ "$v" =~ ^[0-9]+$ ]] && [ "$v" -ge 17 ] && return 0
  done
  return 1
}

if ! have_llvm; then
  echo "setup: no libLLVM >= 17 found; installing Debian's libllvm19 (Dr.Jit's CPU backend needs it)"
  if [ "$(id -u)" -ne 0 ]; then SUDO=sudo; else SUDO=; fi
  $SUDO apt-get update -qq
  $SUDO apt-get install -y -qq libllvm19 >/dev/null
fi

PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  echo "setup: creating .venv"
  "$PY" -m venv .venv
fi
if [ ! -f .venv/.craneval-installed ] || [ pyproject.toml -nt .venv/.craneval-installed ]; then
  echo "setup: installing craneval into .venv"
  .venv/bin/python -m pip install -q --upgrade pip
  .venv/bin/python -m pip install -q -e '.[test]'
  touch .venv/.craneval-installed
fi
