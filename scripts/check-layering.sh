#!/usr/bin/env bash
# Fails if a library includes a header of a library above it (the order stated atop CMakeLists.txt), or if
# an MPI header is included outside comm/. Tests are held to their library: tests/<lib>/ may include what
# <lib> may, plus tests/ helpers.
#   bash scripts/check-layering.sh [repo root]
set -euo pipefail
cd "${1:-$(dirname "$0")/..}"

# Library of a repository path (a source file or an included header); empty if none.
lib_of() {
  case "$1" in
    tests/*) lib_of "${1#tests/}" ;;
    base/*) echo base ;;
    model/*) echo model ;;
    comm/*) echo comm ;;
    data/*) echo data ;;
    eval/envs/*) echo envs ;;
    eval/*) echo eval ;;
    trainer/*) echo trainer ;;
    bench/*) echo bench ;;
    tools/*) echo tools ;;
    *) echo "" ;;
  esac
}

# What each library may include (itself and everything below it).
declare -A allowed=(
  [base]="base"
  [model]="base model"
  [comm]="base comm"
  [data]="base model comm data"
  [envs]="base envs"
  [eval]="base model comm data envs eval"
  [trainer]="base model comm data envs eval trainer"
  [bench]="base model comm data envs eval trainer bench"
  [tools]="base model comm data envs eval trainer bench tools"
)

list_sources() {
  if git rev-parse --is-inside-work-tree > /dev/null 2>&1; then
    git ls-files -co --exclude-standard -- '*.h' '*.cpp'
  else
    find . -path ./build -prune -o \( -name '*.h' -o -name '*.cpp' \) -printf '%P\n'
  fi
}

bad=0
while IFS= read -r f; do
  [ -f "$f" ] || continue  # deleted in the work tree, still in the index
  lib=$(lib_of "$f")
  [ -n "$lib" ] || continue
  while IFS= read -r line; do
    n=${line%%:*}
    inc=$(sed -E 's/^[0-9]+:[[:space:]]*#[[:space:]]*include[[:space:]]*["<]([^">]+)[">].*/\1/' <<< "$line")
    case "$line" in
      *'#include <mpi.h>'* | *'#include <mpi.h'*)
        if [ "$lib" != comm ] && [[ "$f" != tests/* ]]; then
          echo "$f:$n: includes <mpi.h>: only comm/ talks MPI (use comm/comm.h)"; bad=1
        fi
        continue ;;
      *'#include "'*) ;;
      *) continue ;;
    esac
    [[ "$inc" == tests/* ]] && [[ "$f" == tests/* ]] && continue
    target=$(lib_of "$inc")
    if [ -z "$target" ]; then
      echo "$f:$n: includes \"$inc\", which is in no library"; bad=1; continue
    fi
    if ! grep -qw "$target" <<< "${allowed[$lib]}"; then
      echo "$f:$n: $lib includes \"$inc\" ($target is above $lib; order: see CMakeLists.txt)"; bad=1
    fi
  done < <(grep -nE '^[[:space:]]*#[[:space:]]*include[[:space:]]*["<]' "$f" || true)
done < <(list_sources)

if [ "$bad" -ne 0 ]; then
  echo "check-layering: FAILED (a library may include only itself and the libraries below it)"
  exit 1
fi
echo "check-layering: ok"
