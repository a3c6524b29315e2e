#!/usr/bin/env bash
# Idempotent set-up of the hexdoor development environment.
#
#   1. Debian packages for headless MuJoCo rendering (OSMesa / EGL), video (ffmpeg) and the
#      browser test of the HTML report (chromium);
#      apt is skipped entirely when they are all installed already.
#   2. A virtualenv in .venv (created with `python3 -m venv` if missing).
#   3. pip upgraded, torch==2.13.0 first (the CPU wheel on this machine's disk),
#      then `pip install -c constraints.txt -e '.[dev,learn,train,ray]'` (constraints.txt pins the versions
#      the published numbers were measured with; pyproject.toml only asks torch>=2.2 and
#      stable-baselines3>=2.4, in its `train` extra), which also compiles the C kernels (setup.py).
#   4. A check that the C kernels import (rebuilt if their module went missing).
#
# A stamp file .venv/.installed-<hash> (hash of pyproject.toml, setup.py, the C source and its
# generated layout header, constraints.txt and this script) makes a second run a no-op for step 3.
# Environment knobs:
#   PYTHON=python3          interpreter used to create the venv
#   VENV=.venv              virtualenv location (relative to the repo root)
#   HEXDOOR_EXTRAS=dev,learn,train,ray  extras for the editable install (learn: minari, h5py, jax and
#                           sb3-contrib for datasets, BC and RecurrentPPO; ray: Ray and Optuna for
#                           `--backend ray`, sweeps and tuning; tensorboard: TensorBoard logs);
#                           `train` (torch, Stable-Baselines3) is added when missing: this set-up
#                           always installs them
#   HEXDOOR_SKIP_APT=1      do not touch Debian packages
set -euo pipefail
SECONDS=0

cd "$(dirname "${BASH_SOURCE[0]}")/.."
REPO_ROOT="$(pwd)"

PYTHON="${PYTHON:-python3}"
VENV="${VENV:-.venv}"
EXTRAS="${HEXDOOR_EXTRAS:-dev,learn,train,ray}"
# torch and Stable-Baselines3 are the `train` extra's (the library itself does not need them); the
# project's own environment always has them.
[[ ",$EXTRAS," == *",train,"* ]] || EXTRAS="${EXTRAS:+$EXTRAS,}train"
TORCH_SPEC="torch==2.13.0"
# gcc and libc6-dev build the optional C kernels of the control layer (hexdoor_env/_fastpath.c).
# chromium (headless) runs the browser test of the HTML report results.html
# (tests/test_html_report.py: the page's script runs without errors, the table sorts, a screenshot).
APT_PACKAGES=(libosmesa6 libegl1 libgl1 libglx-mesa0 libegl-mesa0 libgl1-mesa-dri ffmpeg gcc libc6-dev chromium)

log() { printf '[setup_env +%ss] %s\n' "$SECONDS" "$*"; }
die() { printf '[setup_env] ERROR: %s\n' "$*" >&2; exit 1; }

# ------------------------------------------------------------------ root / sudo
SUDO=()
if [ "$(id -u)" -ne 0 ]; then
    if command -v sudo >/dev/null 2>&1; then
        SUDO=(sudo)
    fi
fi

# ------------------------------------------------------------------ 1. Debian packages
pkg_installed() {
    # `dpkg -s` alone also succeeds for removed-but-not-purged packages; check the status field.
    [ "$(dpkg-query -W -f='${db:Status-Status}' "$1" 2>/dev/null || true)" = "installed" ]
}

if [ "${HEXDOOR_SKIP_APT:-0}" = "1" ]; then
    log "HEXDOOR_SKIP_APT=1: skipping Debian packages"
elif ! command -v dpkg-query >/dev/null 2>&1; then
    log "dpkg not found (not a Debian system?): skipping Debian packages"
else
    missing=()
    for p in "${APT_PACKAGES[@]}"; do
        pkg_installed "$p" || missing+=("$p")
    done
    if [ "${#missing[@]}" -eq 0 ]; then
        log "Debian packages already installed: ${APT_PACKAGES[*]}"
    else
        if [ "$(id -u)" -ne 0 ] && [ "${#SUDO[@]}" -eq 0 ]; then
            die "missing Debian packages (${missing[*]}) and not root, no sudo: install them by hand"
        fi
        log "installing Debian packages: ${missing[*]}"
        log "+ apt-get update"
        "${SUDO[@]}" env DEBIAN_FRONTEND=noninteractive apt-get update -q
        log "+ apt-get install -y --no-install-recommends ${missing[*]}"
        "${SUDO[@]}" env DEBIAN_FRONTEND=noninteractive \
            apt-get install -y -q --no-install-recommends "${missing[@]}"
    fi
