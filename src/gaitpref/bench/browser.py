"""Debian's Chromium as the browser test and `gaitpref bench app` drive it (through
Playwright, headless): where it is and the flags it runs with on a machine without a GPU."""

from __future__ import annotations

import shutil

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync",
        # WebGL in software (SwiftShader): there is no GPU here
        "--enable-unsafe-swiftshader", "--use-angle=swiftshader"]
