#!/usr/bin/env bash
# Installs this build into a scratch prefix, moves it (the package must be relocatable), then
# builds and runs a separate project against it with find_package(osmi), as a robot's own build
# would. Usage: install_consumer_test.sh BUILD_DIR WORK_DIR SOURCE_DIR [cmake args for the consumer]
# OSMI_EMU: the cross build's emulator (qemu-aarch64 ...) for the installed binaries.
set -euo pipefail
build=$1 work=$2 src=$3
shift 3
emu=${OSMI_EMU:-}
fail() { echo "install test: $*" >&2; exit 1; }

rm -rf "$work"
mkdir -p "$work"
cmake --install "$build" --prefix "$work/staged" >"$work/install.log" || fail "cmake --install failed (see $work/install.log)"
mv "$work/staged" "$work/prefix"
prefix=$work/prefix

config=$(find "$prefix" -name osmiConfig.cmake -print -quit)
[ -n "$config" ] || fail "no osmiConfig.cmake under $prefix"
for f in bin/osmi-convert include/osmi/pipeline.h include/osmi/session.h include/osmi/kernels/sinkhorn.h \
         share/osmi/osmi_model.fbs; do
  [ -e "$prefix/$f" ] || fail "missing $f"
done
for lib in osmi_runtime osmi_kernels; do
  [ -n "$(find "$prefix" -name "lib$lib.a" -print -quit)" ] || fail "missing lib$lib.a"
done
# Relocatable: nothing in the package may name the source tree, the build tree or the staging path.
if grep -rlF -e "$src" -e "$build" -e "$work/staged" "$(dirname "$config")" "$(find "$prefix" -name osmi.pc)"; then
  fail "the installed CMake package names a build-time path (files above)"
fi
# Build-only headers stay out of the install.
[ ! -e "$prefix/include/osmi/osmi_model_generated.h" ] || fail "generated schema header installed"

# The consumer: the library example and every installed header, built against the moved prefix.
# Natively the package is found through CMAKE_PREFIX_PATH alone; a cross toolchain confines
# package searches to its sysroot (CMAKE_FIND_ROOT_PATH_MODE_PACKAGE ONLY), so there osmi_DIR
# names the config directory, as a robot's cross build would.
where=(-DCMAKE_PREFIX_PATH="$prefix")
[ -z "$emu" ] || where+=(-Dosmi_DIR="$(dirname "$config")")
cmake -S "$src/tests/install/consumer" -B "$work/consumer" "${where[@]}" -DOSMI_EXAMPLE_SOURCE="$src/runtime/examples/robot_loop.cpp" "$@" \
  >"$work/consumer.log" 2>&1 || { cat "$work/consumer.log" >&2; fail "find_package(osmi) consumer did not configure"; }
cmake --build "$work/consumer" >>"$work/consumer.log" 2>&1 || { tail -40 "$work/consumer.log" >&2; fail "consumer did not build"; }

# A version the package does not satisfy must be refused at configure time (0.x: same minor only).
if cmake -S "$src/tests/install/consumer" -B "$work/consumer_v" "${where[@]}" \
     -DOSMI_REQUEST_VERSION=0.2 -DOSMI_EXAMPLE_SOURCE="$src/runtime/examples/robot_loop.cpp" "$@" \
     >"$work/consumer_v.log" 2>&1; then
  fail "find_package(osmi 0.2) accepted this package"
fi
grep -q 'requested version "0.2"' "$work/consumer_v.log" || fail "version refusal without the version reason"

# pkg-config (no CMake): the example built from the moved prefix's osmi.pc alone, with the
# consumer's compiler and flags (natively only: a cross pkg-config setup is the user's sysroot's).
pcfile=$(find "$prefix" -name osmi.pc -print -quit)
[ -n "$pcfile" ] || fail "no osmi.pc under $prefix"
if [ -z "$emu" ]; then
  pc_flags=$(PKG_CONFIG_PATH=$(dirname "$pcfile") pkg-config --cflags --libs osmi) || fail "pkg-config cannot read osmi.pc"
  case "$pc_flags" in *"$prefix"*) ;; *) fail "osmi.pc does not resolve to the moved prefix: $pc_flags" ;; esac
  # shellcheck disable=SC2086  # word splitting of the flag lists is intended
  ${OSMI_CXX:-c++} ${OSMI_CXXFLAGS:-} "$src/runtime/examples/robot_loop.cpp" -o "$work/robot_loop_pc" $pc_flags \
    ${OSMI_LDFLAGS:-} >"$work/pkgconfig.log" 2>&1 || { cat "$work/pkgconfig.log" >&2; fail "pkg-config build failed"; }
fi

# Run: the installed converter, the installed CLI (when built) and the consumer's executable.
$emu "$prefix/bin/osmi-convert" --weights "$src/tests/data/e2e_tiny/checkpoint.safetensors" -o "$work/tiny.osmi" >/dev/null
if [ -e "$prefix/bin/osmi" ]; then
  $emu "$prefix/bin/osmi" info --model "$work/tiny.osmi" >"$work/info.txt" || fail "installed osmi info failed"
fi
$emu "$work/consumer/robot_loop" "$work/tiny.osmi"
if [ -z "$emu" ]; then
  "$work/robot_loop_pc" "$work/tiny.osmi" | grep -q '^frame 2: ' || fail "the pkg-config build does not run"
fi
echo "install test: package at $prefix passed"