fi

# ------------------------------------------------------------------ 2. virtualenv
VPY="$VENV/bin/python"
if [ -x "$VPY" ] && "$VPY" -c 'import sys' >/dev/null 2>&1; then
    log "virtualenv $VENV exists ($("$VPY" --version 2>&1))"
else
    command -v "$PYTHON" >/dev/null 2>&1 || die "$PYTHON not found"
    "$PYTHON" -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else 1)' \
        || die "$PYTHON is $("$PYTHON" --version 2>&1); Python >= 3.11 is required"
    [ -e "$VENV" ] && { log "removing broken $VENV"; rm -rf "$VENV"; }
    log "+ $PYTHON -m venv $VENV   ($("$PYTHON" --version 2>&1))"
    if ! "$PYTHON" -m venv "$VENV"; then
        # Debian's own python3 needs python3-venv for ensurepip.
        rm -rf "$VENV"
        if [ "$(command -v "$PYTHON")" = "/usr/bin/python3" ] && command -v apt-get >/dev/null 2>&1; then
            log "venv failed; installing python3-venv"
            "${SUDO[@]}" env DEBIAN_FRONTEND=noninteractive apt-get update -q
            "${SUDO[@]}" env DEBIAN_FRONTEND=noninteractive \
                apt-get install -y -q --no-install-recommends python3-venv
            "$PYTHON" -m venv "$VENV"
        else
            die "'$PYTHON -m venv $VENV' failed"
        fi
    fi
fi

# ------------------------------------------------------------------ 3. Python packages
hash_input="$(cat pyproject.toml setup.py hexdoor_env/_fastpath.c hexdoor_env/_fastpath_layouts.h constraints.txt scripts/setup_env.sh; echo "extras=$EXTRAS")"
HASH="$(printf '%s' "$hash_input" | sha256sum | cut -c1-16)"
STAMP="$VENV/.installed-$HASH"

if [ -f "$STAMP" ]; then
    log "Python packages up to date (stamp $STAMP)"
else
    PIP=("$VPY" -m pip)
    log "+ pip install --upgrade pip"
    "${PIP[@]}" install -q --upgrade pip
    log "+ pip install $TORCH_SPEC   (CPU build, before anything else can pull a CUDA one)"
    "${PIP[@]}" install "$TORCH_SPEC"
    log "+ pip install -c constraints.txt -e '.[$EXTRAS]'"
    "${PIP[@]}" install -c constraints.txt -e ".[$EXTRAS]"
    log "checking imports"
    "$VPY" - <<'PY'
import gymnasium, mujoco, numpy, stable_baselines3, torch
print(f"[setup_env]   torch {torch.__version__}, mujoco {mujoco.__version__}, "
      f"gymnasium {gymnasium.__version__}, sb3 {stable_baselines3.__version__}, numpy {numpy.__version__}")
if not torch.__version__.startswith("2.13.0"):
    raise SystemExit(f"unexpected torch {torch.__version__}")
PY
    if [[ ",$EXTRAS," == *",learn,"* ]]; then
        "$VPY" -c 'import h5py, jax, minari, sb3_contrib; print(f"[setup_env]   minari {minari.__version__}, h5py {h5py.__version__}, jax {jax.__version__}, sb3-contrib {sb3_contrib.__version__}")'
    fi
    if [[ ",$EXTRAS," == *",ray,"* ]]; then
        "$VPY" -c 'import optuna, ray; print(f"[setup_env]   ray {ray.__version__}, optuna {optuna.__version__}")'
    fi
    rm -f "$VENV"/.installed-*
    : > "$STAMP"
    log "wrote stamp $STAMP"
fi

# ------------------------------------------------------------------ 4. the C kernels
# pip builds them with the editable install (setup.py); a checkout whose built module went
# missing gets it back here.  Without them the env runs its numpy reference: same results, slower.
if ! "$VPY" -c 'import hexdoor_env._fastpath' >/dev/null 2>&1; then
    log "+ pip install --no-deps -e .   (building the C kernels)"
    "$VPY" -m pip install -q --no-deps -e . || true
fi
if "$VPY" -c 'import hexdoor_env._fastpath' >/dev/null 2>&1; then
    log "C kernels of the control layer: built (hexdoor_env/_fastpath.c)"
else
    log "WARNING: the C kernels did not build (no C compiler or Python headers?); the env runs its numpy reference"
fi

log "done in ${SECONDS}s ($REPO_ROOT/$VENV)"
