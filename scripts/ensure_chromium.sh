#!/usr/bin/env bash
# Make sure a headless Chromium is there for tests/test_book_browser.py.
# Installs Debian's `chromium` package when it is missing and we are root
# (as in CI); otherwise says that the browser check will be skipped.
set -euo pipefail

for name in "${CHROMIUM:-}" chromium chromium-browser google-chrome; do
    if [ -n "$name" ] && command -v "$name" >/dev/null 2>&1; then
        echo "chromium: using $(command -v "$name")"
        exit 0
    fi
done

if [ "$(id -u)" -eq 0 ] && command -v apt-get >/dev/null 2>&1; then
    echo "chromium: not found; installing Debian's chromium package (apt-get)"
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -q
    apt-get install -y -q chromium
    command -v chromium >/dev/null
    echo "chromium: installed $(command -v chromium)"
else
    echo "chromium: NOT FOUND, and not root, so it cannot be installed here." >&2
    echo "chromium: the browser check will be SKIPPED (install it: sudo apt-get install chromium)." >&2
fi
