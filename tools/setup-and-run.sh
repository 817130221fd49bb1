#!/usr/bin/env bash
# The first of README's two commands: on a fresh Debian machine install what is
# missing (the Vulkan software driver included), build uvo, run the main job.
set -euo pipefail
cd "$(dirname "$0")/.."

SUDO=""
if [ "$(id -u)" != 0 ] && command -v sudo >/dev/null 2>&1; then SUDO=sudo; fi

need=()
ls /usr/share/vulkan/icd.d/*.json >/dev/null 2>&1 || need+=(mesa-vulkan-drivers)
ldconfig -p | grep libvulkan.so.1 >/dev/null || need+=(libvulkan1)
command -v cc >/dev/null 2>&1 || need+=(build-essential)
command -v pkg-config >/dev/null 2>&1 || need+=(pkg-config)
# A font for the text of `uvo eval --plots` figures (without one they carry no text).
[ -f /usr/share/fonts/truetype/dejavu/DejaVuSans.ttf ] || need+=(fonts-dejavu-core)
if [ ${#need[@]} -gt 0 ]; then
  echo "setup: installing ${need[*]}"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need[@]}"
fi
if ! command -v cargo >/dev/null 2>&1; then
  echo "setup: cargo not found; install Rust (rustup) first" >&2
  exit 1
fi

# The robotics tools tests/applications/robot.rs reads `uvo odometry`'s files with (PyPI);
# without them that test fails, naming the package.
if command -v python3 >/dev/null 2>&1; then
  python3 -m pip install -q evo mcap mcap-ros2-support rosbags \
    || echo "setup: pip could not install evo mcap mcap-ros2-support rosbags (tests/applications/robot.rs needs them)"
else
  echo "setup: no python3; tests/applications/robot.rs needs it with evo mcap mcap-ros2-support rosbags"
fi

cargo build --release
./target/release/uvo info
# The main job: fresh synthetic world, bundled model (or, while it is missing, a
# briefly trained one: it says so) against the mean-motion baseline, report.
./target/release/uvo demo --out runs/demo
