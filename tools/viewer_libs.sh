#!/usr/bin/env bash
# Local copies of the scripts Brax's HTML viewer loads from the web (three.js, its OrbitControls, lil-gui, pako), in
# the versions its page names, from the npm registry: `bash tools/viewer_libs.sh DIR`, then
# `python -m mnse_jax.play RUN_DIR libs=DIR` writes a page that works offline (and MNSE_VIEWER_LIBS=DIR lets the
# test of that page run). Needs npm; prints nothing on success.
set -euo pipefail
dir="${1:?usage: tools/viewer_libs.sh DIR}"
mkdir -p "$dir"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
(cd "$work" && npm pack --silent three@0.150.1 lil-gui@0.18.0 pako@2.1.0 > /dev/null)
tar -xzf "$work/three-0.150.1.tgz" -C "$work" package/build/three.module.js package/examples/jsm/controls/OrbitControls.js
cp "$work/package/build/three.module.js" "$work/package/examples/jsm/controls/OrbitControls.js" "$dir/"
tar -xzf "$work/lil-gui-0.18.0.tgz" -C "$work" package/dist/lil-gui.esm.js
tar -xzf "$work/pako-2.1.0.tgz" -C "$work" package/dist/pako.min.js
cp "$work/package/dist/lil-gui.esm.js" "$work/package/dist/pako.min.js" "$dir/"
