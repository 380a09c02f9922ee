#!/usr/bin/env bash
# Installs the Debian packages the tests need beyond the Python and Rust toolchains, only those
# that are missing: headless Chromium and its WebDriver (tests/python/test_viewer.py opens the
# episode viewer's page in a real browser). Idempotent: a second run installs nothing and does not
# touch the package lists. Needs root (or sudo) when something is missing.
set -euo pipefail

packages=(chromium chromium-driver)
missing=()
for p in "${packages[@]}"; do
    if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
        missing+=("$p")
    fi
done
if [ ${#missing[@]} -eq 0 ]; then
    echo "install-system-deps: ${packages[*]} already installed"
    exit 0
fi
sudo=""
if [ "$(id -u)" -ne 0 ]; then
    sudo="sudo"
fi
echo "install-system-deps: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
$sudo apt-get update -q
$sudo apt-get install -y -q --no-install-recommends "${missing[@]}"
