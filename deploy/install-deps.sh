#!/usr/bin/env bash
# Installs the Debian 12 packages that building and testing handclasp needs.
# Idempotent: installs only what is missing, and runs apt-get update only then.
set -euo pipefail

packages=(
  build-essential cmake ccache pkg-config
  libeigen3-dev libceres-dev
  libgrpc++-dev protobuf-compiler-grpc libprotobuf-dev protobuf-compiler
  libsqlite3-dev sqlite3 libspdlog-dev
  libpqxx-dev libpq-dev postgresql postgresql-contrib
  libgtest-dev libgmock-dev
  libcli11-dev nlohmann-json3-dev libbenchmark-dev
  prometheus-cpp-dev
  openssl libssl-dev
  clang-14 libclang-rt-14-dev
  clang-format-14 clang-tidy-14
  libsystemd-dev systemd
  dpkg-dev file adduser
)

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#packages[@]} packages present"
  exit 0
fi

echo "install-deps: installing ${missing[*]}"
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
$SUDO apt-get update -qq
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
