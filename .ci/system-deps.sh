#!/usr/bin/env bash
# System packages the tests need beyond Python: Debian's chromium, for the browser test
# (tests/test_browser.py renders the exported meshcat animation in headless Chromium), and
# g++ / gcc for the compiled path (sim.compiled: the CasADi term generator is built once
# per machine, the closed-loop period is compiled to C).
set -euo pipefail
pkgs=()
command -v chromium >/dev/null 2>&1 || pkgs+=(chromium fonts-dejavu-core)
command -v g++ >/dev/null 2>&1 || pkgs+=(g++)
command -v gcc >/dev/null 2>&1 || pkgs+=(gcc)
if [ "${#pkgs[@]}" -eq 0 ]; then
  exit 0
fi
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq "${pkgs[@]}"
