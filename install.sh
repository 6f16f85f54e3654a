#!/usr/bin/env bash
# Install ctrlgym and everything its tests need on a fresh Debian machine with
# Python 3.11 (used by the README's quick start and by .ci/run).
set -euo pipefail
cd "$(dirname "$0")"
PY="${PYTHON:-python}"

# Headless rendering (MuJoCo's EGL backend on Mesa, no GPU needed), and a C
# compiler: the arm's default backend and the native vector envs compile
# ctrlgym's C loops against the installed MuJoCo on first use.
GL_PKGS="libegl1 libgl1-mesa-dri libopengl0"
missing=""
for p in $GL_PKGS; do
  dpkg -s "$p" >/dev/null 2>&1 || missing="$missing $p"
done
command -v cc >/dev/null || command -v gcc >/dev/null || missing="$missing gcc libc6-dev"
# headless Chromium: tests/test_site.py looks at the documentation site in it
command -v chromium >/dev/null || missing="$missing chromium"
if [ -n "$missing" ]; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    echo "installing Debian packages:$missing"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $missing
  else
    echo "warning: rendering, the C loops and the site test need the Debian packages:$missing (apt-get install them as root)" >&2
  fi
fi

# The CPU build of PyTorch first: an unpinned torch would pull a multi-GB CUDA build.
"$PY" -m pip install -q torch==2.13.0
# the tests, the optional extra of sweep/tune/report (Ray Tune, Optuna, rliable),
# the SBX (JAX) learners and the documentation site (MkDocs)
"$PY" -m pip install -q -e ".[test,sweep,sbx,docs]"
"$PY" -c "import ctrlgym, torch; print('ctrlgym', ctrlgym.__version__, '| torch', torch.__version__)"
