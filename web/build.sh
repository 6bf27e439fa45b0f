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
# Where cargo put it: CARGO_TARGET_DIR or build.target-dir, not always ./target.
target_dir=$(cargo metadata --format-version 1 --no-deps \
  | python3 -c 'import json, sys; print(json.load(sys.stdin)["target_directory"])')
wasm="$target_dir/wasm32-unknown-unknown/web/meshmimic.wasm"
if [ ! -f "$wasm" ]; then
  echo "web/build.sh: the build left no $wasm" >&2
  exit 1
fi
# Into a fresh folder first: a failing wasm-bindgen leaves the previous web/dist as it was.
rm -rf web/dist.new
mkdir -p web/dist.new
wasm-bindgen --target web --no-typescript --out-dir web/dist.new "$wasm"
cp web/index.html web/dist.new/index.html
rm -rf web/dist
mv web/dist.new web/dist
ls -l web/dist
