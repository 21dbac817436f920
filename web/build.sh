#!/usr/bin/env bash
# Builds the web viewer (crates/gigavox-web) into a static folder: index.html, gigavox_web_bg.wasm and its
# JS glue gigavox_web.js. `gigavox serve` serves that folder at / (see README: "The viewer in a browser").
#
#   web/build.sh [OUT_DIR]      default OUT_DIR: ${CARGO_TARGET_DIR:-target}/web
#
# Needs the wasm32 target and wasm-bindgen-cli at the version of the wasm-bindgen crate in Cargo.lock:
#   rustup target add wasm32-unknown-unknown
#   cargo install wasm-bindgen-cli --version 0.2.130
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
target_dir="${CARGO_TARGET_DIR:-$root/target}"
out="${1:-$target_dir/web}"

want="$(awk '/^name = "wasm-bindgen"$/ { getline; gsub(/version = |"/, ""); print; exit }' "$root/Cargo.lock")"
have="$(wasm-bindgen --version 2>/dev/null | awk '{ print $2 }' || true)"
if [ "$have" != "$want" ]; then
    echo "web/build.sh: needs wasm-bindgen-cli $want (found: ${have:-none}); install it with" >&2
    echo "    cargo install wasm-bindgen-cli --version $want" >&2
    exit 2
fi

cd "$root"
cargo build --release --locked --target wasm32-unknown-unknown -p gigavox-web
mkdir -p "$out"
wasm-bindgen --target web --no-typescript --out-dir "$out" \
    "$target_dir/wasm32-unknown-unknown/release/gigavox_web.wasm"
cp web/index.html "$out/index.html"
echo "web/build.sh: wrote $out (serve it with: gigavox serve [STORE...] --web $out)"
