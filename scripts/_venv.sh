# Sourced by scripts/run and scripts/test: create or reuse .venv at the repository root and
# install the pinned dependencies, the six packages and the example law package
# (examples/pendubot_example_laws) into it, editable. Reinstalls only when requirements.txt
# or a package's setup.py/package.xml changed.
set -euo pipefail
REPO_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${PENDUBOT_VENV:-$REPO_ROOT/.venv}"
PYTHON_BIN="${PYTHON:-python3}"
PACKAGES=(pendubot_msgs_py pendubot_model pendubot_sim pendubot_observer pendubot_controller
          pendubot_lab)
PACKAGE_DIRS=()
for pkg in "${PACKAGES[@]}"; do PACKAGE_DIRS+=("$REPO_ROOT/src/$pkg"); done
PACKAGE_DIRS+=("$REPO_ROOT/examples/pendubot_example_laws")

if [ ! -x "$VENV/bin/python" ]; then
  echo "[setup] creating virtual environment $VENV" >&2
  "$PYTHON_BIN" -m venv "$VENV"
fi

stamp_input() {
  cat "$REPO_ROOT/requirements.txt"
  for dir in "${PACKAGE_DIRS[@]}"; do
    cat "$dir/setup.py" "$dir/package.xml"
  done
}
STAMP="$VENV/.pendubot-install-stamp"
WANT="$(stamp_input | sha256sum | cut -d' ' -f1) $REPO_ROOT"
# One install at a time: a second scripts/run or scripts/test waits for the first's.
exec 9>"$VENV/.pendubot-install-lock"
flock 9
if [ "$(cat "$STAMP" 2>/dev/null || true)" != "$WANT" ]; then
  echo "[setup] installing pinned dependencies and packages into $VENV" >&2
  LOG="$VENV/pip-install.log"
  args=()
  for dir in "${PACKAGE_DIRS[@]}"; do args+=(-e "$dir"); done
  if ! { "$VENV/bin/python" -m pip install --disable-pip-version-check --upgrade pip &&
         "$VENV/bin/python" -m pip install --disable-pip-version-check \
           -r "$REPO_ROOT/requirements.txt" &&
         "$VENV/bin/python" -m pip install --disable-pip-version-check --no-deps "${args[@]}"
       } >"$LOG" 2>&1; then
    tail -n 40 "$LOG" >&2
    echo "[setup] installation failed; the full log is $LOG" >&2
    exit 1
  fi
  echo "$WANT" > "$STAMP"
fi
flock -u 9
exec 9>&-
export PATH="$VENV/bin:$PATH"
# Graph processes discover only on this machine unless the caller says otherwise.
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
