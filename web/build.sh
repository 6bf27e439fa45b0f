#!/usr/bin/env bash
# Builds the web studio: the studio app compiled to wasm32 (eframe on WebGL2 through wgpu),
# run through wasm-bindgen, into web/dist/ (index.html, meshmimic.js, meshmimic_bg.wasm).
# `meshmimic serve` serves that folder. Needs the wasm32-unknown-unknown target and
# wasm-bindgen-cli at Cargo.lock's wasm-bindgen version (.ci/run installs both).
set -euo pipefail
cd "$(dirname "$0")/.."

lock_version=$(awk '/^name = "wasm-bindgen"$/ { getline; gsub(/version = |"/, ""); print; exit }' Cargo.lock)
if ! command -v wasm-bindgen >/dev/null; then
  echo "web/build.sh: wasm-bindgen is not installed: cargo install wasm-bindgen-cli --version =$lock_version" >&2
  exit 1
fi
have=$(wasm-bindgen --version | awk '{ print $2 }')
if [ "$have" != "$lock_version" ]; then
  echo "web/build.sh: wasm-bindgen is $have, Cargo.lock has $lock_version: cargo install wasm-bindgen-cli --version =$lock_version" >&2
  exit 1
fi

cargo build --profile web --target wasm32-unknown-unknown -p meshmimic --bin meshmimic
rm -rf web/dist
mkdir -p web/dist
wasm-bindgen --target web --no-typescript --out-dir web/dist \
  target/wasm32-unknown-unknown/web/meshmimic.wasm
cp web/index.html web/dist/index.html
ls -l web/dist
