#!/usr/bin/env bash
# Install the Debian packages of scripts/system-packages.txt that are missing.
# Usage: scripts/install-system-packages.sh [LIST]   (default: scripts/system-packages.txt)
# Needs root and apt-get; without them it says which packages are missing and exits 0, so the
# integration tests that need them skip with that reason instead of the whole suite failing.
set -euo pipefail
list=${1:-"$(dirname "$0")/system-packages.txt"}
mapfile -t wanted < <(sed -e 's/#.*//' -e 's/[[:space:]]//g' "$list" | grep -v '^$')
missing=()
for package in "${wanted[@]}"; do
  dpkg-query -W -f='${Status}' "$package" 2>/dev/null | grep -q "install ok installed" \
    || missing+=("$package")
done
[ ${#missing[@]} -eq 0 ] && exit 0
if [ "$(id -u)" -ne 0 ] || ! command -v apt-get >/dev/null; then
  echo "system packages missing (not root or no apt-get, not installing): ${missing[*]}" >&2
  exit 0
fi
echo "installing system packages: ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
if ! { apt-get update -qq && apt-get install -y -qq "${missing[@]}" >/dev/null; }; then
  echo "could not install: ${missing[*]} (the tests that need them skip, naming them)" >&2
fi
