#!/usr/bin/env bash
# Installs every build, test and benchmark dependency of jwm from Debian's packages.
# Idempotent: re-running it on a machine that has everything does nothing but check.
set -euo pipefail

PKGS=(
  build-essential cmake ninja-build pkg-config git
  clang libclang-rt-dev
  openmpi-bin libopenmpi-dev
  libdnnl-dev libeigen3-dev
  ocl-icd-opencl-dev opencl-c-headers
  libhdf5-dev hdf5-tools
  libopencv-dev
  libfmt-dev libgtest-dev libgmock-dev
  libyaml-cpp-dev nlohmann-json3-dev libcli11-dev
  libmujoco-dev libchipmunk-dev libosmesa6-dev
  libqhull-dev
  python3 python3-numpy python3-torch python3-h5py python3-yaml python3-matplotlib
  slurm-wlm munge
  libopenblas0-pthread
  ffmpeg
)

missing=()
for p in "${PKGS[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#PKGS[@]} packages present"
  exit 0
fi

echo "install-deps: installing ${#missing[@]} packages: ${missing[*]}"
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -q
$SUDO apt-get install -y -q --no-install-recommends "${missing[@]}"
