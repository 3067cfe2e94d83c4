#!/usr/bin/env bash
# Gathers the CPython 3.12 wheels that a GPU machine without a package index needs to run
# rcnav's MJX backend and benchmarks (it has numpy, scipy and jax with CUDA already).
# Usage (from the repository root): bench/gather_wheels.sh [DIR=.whl] [--rcnav]; then on the machine:
#   python3 -m pip install -q --no-index --no-deps --target /tmp/site DIR/*.whl && export PYTHONPATH=/tmp/site
# rcnav itself goes as a wheel of the working tree (its import name maps the repository's
# folders, so the tree alone is not importable): --rcnav rebuilds only that wheel, after a change.
set -euo pipefail
dir=${1:-.whl}
mkdir -p "$dir"
rm -f "$dir"/rcnav-*.whl
python3 -m pip wheel -q --no-deps -w "$dir" .          # setuptools from the index, as pyproject asks
rm -rf build rcnav.egg-info/SOURCES.txt.bak
[ "${2:-}" = "--rcnav" ] && { ls "$dir"/rcnav-*.whl; exit 0; }
# the versions are requirements/lock-py312.txt's: the lock of the same pyproject ranges as CI's
# (lock-py311.txt) resolved for CPython 3.12, so the GPU machine runs the tested mujoco pair
lock=requirements/lock-py312.txt
names=(
  mujoco mujoco-core mujoco-mjx glfw pyopengl absl-py etils trimesh fsspec zipp
  zarr numcodecs donfig msgspec pyyaml google-crc32c crc32c typing-extensions packaging
  dm-control dm-env dm-tree attrs wrapt labmaze lxml protobuf pyparsing tqdm
  requests urllib3 idna charset-normalizer certifi optax
)
pkgs=()
for name in "${names[@]}"; do
  # pip freeze spells names as the packages do (dm_control, PyYAML): compare normalised
  pin=$(python3 - "$lock" "$name" <<'PY'
import re, sys
norm = lambda n: re.sub(r"[-_.]+", "-", n).lower()
for line in open(sys.argv[1]):
    if "==" in line and norm(line.split("==")[0]) == norm(sys.argv[2]):
        print(line.strip()); break
PY
)
  [ -n "$pin" ] || { echo "gather_wheels: $name is not in $lock" >&2; exit 1; }
  pkgs+=("$pin")
done
plat=()
for n in 17 24 27 28 31 34 35; do plat+=(--platform "manylinux_2_${n}_x86_64"); done
python3 -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 --implementation cp \
  "${plat[@]}" --platform manylinux2014_x86_64 --platform manylinux1_x86_64 --platform any \
  -d "$dir" "${pkgs[@]}"
ls -la "$dir" | awk '{s+=$5} END {print "total bytes:", s}'
# dm_control's wheel (56 MB) is mostly assets of its own tasks (soccer, walkers, dog);
# rcnav uses only dm_control.mjcf and the maze covering. Drop the assets so the wheels
# fit the 64 MiB that travels to the GPU machine.
python3 - "$dir" <<'PY'
import glob, os, sys, zipfile
drop = ("dm_control/locomotion/soccer", "dm_control/locomotion/walkers", "dm_control/suite/dog_assets",
        "dm_control/mujoco/testing", "dm_control/blender", "dm_control/mjcf/test_assets",
        "dm_control/third_party", "dm_control/locomotion/mocap")
for path in glob.glob(os.path.join(sys.argv[1], "dm_control-*.whl")):
    src = zipfile.ZipFile(path)
    tmp = path + ".slim"
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as out:
        for item in src.infolist():
            if not item.filename.startswith(drop) and not item.filename.endswith(".png"):
                out.writestr(item, src.read(item.filename))
    os.replace(tmp, path)
PY
du -sh "$dir"
