#!/usr/bin/env bash
# diffbot's whole test suite: sets everything up (first run only), then runs pytest.
# Extra arguments go to pytest (e.g. -k ekf, -m "not ros"); test files or folders among them are
# run instead of the whole of test/. Exit code: pytest's, and 1 when no test ran.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
source scripts/setup.sh
paths=(test)
for arg in "$@"; do
  if [ -e "${arg%%::*}" ]; then paths=(); break; fi
done
set +e
python -m pytest "${paths[@]}" -q -p no:cacheprovider "$@"
rc=$?
set -e
if [ "$rc" -eq 5 ]; then
  echo "no test ran" >&2
  exit 1
fi
exit "$rc"
