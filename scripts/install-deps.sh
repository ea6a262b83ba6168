#!/usr/bin/env bash
# Installs every build and run-time dependency of facecast from Debian 12 packages.
# Idempotent: when everything is already present it only runs dpkg-query and exits.
set -euo pipefail

PACKAGES=(
  build-essential cmake ninja-build pkg-config git ccache clang-format
  # video coding and containers (libavcodec/libavformat/libswscale) and ffprobe
  libavcodec-dev libavformat-dev libavutil-dev libswscale-dev libswresample-dev ffmpeg
  # audio: Opus for the live audio track, PocketSphinx (en-us model) for phoneme alignment,
  # espeak-ng for synthetic speech with ground-truth phoneme timings (thesis ch. 6)
  libopus-dev libpocketsphinx-dev libsphinxbase-dev pocketsphinx-en-us
  libespeak-ng-dev espeak-ng-data
  # mesh compression: library and draco_encoder/draco_decoder tools
  libdraco-dev draco
  # networking (Asio, Beast are header-only in Boost 1.74), TLS/HMAC
  libboost-dev libboost-system-dev libssl-dev
  # messages
  libprotobuf-dev protobuf-compiler
  # images, calibration, optical flow
  libopencv-core-dev libopencv-imgproc-dev libopencv-imgcodecs-dev
  libopencv-calib3d-dev libopencv-video-dev libopencv-flann-dev
  # OpenCV's sample data: the Middlebury Aloe stereo pair with ground truth (aloeL.jpg,
  # aloeR.jpg, aloeGT.png), the real-photograph test of the stereo matcher
  opencv-doc
  # ray casting for the rig simulator
  libembree-dev
  # promtool, to check the server's metrics exposition in tests
  prometheus
  # geometry
  libeigen3-dev
  # tests, fuzzing (clang ships libFuzzer with libclang-rt)
  libgtest-dev libgmock-dev clang libclang-rt-14-dev
  libpng-dev zlib1g-dev
)

missing=()
for pkg in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$pkg")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  exit 0
fi

echo "install-deps: installing ${#missing[@]} package(s): ${missing[*]}" >&2
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
echo "install-deps: done" >&2
