#!/usr/bin/env bash
# Installs the Debian 12 packages fvl needs. Idempotent: quiet and quick when all are present.
set -euo pipefail
packages=(
  build-essential cmake ninja-build pkg-config
  libtorch-dev libgloo-dev libopenblas0-pthread
  libopencv-dev libopencv-contrib-dev
  libeigen3-dev libcli11-dev nlohmann-json3-dev libfmt-dev libzip-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  python3-numpy
  # PyTorch in Python: a test opens fvl's checkpoints with torch.jit.load; the benchmarks' Python
  # peer (bench/reference_rnn_ed.py) and python/fvl_torch.py run on it; its torchrun launches
  # data-parallel fvl train (a test).
  python3-torch
  # Open MPI's mpirun: a launcher of data-parallel fvl train, which a test starts 2 ranks with.
  openmpi-bin
  fonts-dejavu-core
  # /etc/services and /etc/protocols for the launchers' and Gloo's sockets (a Recommends, which
  # are not installed).
  netbase
)
# More for one target (make fuzz: clang and libFuzzer), as arguments.
packages+=("$@")

missing=()
for p in "${packages[@]}"; do
  status=$(dpkg-query -W -f='${Status}' "$p" 2>/dev/null || true)
  [[ "$status" == "install ok installed" ]] || missing+=("$p")
done
[[ ${#missing[@]} -eq 0 ]] && exit 0

echo "install-deps: installing ${missing[*]}" >&2
sudo=""
[[ $(id -u) -eq 0 ]] || sudo="sudo"
export DEBIAN_FRONTEND=noninteractive
$sudo apt-get update -qq
# Without Recommends a fresh Debian 12 (debootstrap minbase) gets 595 packages in 411 s, against
# 731 in 501 s with them (one after the other, same mirror): the extra ones
# are a GUI stack, VA drivers, Qt and systemd, nothing fvl uses.
$sudo apt-get install -y -qq --no-install-recommends "${missing[@]}" >/tmp/fvl-apt.log 2>&1 || {
  echo "install-deps: apt-get failed; see /tmp/fvl-apt.log" >&2; tail -20 /tmp/fvl-apt.log >&2; exit 1; }
echo "install-deps: done" >&2
