#!/usr/bin/env bash
# Prove the type check really checks: a deliberately wrong call into the package, in a
# temporary file, must be reported by mypy (if collabslam.* were seen as Any, as with a
# default editable install and a global ignore_missing_imports, it would pass silently).
set -euo pipefail
cd "$(dirname "$0")/.."
planted="$(mktemp -d)"
trap 'rm -rf "$planted"' EXIT
cat > "$planted/planted.py" <<'PY'
from collabslam.geometry import Pose2D
from collabslam.nav.astar import plan

POSE = Pose2D("a", "b", "c", "d")
RESULT: int = plan(POSE, (0.0, 0.0), (1.0, 1.0))
PY
if out="$(python -m mypy "$planted/planted.py" 2>&1)"; then
    echo "mypy accepted a planted wrong call:"; echo "$out"; exit 1
fi
for expected in \
    'Too many arguments for "Pose2D"' \
    'Argument 1 to "Pose2D" has incompatible type "str"; expected "float"' \
    'Argument 1 to "plan" has incompatible type "Pose2D"; expected "Costmap"' \
    'Incompatible types in assignment (expression has type "PlanResult", variable has type "int")'
do
    if ! grep -qF "$expected" <<<"$out"; then
        echo "mypy did not report: $expected"; echo "$out"; exit 1
    fi
done
echo "mypy reports the planted errors (4 of 4 expected messages)"
