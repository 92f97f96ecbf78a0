#!/usr/bin/env bash
# Builds the octopus-arm wheel that carries the `octopus` server binary (pyproject.toml at the
# repository root, maturin `bindings = "bin"`), installs it into a fresh virtual environment
# and checks that `octopus` is on that environment's PATH, serves, and that the client finds
# it without being told where (octopus_arm.spawn_server). Not part of scripts/test.sh: it
# compiles the server once more in release mode (several minutes on 2 cores).
#
#   scripts/build_wheel.sh [OUT_DIR]      (default: target/wheels)
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-target/wheels}"
venv="target/wheel-check-venv"

python3 -m venv "$venv"
"$venv/bin/python" -m pip install --quiet --upgrade pip 'maturin>=1.5,<2'
"$venv/bin/maturin" build --release --out "$out"
wheel=$(ls -t "$out"/octopus_arm-*.whl | head -n 1)
echo "built $wheel ($(du -h "$wheel" | cut -f1))"

"$venv/bin/python" -m pip install --quiet --force-reinstall "$wheel"
test -x "$venv/bin/octopus" || { echo "no octopus in $venv/bin" >&2; exit 1; }
"$venv/bin/octopus" scenes >/dev/null
env -u OCTOPUS_BIN PATH="$venv/bin:/usr/bin:/bin" "$venv/bin/python" - <<'PY'
import octopus_arm
from octopus_arm import find_server_binary, spawn_server

exe = find_server_binary()
with spawn_server("--log-level", "warn") as srv, srv.client() as c:
    c.hello()
    spec = c.make("food", encoding="auto")
    obs, info = c.reset(seed=1)
    c.step([0.5] * spec["action_space"]["shape"][0])
print(f"octopus-arm {octopus_arm.__version__}: {exe} serves; the client found it on its own")
PY
