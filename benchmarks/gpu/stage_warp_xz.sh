#!/usr/bin/env bash
# Stage warp-lang for the GPU machine in two parts instead of ../shared/gpu's three: the wheel
# unpacked (less its examples and tests) and repacked as tar.xz is 98.5 MB for 1.19.0 against
# the wheel's 149 MB, so it travels in two calls of < 50 MB, one call fewer of the device's
# time. Run from the project's root (needs ../shared/gpu/stage-warp-wheel.sh's .wp1-.wp3, or
# a wheel given as $1). Writes .wpx1/ .wpx2/ (git-ignored). Then, on a cold machine:
#   1. carry [".wpx1"]:  mkdir -p /tmp/wp && cp .wpx1/* /tmp/wp/
#   2. carry [".wpx2"]:  cp .wpx2/* /tmp/wp/ && cd /tmp/wp && cat p.00 p.01 > w.tar.xz &&
#        echo "$(cat SHA256)  w.tar.xz" | sha256sum -c && mkdir -p /tmp/site &&
#        xz -d -c w.tar.xz | tar x -C /tmp/site && cd - && echo staged
# and the work's own call next, as after the three-part staging.
set -euo pipefail
root=$(git rev-parse --show-toplevel)
cd "$root"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
if [ $# -ge 1 ]; then cp "$1" "$tmp/w.whl"; else cat .wp1/part.00 .wp2/part.01 .wp3/part.02 > "$tmp/w.whl"; fi
mkdir "$tmp/x" && (cd "$tmp/x" && python3 -m zipfile -e ../w.whl .)
(cd "$tmp/x" && tar cf - --exclude=warp/examples --exclude=warp/tests warp warp_lang-*.dist-info) \
  | xz -T0 -9 > "$tmp/warp.tar.xz"
rm -rf .wpx1 .wpx2 && mkdir -p .wpx1 .wpx2
split -n 2 -d "$tmp/warp.tar.xz" "$tmp/p."
mv "$tmp/p.00" .wpx1/ && mv "$tmp/p.01" .wpx2/
sha256sum "$tmp/warp.tar.xz" | cut -d' ' -f1 > .wpx2/SHA256
for d in .wpx1 .wpx2; do
  grep -qxF "/$d/" .git/info/exclude 2>/dev/null || echo "/$d/" >> .git/info/exclude
done
echo "staged warp in .wpx1 .wpx2 ($(du -b "$tmp/warp.tar.xz" | cut -f1) bytes, sha256 $(cat .wpx2/SHA256))"
