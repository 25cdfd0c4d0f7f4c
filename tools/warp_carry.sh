#!/usr/bin/env bash
# warp-lang on the GPU host, which has no package index: its wheel (150 MB; 99 MB as tar.xz without its tests and
# examples) is over what one device call carries (64 MiB with the working tree), so it travels in parts over
# back-to-back calls while the machine stays warm (ignored folders left there by one call stay for the next).
#
#   here:    bash tools/warp_carry.sh pack [A_MB B_MB]  # .warp/{a,b,c}/part from warp-lang's wheel (pip download)
#   call 1:  carry [".whl", ".warp/a"]   command: true
#   call 2:  carry [".warp/b"]           command: true
#   call 3:  carry [".warp/c"]           command: bash tools/warp_carry.sh unpack /tmp/site && ...
#
# unpack checks the parts' sha256 (recorded by pack in .warp/c/SHA256SUMS) before extracting, and says which part is
# missing when the machine was given back between calls (then start again at call 1). Part sizes default to 26 MB
# (beside .whl in call 1) and 48 MB; the rest goes in call 3.
set -euo pipefail
WARP_VERSION=${WARP_VERSION:-1.20.1}
cmd=${1:-}
case "$cmd" in
pack)
  a_mb=${2:-26}
  b_mb=${3:-48}
  grep -qx '/.warp/' .git/info/exclude 2>/dev/null || echo '/.warp/' >> .git/info/exclude
  tmp=$(mktemp -d)
  archive=${WARP_ARCHIVE:-}  # an earlier pack's warp_site.tar.xz, to skip the download and the xz -9 (3 minutes)
  if [ -z "$archive" ]; then
    python3 -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 --implementation cp \
      --platform manylinux_2_28_x86_64 -d "$tmp" "warp-lang==$WARP_VERSION"
    mkdir -p "$tmp/site"
    (cd "$tmp/site" && python3 -m zipfile -e "$tmp"/warp_lang-*.whl . && rm -rf warp/tests warp/examples)
    tar cf - -C "$tmp/site" . | xz -9 -T2 > "$tmp/warp_site.tar.xz"
    archive="$tmp/warp_site.tar.xz"
  fi
  rm -rf .warp && mkdir -p .warp/a .warp/b .warp/c
  dd if="$archive" of=.warp/a/part bs=1000000 count="$a_mb" status=none
  dd if="$archive" of=.warp/b/part bs=1000000 skip="$a_mb" count="$b_mb" status=none
  dd if="$archive" of=.warp/c/part bs=1000000 skip=$((a_mb + b_mb)) status=none
  (cd .warp && sha256sum a/part b/part c/part > c/SHA256SUMS)
  du -b .warp/*/part
  rm -rf "$tmp"
  ;;
unpack)
  target=${2:?usage: warp_carry.sh unpack TARGET_DIR}
  for p in a b c; do
    [ -f ".warp/$p/part" ] || { echo "warp_carry: .warp/$p/part is missing (machine given back?): carry it again" >&2; exit 3; }
  done
  (cd .warp && sha256sum -c --quiet c/SHA256SUMS) || { echo "warp_carry: a part is damaged" >&2; exit 3; }
  mkdir -p "$target"
  cat .warp/a/part .warp/b/part .warp/c/part | xz -d | tar xf - -C "$target"
  echo "warp_carry: warp-lang $WARP_VERSION unpacked into $target"
  ;;
*)
  echo "usage: bash tools/warp_carry.sh pack [A_MB B_MB] | unpack TARGET_DIR" >&2
  exit 2
  ;;
esac
