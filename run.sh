#!/usr/bin/env bash
# rcnav set-up and entry points. Usage:
#   ./run.sh main   install, then run the main job (the default experiment) into runs/main/
#   ./run.sh test   install, then run the whole test suite
# Installs into ./.venv (Python >= 3.11) and, when missing, Debian's libosmesa6 for
# off-screen rendering (through apt-get as root, or sudo).
set -euo pipefail
cd "$(dirname "$0")"
PY=${PYTHON:-python3}

install() {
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
  if [ ! -x .venv/bin/python ]; then "$PY" -m venv .venv; fi
  .venv/bin/python -m pip install -q --disable-pip-version-check -e ".[test]"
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
  *) echo "usage: $0 {main|test} [pytest args]" >&2; exit 2 ;;
esac
