#!/usr/bin/env bash
# Build relplan-rules-VERSION.vsix from this folder (needs node/npm; fetches
# vscode-languageclient and @vscode/vsce from the npm registry). The build happens in a
# temporary copy, so node_modules never lands in the repository.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
version="$(node -p "require('$here/package.json').version")"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
cp -r "$here/." "$work/"
rm -f "$work"/*.vsix
cd "$work"
npm install --no-audit --no-fund --omit=dev
npx --yes @vscode/vsce package --allow-missing-repository -o "$here/relplan-rules-$version.vsix"
