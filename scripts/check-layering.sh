#!/usr/bin/env bash
# Fails if a library includes a header of a library above it (the order stated atop CMakeLists.txt), if
# <mpi.h> is included outside comm/, or <hdf5.h> outside data/hdf5_util.h. Tests are held to their library:
# tests/<lib>/ may include what <lib> may, plus tests/ helpers.
#   bash scripts/check-layering.sh [repo root]
set -euo pipefail
cd "${1:-$(dirname "$0")/..}"

# Sets LIB to the library of a repository path (a source file or an included header); empty if none.
lib_of() {
  local p=${1#tests/}
  case "$p" in
    base/*) LIB=base ;;
    model/*) LIB=model ;;
    comm/*) LIB=comm ;;
    data/*) LIB=data ;;
    eval/envs/*) LIB=envs ;;
    eval/*) LIB=eval ;;
    trainer/*) LIB=trainer ;;
    bench/*) LIB=bench ;;
    tools/*) LIB=tools ;;
    *) LIB="" ;;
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
  lib_of "$f"
  lib=$LIB
  [ -n "$lib" ] || continue
  while IFS= read -r line; do
    n=${line%%:*}
    [[ $line =~ include[[:space:]]*[\"\<]([^\">]+) ]] && inc=${BASH_REMATCH[1]}
    case "$line" in
      *'#include <mpi.h>'* | *'#include <mpi.h'*)
        if [ "$lib" != comm ] && [[ "$f" != tests/* ]]; then
          echo "$f:$n: includes <mpi.h>: only comm/ talks MPI (use comm/comm.h)"; bad=1
        fi
        continue ;;
      *'#include <hdf5.h>'*)
        if [ "$f" != data/hdf5_util.h ] && [[ "$f" != tests/* ]]; then
          echo "$f:$n: includes <hdf5.h>: HDF5 goes through data/hdf5_util.h"; bad=1
        fi
        continue ;;
      *'#include "'*) ;;
      *) continue ;;
    esac
    [[ "$inc" == tests/* ]] && [[ "$f" == tests/* ]] && continue
    lib_of "$inc"
    target=$LIB
    if [ -z "$target" ]; then
      echo "$f:$n: includes \"$inc\", which is in no library"; bad=1; continue
    fi
    if [[ " ${allowed[$lib]} " != *" $target "* ]]; then
      echo "$f:$n: $lib includes \"$inc\" ($target is above $lib; order: see CMakeLists.txt)"; bad=1
    fi
  done < <(grep -nE '^[[:space:]]*#[[:space:]]*include[[:space:]]*["<]' "$f" || true)
done < <(list_sources)

if [ "$bad" -ne 0 ]; then
  echo "check-layering: FAILED (a library may include only itself and the libraries below it)"
  exit 1
fi
echo "check-layering: ok"
