#!/usr/bin/env bash
# Idempotent set-up for a fresh Debian/Ubuntu machine (safe to run again):
#   1. system libraries for PyQt5 (xcb platform), OpenCV and Xvfb, when root with apt-get;
#   2. a virtual environment in .venv (python3.11 preferred) with the pinned requirements;
#   3. the default assets in the per-user asset cache (objecttracker fetch-assets; the
#      cache is $OBJECTTRACKER_CACHE, else ~/.cache/objecttracker), the demo video taken
#      from Debian's opencv-doc package when the offline folder has none.
#
# Usage: bash scripts/setup.sh [--assets DIR]
#   --assets DIR  offline folder holding yolox_nano.onnx (and optionally PETS09-S2L1.avi or
#                 vtest.avi); the OBJECTTRACKER_ASSETS environment variable works too.
set -euo pipefail

cd "$(dirname "${BASH_SOURCE[0]}")/.."

ASSET_ARGS=()
while [ $# -gt 0 ]; do
    case "$1" in
        --assets) [ $# -ge 2 ] || { echo "setup.sh: --assets needs a folder" >&2; exit 2; }
                  ASSET_ARGS=(--from "$2"); shift 2 ;;
        --assets=*) ASSET_ARGS=(--from "${1#--assets=}"); shift ;;
        -h|--help) sed -n '2,11p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
        *) echo "setup.sh: unknown argument: $1 (usage: bash scripts/setup.sh [--assets DIR])" >&2; exit 2 ;;
    esac
done

# --- 1. system packages ------------------------------------------------------------------
# Runtime libraries of the PyQt5 wheel's xcb platform plugin (checked with ldd on
# libqxcb.so / libQt5XcbQpa.so), OpenGL/GLib for OpenCV and Qt, Xvfb (+ xauth for
# xvfb-run) to run the GUI headless, and GStreamer's RTSP server with its Python
# bindings and H.264 encoder for the tests' RTSP camera (tests/rtsp_server.py).
APT_PACKAGES=(
    libgl1 libglib2.0-0 libfontconfig1 libdbus-1-3 libx11-xcb1
    libxcb-icccm4 libxcb-image0 libxcb-keysyms1 libxcb-randr0 libxcb-render-util0
    libxcb-shape0 libxcb-xfixes0 libxcb-xinerama0 libxcb-xkb1 libxkbcommon-x11-0
    xvfb xauth python3-venv
    python3-gi gir1.2-gst-rtsp-server-1.0 gstreamer1.0-plugins-base
    gstreamer1.0-plugins-good gstreamer1.0-plugins-bad gstreamer1.0-plugins-ugly
)
if command -v apt-get >/dev/null 2>&1 && command -v dpkg-query >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
    missing=()
    for pkg in "${APT_PACKAGES[@]}"; do
        dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q 'install ok installed' || missing+=("$pkg")
    done
    if [ ${#missing[@]} -gt 0 ]; then
        echo "setup: installing system packages: ${missing[*]}"
        apt-get update -qq
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
    else
        echo "setup: system packages ok"
    fi
else
    echo "setup: not root or no apt-get: skipping system packages (the GUI needs: ${APT_PACKAGES[*]})"
fi

# --- 2. virtual environment --------------------------------------------------------------
if [ ! -x .venv/bin/python ]; then
    PYTHON=""
    for candidate in python3.11 python3; do
        if command -v "$candidate" >/dev/null 2>&1 \
            && "$candidate" -c 'import sys; sys.exit(sys.version_info < (3, 11))' 2>/dev/null; then
            PYTHON="$candidate"; break
        fi
    done
    if [ -z "$PYTHON" ]; then
        echo "setup: need Python >= 3.11 (python3.11 or python3)" >&2
        exit 1
    fi
    echo "setup: creating .venv with $PYTHON ($("$PYTHON" --version 2>&1))"
    "$PYTHON" -m venv .venv
fi
PY=.venv/bin/python
export PIP_DISABLE_PIP_VERSION_CHECK=1
"$PY" -m pip install -q -r requirements.txt -r requirements-dev.txt
"$PY" -m pip install -q --no-deps -r requirements-nodeps.txt  # see the file for why
# Editable install (console script `objecttracker`; hatchling comes from
# requirements-dev.txt, so no build isolation), redone only when pyproject.toml or the
# requirements change.  Its build output is shown only on failure.
STAMP=.venv/.objecttracker-editable
want="$(cat pyproject.toml requirements.txt requirements-dev.txt requirements-nodeps.txt | sha256sum | cut -d' ' -f1)"
if [ "$(cat "$STAMP" 2>/dev/null)" != "$want" ] || ! "$PY" -m pip show -q objecttracker >/dev/null 2>&1; then
    if ! log="$("$PY" -m pip install -q --no-deps --no-build-isolation -e . 2>&1)"; then
        echo "$log" >&2
        echo "setup: 'pip install -e .' failed" >&2
        exit 1
    fi
    echo "$want" > "$STAMP"
fi
echo "setup: python packages ok ($("$PY" --version 2>&1) in .venv)"

# --- 3. assets ---------------------------------------------------------------------------
# The demo video is Debian opencv-doc's examples/data/vtest.avi: without one in the offline
# folder or the cache, download that package (no root needed) and offer its copy.
OFFLINE="${ASSET_ARGS[1]:-${OBJECTTRACKER_ASSETS:-}}"
CACHE="$("$PY" -c 'from objecttracker.core.assets import asset_dir; print(asset_dir())')"
if [ ! -f "$CACHE/PETS09-S2L1.avi" ] && [ ! -f "$OFFLINE/PETS09-S2L1.avi" ] \
        && [ ! -f "$OFFLINE/vtest.avi" ] && command -v apt-get >/dev/null 2>&1 \
        && command -v dpkg-deb >/dev/null 2>&1; then
    DEB_DIR="$(mktemp -d)"
    trap 'rm -rf "$DEB_DIR"' EXIT
    if (cd "$DEB_DIR" && { apt-get download -q opencv-doc >/dev/null 2>&1 \
            || { [ "$(id -u)" = 0 ] && apt-get update -qq && apt-get download -q opencv-doc >/dev/null 2>&1; }; }) \
        && dpkg-deb -x "$DEB_DIR"/opencv-doc_*.deb "$DEB_DIR/x"; then
        mkdir -p "$DEB_DIR/from"
        found="$(find "$DEB_DIR/x" -name 'vtest.avi*' | head -n 1)"
        case "$found" in
            *.gz) gunzip -c "$found" > "$DEB_DIR/from/vtest.avi" ;;
            ?*) cp "$found" "$DEB_DIR/from/vtest.avi" ;;
        esac
        [ -n "$OFFLINE" ] && [ -f "$OFFLINE/yolox_nano.onnx" ] && cp "$OFFLINE/yolox_nano.onnx" "$DEB_DIR/from/"
        "$PY" -m objecttracker.core.assets --from "$DEB_DIR/from" >/dev/null || true
    else
        echo "setup: could not take the demo video from Debian's opencv-doc package (optional)"
    fi
fi
"$PY" -m objecttracker.core.assets ${ASSET_ARGS[@]+"${ASSET_ARGS[@]}"}
