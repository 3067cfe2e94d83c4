#!/usr/bin/env bash
# rcnav set-up and entry points. Usage:
#   ./run.sh main          install, then run the main job (the default experiment) into runs/main/
#   ./run.sh test [ARGS]   install, then run the whole test suite (pytest ARGS, e.g. -m "not slow")
#   ./run.sh test-latest   the suite in .venv-latest against the newest versions pyproject.toml
#                          allows, not the lock (to try a refresh; not what CI runs)
#   ./run.sh lock          refresh requirements/lock-py3XX.txt (tools/lock.sh), then run ./run.sh test
# Installs into ./.venv (Python >= 3.11) with the exact versions of requirements/lock-py3XX.txt
# (the lock of the running Python) and, when missing, Debian's libosmesa6 for off-screen
# rendering (through apt-get as root, or sudo).
set -euo pipefail
cd "$(dirname "$0")"
PY=${PYTHON:-python3}
PIP=(-m pip install -q --disable-pip-version-check)

osmesa() {
  if ! ldconfig -p 2>/dev/null | grep -q libOSMesa; then
    if [ "$(id -u)" = 0 ]; then APT="apt-get"; elif command -v sudo >/dev/null; then APT="sudo apt-get"; else APT=""; fi
    if [ -n "$APT" ]; then
      echo "installing libosmesa6 (off-screen rendering)"
      DEBIAN_FRONTEND=noninteractive $APT update -qq >/dev/null
      DEBIAN_FRONTEND=noninteractive $APT install -y -qq libosmesa6 >/dev/null
    else
      echo "warning: libosmesa6 is missing and apt-get is not available; rendering will use EGL" >&2
    fi
  fi
}

install() {          # the locked environment in .venv
  osmesa
  local lock stamp constraint=()
  lock=$("$PY" -c 'import sys; print("requirements/lock-py%d%d.txt" % sys.version_info[:2])')
  if [ -f "$lock" ]; then
    constraint=(-c "$lock")
    stamp=$(sha256sum "$lock" | cut -c1-16)
  else
    echo "warning: no $lock for $("$PY" -V 2>&1); resolving pyproject.toml's ranges instead" >&2
    stamp=unlocked
  fi
  # a venv installed from another lock is made anew: upgrading mujoco in place can break it
  if [ -x .venv/bin/python ] && [ "$(cat .venv/rcnav-lock 2>/dev/null)" != "$stamp" ]; then
    echo "the lock changed: making .venv anew"
    rm -rf .venv
  fi
  if [ ! -x .venv/bin/python ]; then "$PY" -m venv .venv; fi
  .venv/bin/python "${PIP[@]}" "${constraint[@]}" -e ".[test]"
  echo "$stamp" > .venv/rcnav-lock
}

install_latest() {   # the newest allowed versions in .venv-latest
  osmesa
  if [ ! -x .venv-latest/bin/python ]; then "$PY" -m venv .venv-latest; fi
  .venv-latest/bin/python "${PIP[@]}" --upgrade --upgrade-strategy eager -e ".[test]"
  .venv-latest/bin/python -m pip freeze --exclude-editable | grep -iE '^(mujoco|jax|numpy|zarr)'
}

main_job() {
  mkdir -p runs/main
  .venv/bin/rcnav show-world maze64 --out runs/main/maze64.png --overwrite
  .venv/bin/rcnav reproduce --quick --videos --out runs/main/reproduce
  echo "main job done: runs/main/ (report: runs/main/reproduce/report.md)"
}

case "${1:-}" in
  main) install; main_job ;;
  test) install; shift; exec .venv/bin/python -m pytest "$@" ;;
  test-latest) install_latest; shift; exec .venv-latest/bin/python -m pytest "$@" ;;
  lock) tools/lock.sh; install; exec .venv/bin/python -m pytest ;;
  *) echo "usage: $0 {main|test|test-latest|lock} [pytest args]" >&2; exit 2 ;;
esac
