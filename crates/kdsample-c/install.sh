#!/usr/bin/env bash
# Installs the C API under PREFIX: lib/libkdsample.{so,a}, include/kdsample.{h,hpp} and
# lib/pkgconfig/kdsample.pc, from a build directory (default: the workspace's target/release, as
# `cargo build --release -p kdsample-c` leaves it). Then:
#   PKG_CONFIG_PATH=PREFIX/lib/pkgconfig cc app.c $(pkg-config --cflags --libs kdsample)
set -euo pipefail
prefix=${1:?usage: install.sh PREFIX [BUILD_DIR]}
here=$(cd "$(dirname "$0")" && pwd)
build=${2:-$here/../../target/release}
for f in libkdsample.so libkdsample.a; do
  [[ -f $build/$f ]] || { echo "install.sh: $build/$f not found: run \`cargo build --release -p kdsample-c\` first" >&2; exit 1; }
done
version=$(sed -n 's/^version = "\(.*\)"/\1/p' "$here/../../Cargo.toml" | head -n 1)
# What a C program linking the static library also needs (rustc's list for this target).
probe=$(mktemp -d)
native=$( (rustc --print native-static-libs --crate-type staticlib --crate-name probe - -o "$probe/libprobe.a" </dev/null 2>&1 || true) \
  | sed -n 's/.*native-static-libs: //p' | head -n 1)
rm -rf "$probe"
native=${native:--lgcc_s -lutil -lrt -lpthread -lm -ldl -lc}
mkdir -p "$prefix/lib/pkgconfig" "$prefix/include"
cp "$build/libkdsample.so" "$build/libkdsample.a" "$prefix/lib/"
cp "$here/include/kdsample.h" "$here/include/kdsample.hpp" "$prefix/include/"
tmp=$(mktemp "$prefix/lib/pkgconfig/.kdsample.pc.XXXXXX")
sed -e "s|@PREFIX@|$prefix|" -e "s|@VERSION@|$version|" -e "s|@NATIVE_STATIC_LIBS@|$native|" "$here/kdsample.pc.in" >"$tmp"
mv "$tmp" "$prefix/lib/pkgconfig/kdsample.pc"
echo "installed kdsample $version under $prefix"
