#!/usr/bin/env bash
# Every C++ source of the repository as the repository's .clang-format
# says (Google style, 100 columns): fails naming the files that are not.
# Fix them with
#   git ls-files '*.cc' '*.h' | xargs clang-format-14 -i
set -euo pipefail
cd "$(dirname "$0")/.."
command -v clang-format-14 > /dev/null || { echo "format: clang-format-14 is not installed (deploy/install-deps.sh)" >&2; exit 1; }
bad=()
while IFS= read -r f; do
  clang-format-14 --dry-run -Werror "$f" > /dev/null 2>&1 || bad+=("$f")
done < <(git ls-files '*.cc' '*.h')
if [ ${#bad[@]} -gt 0 ]; then
  printf 'format: not clang-formatted: %s\n' "${bad[@]}"
  exit 1
fi
echo "format: $(git ls-files '*.cc' '*.h' | wc -l) files clean"
