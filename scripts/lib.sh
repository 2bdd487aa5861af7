# Shared by scripts/install and scripts/lock (sourced, not run).

# The wheel of torch 2.13.0 (CPU build) lies here on the project's machines. uv reads neither
# pip's configuration (find-links, the torch cap) nor this folder unless told, so every uv call
# names it; the lock pins torch==2.13.0+cpu with this file's sha256, which no PyPI file has.
WHEELS=/opt/wheels

# .venv with uv in it. uv comes from requirements/uv.txt (exact version, sha256 hashes) through
# the venv's own pip: the one step that uv cannot do for itself.
venv_with_uv() {
  local python="${PYTHON:-python3.11}" log
  command -v "$python" >/dev/null || python=python3
  [[ -x .venv/bin/python ]] || "$python" -m venv .venv
  log="$(mktemp)"
  if ! .venv/bin/python -m pip install -q --disable-pip-version-check --require-hashes \
        --no-deps -r requirements/uv.txt 2>"$log"; then
    cat "$log" >&2; rm -f "$log"; return 1
  fi
  rm -f "$log"
}
