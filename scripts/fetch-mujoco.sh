#!/usr/bin/env bash
# MuJoCo 3.17.0's shared library for the `mujoco` feature, taken from the `mujoco==3.17.0`
# wheel on PyPI (26 MB; the crate's own auto-download needs GitHub, which is not always
# reachable). Usage:
#
#   eval "$(scripts/fetch-mujoco.sh)"          # into ~/.cache/aicgait/mujoco-3.17.0/lib
#   eval "$(scripts/fetch-mujoco.sh DIR)"      # into DIR/lib
#   cargo build --release -p tools --features mujoco
#
# It prints the two variables a build and its tests need: MUJOCO_DYNAMIC_LINK_DIR (where
# mujoco-rs links libmujoco.so) and LD_LIBRARY_PATH (where the loader finds it at run time;
# gaitctl itself also carries it as its rpath). Everything else goes to stderr.
set -euo pipefail

root="${1:-${XDG_CACHE_HOME:-$HOME/.cache}/aicgait/mujoco-3.17.0}"
lib="$root/lib"
so="libmujoco.so.3.17.0"
# The library inside the manylinux_2_28 x86_64 wheel below (checked after extraction).
so_sha256="23496b023ee80fb61ab71167e94bc649f9941710fde96b18bb8204fb332523ad"

if [[ "$(uname -s)-$(uname -m)" != "Linux-x86_64" ]]; then
    echo "fetch-mujoco.sh knows the Linux x86_64 wheel only; elsewhere set MUJOCO_DYNAMIC_LINK_DIR to a MuJoCo 3.17.0 lib/ directory yourself" >&2
    exit 1
fi

if ! echo "$so_sha256  $lib/$so" | sha256sum --check --status 2>/dev/null; then
    mkdir -p "$lib"
    tmp="$(mktemp -d)"
    trap 'rm -rf "$tmp"' EXIT
    # One fixed wheel whatever the local Python: the library is the same in each.
    python3 -m pip download --quiet --disable-pip-version-check --no-deps \
        --only-binary=:all: --platform manylinux_2_28_x86_64 --python-version 3.11 \
        --dest "$tmp" mujoco==3.17.0 >&2
    python3 - "$tmp" "$lib" "$so" <<'PY'
import glob, sys, zipfile
tmp, lib, so = sys.argv[1:]
(wheel,) = glob.glob(f"{tmp}/mujoco-3.17.0-*.whl")
with zipfile.ZipFile(wheel) as z, open(f"{lib}/{so}", "wb") as out:
    out.write(z.read(f"mujoco/{so}"))
PY
    if ! echo "$so_sha256  $lib/$so" | sha256sum --check --status; then
        echo "$lib/$so: not the library this script knows (sha256 differs); removed" >&2
        rm -f "$lib/$so"
        exit 1
    fi
    echo "fetched $so into $lib" >&2
fi
ln -sf "$so" "$lib/libmujoco.so"
echo "export MUJOCO_DYNAMIC_LINK_DIR=\"$lib\""
echo "export LD_LIBRARY_PATH=\"$lib\${LD_LIBRARY_PATH:+:\$LD_LIBRARY_PATH}\""
