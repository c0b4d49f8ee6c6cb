#!/usr/bin/env bash
# Builds the .deb from a build tree, unpacks it into a staging directory and checks it: control
# fields and dependencies, the installed layout, exactly the shipped models and their card (no
# research model or result from results/), the desktop entry's keys, and that the staged
# binaries run and find the staged resources (not the source tree's).
# Usage: packaging/check-package.sh BUILD_DIR
set -euo pipefail
build=$(cd "$1" && pwd)
src=$(cd "$(dirname "$0")/.." && pwd)
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
fail() { echo "check-package: $*" >&2; exit 1; }

cpack -G DEB -B "$work/pkg" --config "$build/CPackConfig.cmake" >"$work/cpack.log" 2>&1 || { cat "$work/cpack.log"; fail "cpack failed"; }
deb=$(ls "$work"/pkg/*.deb 2>/dev/null | head -1)
[ -n "$deb" ] || fail "no .deb produced"
echo "check-package: built $(basename "$deb") ($(du -h "$deb" | cut -f1))"

# Control fields and the runtime dependencies.
info=$(dpkg-deb -f "$deb" Package Version Architecture Depends Maintainer Description)
echo "$info" | grep -q '^Package: tee-trainer$' || fail "bad Package field"
depends=$(dpkg-deb -f "$deb" Depends)
for dep in libqt6widgets6 libqt6gui6 libqt6core6 libqt6sql6-sqlite libvtk9.1 libgdcm3.0 libembree3-3 libtorch1.13 libopencv-core406 libopencv-imgcodecs406 libopenblas0 libgloo0; do
  echo "$depends" | grep -q "$dep" || fail "Depends lacks $dep: $depends"
done

# Layout.
root="$work/root"
dpkg-deb -x "$deb" "$root"
for f in usr/bin/tee-trainer usr/bin/tee-cli; do [ -x "$root/$f" ] || fail "missing executable $f"; done
for f in usr/share/tee-trainer/resources/tissues.json usr/share/tee-trainer/resources/views.json \
         usr/share/applications/org.teesim.TeeTrainer.desktop usr/share/icons/hicolor/scalable/apps/tee-trainer.svg \
         usr/share/metainfo/org.teesim.TeeTrainer.metainfo.xml; do
  [ -s "$root/$f" ] || fail "missing $f"
done
# The models: exactly the shipped policies and their card, each the repository's file.
shipped="README.md crl-ba-laa.teemodel crl-ba.teemodel"
models="$root/usr/share/tee-trainer/models"
for f in $shipped; do
  [ -s "$models/$f" ] || fail "missing usr/share/tee-trainer/models/$f"
  cmp -s "$models/$f" "$src/models/$f" || fail "usr/share/tee-trainer/models/$f is not the repository's models/$f"
done
found=$(cd "$models" && find . -mindepth 1 | sed 's|^\./||' | LC_ALL=C sort | tr '\n' ' ' | sed 's/ $//')
[ "$found" = "$shipped" ] || fail "usr/share/tee-trainer/models/ holds '$found', expected exactly '$shipped'"
others=$(cd "$root" && find . -name '*.teemodel' ! -path "./usr/share/tee-trainer/models/*" | sed 's|^\./||')
[ -z "$others" ] || fail "model files outside the shipped list: $others"
# Nothing of results/ (research models, tables, curves, metrics), under any name or place.
if [ -d "$src/results" ]; then
  while IFS= read -r f; do
    name=$(basename "$f")
    [ "$name" = README.md ] && continue
    hit=$(find "$root" -name "$name" | head -1)
    [ -z "$hit" ] || fail "the package holds ${hit#"$root"/}, a file of results/"
  done < <(cd "$src/results" && find . -type f)
fi
grep -q '<svg' "$root/usr/share/icons/hicolor/scalable/apps/tee-trainer.svg" || fail "the icon is not an SVG"
png="$root/usr/share/icons/hicolor/256x256/apps/tee-trainer.png"
[ "$(head -c 8 "$png" 2>/dev/null | od -An -tx1 | tr -d ' \n')" = 89504e470d0a1a0a ] || fail "missing or bad 256x256 PNG icon"

# The desktop entry: required keys, Exec names a packaged binary, Icon a packaged icon.
desktop="$root/usr/share/applications/org.teesim.TeeTrainer.desktop"
[ "$(grep -v '^#' "$desktop" | grep -v '^$' | head -1)" = "[Desktop Entry]" ] || fail "desktop file: no [Desktop Entry] group first"
key() { sed -n "s/^$1=//p" "$desktop" | head -1; }
[ "$(key Type)" = Application ] || fail "desktop file: Type must be Application"
[ -n "$(key Name)" ] || fail "desktop file: no Name"
[ -n "$(key Comment)" ] || fail "desktop file: no Comment"
exe=$(key Exec | cut -d' ' -f1)
[ -x "$root/usr/bin/$exe" ] || fail "desktop file: Exec=$exe is not a packaged binary"
icon=$(key Icon)
ls "$root"/usr/share/icons/hicolor/*/apps/"$icon".* >/dev/null 2>&1 || fail "desktop file: Icon=$icon is not packaged"
[ "$(key Terminal)" = false ] || fail "desktop file: Terminal must be false"
key Categories | grep -q ';$' || fail "desktop file: Categories must end with ';'"
if grep -v '^#' "$desktop" | grep -v '^$' | grep -v '^\[' | grep -qv '^[A-Za-z0-9-]*\(\[[^]]*\]\)\?='; then
  fail "desktop file: a line is not a key=value pair"
fi
if command -v desktop-file-validate >/dev/null; then desktop-file-validate "$desktop" || fail "desktop-file-validate"; fi

# The staged binaries run and use the staged resources.
unset TEE_RESOURCE_DIR
"$root/usr/bin/tee-cli" --help >/dev/null || fail "staged tee-cli --help failed"
QT_QPA_PLATFORM=offscreen "$root/usr/bin/tee-trainer" --help >/dev/null 2>&1 || fail "staged tee-trainer --help failed"
(cd "$work" && "$root/usr/bin/tee-cli" simulate --state 75,0,0,-15,0 --size 64x64 --out "$work/sim" >"$work/sim.log" 2>&1) ||
  { cat "$work/sim.log"; fail "staged tee-cli simulate failed"; }
ls "$work"/sim/*.png >/dev/null 2>&1 || fail "staged tee-cli simulate wrote no image"
# Without the staged tissue table the staged binary must fail naming the staged path: it read
# the staged resources, not the source tree's.
mv "$root/usr/share/tee-trainer/resources/tissues.json" "$work/tissues.json"
if (cd "$work" && "$root/usr/bin/tee-cli" simulate --state 75,0,0,-15,0 --size 64x64 --out "$work/sim2" >"$work/sim2.log" 2>&1); then
  fail "staged tee-cli ran without the staged tissue table: it does not use the staged resources"
fi
grep -q "$root/usr/share/tee-trainer/resources" "$work/sim2.log" || { cat "$work/sim2.log"; fail "the error does not name the staged resources"; }
echo "check-package: ok"
