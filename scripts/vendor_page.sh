#!/usr/bin/env bash
# Reproduce app/web/vendor/three/ and app/web/vendor/urdf-loader/: the 3D view of the page at /, served from the
# package as ES modules (no CDN, no bundler, no import map: the page's CSP refuses inline scripts, and an import map
# is one). The bare specifiers the packages use ('three', 'three/examples/jsm/…') are rewritten to relative paths.
#
# Pinned npm versions, checked against the registry's sha512 integrity; only the modules the page imports are kept,
# with each package's licence. urdf-loader's tarball carries no LICENSE file: its README states Apache-2.0 and the
# Caltech/JPL copyright, so the README's licence section and the Apache-2.0 text (from swagger-ui-dist, vendored by
# scripts/vendor_docs.sh) are kept beside it. Needs npm, tar, sha512sum, base64, sed.
# Run from the repository root: bash scripts/vendor_page.sh
set -euo pipefail

THREE=0.187.0
THREE_SHA512=Qiu7R+Cmh8CstZsY1uJOSWnVlfo7ZtNLV7mF8Jltk3LB3AtDu9cRZlcnRKkAk8Y4z6KKw35z7Y7Urd7jWY8etA==
URDF_LOADER=0.13.1
URDF_LOADER_SHA512=bHHoh0Yxrgrw91dPAmVnzKleA8HiVMeHy6xYqOVRw3LuZ2hDOwUiQVCbrzPZckO5S30F1Yym8zLCINN0HfcM3w==

dest=app/web/vendor
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

fetch() {  # name version sha512 -> $work/name/ (the unpacked tarball)
  local name=$1 version=$2 sha=$3 tgz
  tgz=$(cd "$work" && npm pack --silent "$name@$version")
  if [ "$(sha512sum "$work/$tgz" | cut -d' ' -f1 | xxd -r -p | base64 -w0)" != "$sha" ]; then
    echo "$name@$version: sha512 differs from the pinned one" >&2
    exit 1
  fi
  mkdir -p "$work/$name"
  tar xzf "$work/$tgz" -C "$work/$name" --strip-components=1
}

fetch three "$THREE" "$THREE_SHA512"
fetch urdf-loader "$URDF_LOADER" "$URDF_LOADER_SHA512"

rm -rf "$dest/three" "$dest/urdf-loader"
t=$work/three
mkdir -p "$dest/three/build" "$dest/three/addons/loaders/collada" "$dest/three/addons/controls"
cp "$t/build/three.module.js" "$t/build/three.core.js" "$dest/three/build/"
cp "$t/LICENSE" "$dest/three/"
for f in loaders/STLLoader.js loaders/ColladaLoader.js loaders/TGALoader.js loaders/collada/ColladaParser.js \
         loaders/collada/ColladaComposer.js controls/OrbitControls.js controls/TransformControls.js; do
  cp "$t/examples/jsm/$f" "$dest/three/addons/$f"
done
# 'three' → the build, relative to each addon's folder
sed -i "s#from 'three';#from '../../build/three.module.js';#" "$dest"/three/addons/*/*.js
sed -i "s#from 'three';#from '../../../build/three.module.js';#" "$dest"/three/addons/loaders/collada/*.js

u=$work/urdf-loader
mkdir -p "$dest/urdf-loader"
cp "$u/src/URDFLoader.js" "$u/src/URDFClasses.js" "$dest/urdf-loader/"
sed -n '/^# LICENSE/,$p' "$u/README.md" > "$dest/urdf-loader/LICENSE-NOTICE.md"
cp "$dest/swagger-ui/LICENSE" "$dest/urdf-loader/LICENSE"  # the Apache-2.0 text
sed -i -e "s#from 'three';#from '../three/build/three.module.js';#" \
       -e "s#from 'three/examples/jsm/#from '../three/addons/#" "$dest"/urdf-loader/*.js

if grep -rnE "^(import|\}).* from 'three" "$dest/three" "$dest/urdf-loader"; then
  echo "a bare 'three' import is left" >&2
  exit 1
fi
grep -v -e '^three ' -e '^urdf-loader ' "$dest/VERSIONS" > "$work/VERSIONS" || true
cat >> "$work/VERSIONS" <<TXT
three $THREE MIT sha512-$THREE_SHA512
urdf-loader $URDF_LOADER Apache-2.0 sha512-$URDF_LOADER_SHA512
TXT
cp "$work/VERSIONS" "$dest/VERSIONS"
du -sb "$dest/three" "$dest/urdf-loader"
