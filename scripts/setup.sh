#!/usr/bin/env bash
# Idempotent set-up for dropbench: system libraries (Mesa EGL/llvmpipe, a libLLVM that
# Dr.Jit's LLVM backend accepts), then .venv with the pinned package. A second run only
# checks and returns in about a second.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
say() { [ -n "${DROPBENCH_QUIET:-}" ] || printf 'setup: %s\n' "$*" >&2; }

# --- system libraries -------------------------------------------------------------
# --test: also what the tests need (Chromium and its driver, to check the HTML report in a
# real browser)
need=()
if [ "${1:-}" = --test ]; then
  command -v chromium >/dev/null || need+=(chromium)
  command -v chromedriver >/dev/null || need+=(chromium-driver)
fi
libs="$(ldconfig -p 2>/dev/null || true)"
grep -q 'libEGL.so.1 ' <<<"$libs" || need+=(libegl1)
grep -q 'libGL.so.1 ' <<<"$libs" || need+=(libgl1)
grep -q 'libEGL_mesa.so.0 ' <<<"$libs" || need+=(libegl-mesa0)
ls /usr/lib/*/dri/swrast_dri.so /usr/lib/*/dri/kms_swrast_dri.so >/dev/null 2>&1 || need+=(libgl1-mesa-dri)
# Dr.Jit 1.5 aborts on libLLVM 15 ("Cannot select fminimum"); 16 or newer works.
grep -qE 'libLLVM(-|\.so\.)(1[6-9]|[2-9][0-9])' <<<"$libs" || need+=(libllvm19)
if [ ${#need[@]} -gt 0 ]; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    say "installing system packages: ${need[*]}"
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq >&2
    apt-get install -y -qq --no-install-recommends "${need[@]}" >&2
  else
    echo "setup: missing system packages: ${need[*]}" >&2
    echo "setup: run:  sudo apt-get update && sudo apt-get install -y ${need[*]}" >&2
    exit 2
  fi
fi

# --- Python environment -------------------------------------------------------------
py="${PYTHON:-python3}"
if ! "$py" -c 'import sys; sys.exit(sys.version_info < (3, 11))' 2>/dev/null; then
  echo "setup: dropbench needs Python >= 3.11 (tomllib); set PYTHON=/path/to/python3.11" >&2
  exit 2
fi
stamp_want="$(cat pyproject.toml scripts/setup.sh | sha256sum | cut -c1-16)"
if [ -x .venv/bin/python ] && [ "$(cat .venv/.dropbench-stamp 2>/dev/null)" = "$stamp_want" ]; then
  exit 0
fi
[ -x .venv/bin/python ] || { say "creating .venv"; "$py" -m venv .venv; }
say "installing dropbench and its pinned dependencies into .venv"
if ! .venv/bin/python -m pip install -q --disable-pip-version-check -e '.[test,flip]' \
    >.venv/pip.log 2>&1; then
  tail -20 .venv/pip.log >&2
  echo "setup: pip install failed (full log: .venv/pip.log)" >&2
  exit 1
fi
echo "$stamp_want" > .venv/.dropbench-stamp
