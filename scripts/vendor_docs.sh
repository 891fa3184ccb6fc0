#!/usr/bin/env bash
# Reproduce app/web/vendor/: Swagger UI and ReDoc for /docs and /redoc, served from the package (no CDN).
#
# Pinned npm versions, checked against the registry's sha512 integrity; only the files the pages load are
# kept, with each package's licence and its bundle's third-party notices. Needs npm, tar, sha512sum, base64.
# Run from the repository root: bash scripts/vendor_docs.sh
set -euo pipefail

SWAGGER_UI=5.35.0
SWAGGER_UI_SHA512=U06rpMtW9V3XPGOBeamTUSr0Z09jMX4IJuANpE/EZbAhw0G8CgwrzU4YmXkn/h0wCDNsXdGarTNNHC3sU8yVUQ==
REDOC=2.5.2
REDOC_SHA512=sTJfItvRkcDTojB6wdLN4M+Ua6mlZwElV21Tf8Mn7IbQF/1Os6GvgQpZyLWPGZZHbhy7GC1Or1hTMHfz1vKh5A==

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

fetch swagger-ui-dist "$SWAGGER_UI" "$SWAGGER_UI_SHA512"
fetch redoc "$REDOC" "$REDOC_SHA512"

rm -rf "$dest/swagger-ui" "$dest/redoc"  # the page's modules (scripts/vendor_page.sh) stay
mkdir -p "$dest/swagger-ui" "$dest/redoc"
s=$work/swagger-ui-dist
cp "$s/swagger-ui-bundle.js" "$s/swagger-ui-bundle.js.LICENSE.txt" "$s/swagger-ui.css" "$s/favicon-32x32.png" \
   "$s/LICENSE" "$s/NOTICE" "$dest/swagger-ui/"
# the bundle's last line names a source map that is not shipped; drop it so browsers do not ask for it
sed -i '/^\/\/# sourceMappingURL=/d' "$dest/swagger-ui/swagger-ui-bundle.js" "$dest/swagger-ui/swagger-ui.css"
r=$work/redoc
cp "$r/bundles/redoc.standalone.js" "$r/bundles/redoc.standalone.js.LICENSE.txt" "$r/LICENSE" "$dest/redoc/"
sed -i '/^\/\/# sourceMappingURL=/d' "$dest/redoc/redoc.standalone.js"
{ cat <<TXT
swagger-ui-dist $SWAGGER_UI Apache-2.0 sha512-$SWAGGER_UI_SHA512
redoc $REDOC MIT sha512-$REDOC_SHA512
TXT
  grep -v -e '^swagger-ui-dist ' -e '^redoc ' "$dest/VERSIONS" 2>/dev/null || true; } > "$work/VERSIONS"
cp "$work/VERSIONS" "$dest/VERSIONS"
du -sb "$dest/swagger-ui" "$dest/redoc"
