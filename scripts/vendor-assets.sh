#!/usr/bin/env sh
# Copy the page's and the docs' libraries from node_modules (after `npm ci`)
# into the package: service/static/vendor/{leaflet,swagger-ui,redoc}.
# Used by `make static` and by the image's node stage, so both ship the same files.
set -eu
src=${1:-node_modules}
dst=${2:-service/static/vendor}
mkdir -p "$dst/leaflet" "$dst/swagger-ui" "$dst/redoc"
cp -r "$src/leaflet/dist/leaflet.js" "$src/leaflet/dist/leaflet.css" "$src/leaflet/dist/images" \
  "$src/leaflet/LICENSE" "$dst/leaflet/"
cp "$src/swagger-ui-dist/swagger-ui-bundle.js" "$src/swagger-ui-dist/swagger-ui.css" \
  "$src/swagger-ui-dist/favicon-32x32.png" "$src/swagger-ui-dist/LICENSE" "$dst/swagger-ui/"
cp "$src/redoc/bundles/redoc.standalone.js" "$src/redoc/LICENSE" "$dst/redoc/"
# ReDoc's menu footer loads its logo from Redocly's CDN, the one outside
# request it makes; an empty inline image takes its place.
sed -i 's#https://cdn.redoc.ly/redoc/logo-mini.svg#data:image/svg+xml,%3Csvg xmlns=%27http://www.w3.org/2000/svg%27/%3E#' \
  "$dst/redoc/redoc.standalone.js"
grep -q 'cdn.redoc.ly' "$dst/redoc/redoc.standalone.js" && { echo "vendor-assets: ReDoc still loads from its CDN" >&2; exit 1; }
exit 0
