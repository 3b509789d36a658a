#!/usr/bin/env bash
# What the compiler cannot see of jwm's layering. The floors (which library builds on which) are stated once, in
# cmake/floors.cmake; the build gives each library an include directory with only its own folder, so an upward
# #include does not compile. This script reads the same table and fails if
#   * a file includes a header of a floor above its own, in any spelling: "x/y.h" or <x/y.h>, `#include` or
#     `# include`, or a quoted path that is in no library ("../trainer/train.h" compiles: it is relative);
#   * <mpi.h> (or comm/mpi_detail.h) is included outside comm/, or <hdf5.h> outside data/hdf5_util.h;
#   * the "may include" column of docs/architecture.md differs from the table;
#   * a `Note [X]` is cited that no `Note [X]:` defines, or two headers define a type of the same name (two
#     `jwm::ObjectiveConfig` linked into one binary: an ODR violation no compiler or linker reports).
# Tests are held to their library: tests/<folder>/ may include what that floor may, plus tests/ helpers.
#   bash scripts/check-layering.sh [repo root]
set -euo pipefail
cd "${1:-$(dirname "$0")/..}"

# ---- the floors: name, folder, what each may include (itself and the closure of what it builds on) ----
declare -A folder_of below allowed
floors=()
while read -r name dir rest; do
  [ -n "$name" ] || continue
  floors+=("$name")
  folder_of[$name]=$dir
  below[$name]=$rest
done < <(cmake -P cmake/floors.cmake)
[ "${#floors[@]}" -gt 0 ] || { echo "check-layering: no floors read from cmake/floors.cmake"; exit 1; }
for name in "${floors[@]}"; do
  todo=($name) seen=" "
  while [ "${#todo[@]}" -gt 0 ]; do
    x=${todo[0]} todo=("${todo[@]:1}")
    [[ "$seen" == *" $x "* ]] && continue
    [ -n "${folder_of[$x]+set}" ] || { echo "cmake/floors.cmake: $name builds on unknown floor '$x'"; exit 1; }
    seen+="$x "
    todo+=(${below[$x]})
  done
  allowed[$name]=$seen
done
# folders longest first, so eval/envs/ is found before eval/
mapfile -t by_length < <(for n in "${floors[@]}"; do echo "${#folder_of[$n]} $n"; done | sort -rn | cut -d' ' -f2)

# Sets LIB to the floor of a repository path (a source file, or an included header); empty if none.
lib_of() {
  local p=${1#tests/} n
  LIB=""
  for n in "${by_length[@]}"; do
    if [[ "$p" == "${folder_of[$n]}"/* ]]; then LIB=$n; return; fi
  done
}

list_sources() {
  if git rev-parse --is-inside-work-tree > /dev/null 2>&1; then
    git ls-files -co --exclude-standard -- '*.h' '*.cpp'
  else
    find . -path ./build -prune -o \( -name '*.h' -o -name '*.cpp' \) -printf '%P\n'
  fi
}
mapfile -t sources < <(list_sources)

bad=0
include_re='^[[:space:]]*#[[:space:]]*include[[:space:]]*([\"<])([^\">]+)[\">]'
for f in "${sources[@]}"; do
  [ -f "$f" ] || continue  # deleted in the work tree, still in the index
  lib_of "$f"
  lib=$LIB
  [ -n "$lib" ] || continue
  while IFS= read -r line; do
    n=${line%%:*}
    text=${line#*:}
    [[ $text =~ $include_re ]] || continue
    quote=${BASH_REMATCH[1]} inc=${BASH_REMATCH[2]}
    if [[ "$inc" =~ (^|/)mpi\.h$ || "$inc" == mpi/* || "$inc" == comm/mpi_detail.h ]]; then
      if [ "$lib" != comm ]; then
        echo "$f:$n: includes $inc: only comm/ talks MPI (use comm/comm.h)"; bad=1
      fi
      continue
    fi
    if [[ "$inc" =~ (^|/)(hdf5|H5[A-Za-z]*)\.h$ ]]; then
      if [ "$f" != data/hdf5_util.h ] && [[ "$f" != tests/* ]]; then
        echo "$f:$n: includes $inc: HDF5 goes through data/hdf5_util.h"; bad=1
      fi
      continue
    fi
    [[ "$inc" == tests/* ]] && [[ "$f" == tests/* ]] && continue
    lib_of "$inc"
    target=$LIB
    if [ -z "$target" ]; then
      # <...> outside our folders is a system or package header; a quoted path in no folder is a relative one
      [ "$quote" = '<' ] && continue
      echo "$f:$n: includes \"$inc\", which is in no library (spell it from the repository root)"; bad=1; continue
    fi
    if [[ "${allowed[$lib]}" != *" $target "* ]]; then
      echo "$f:$n: $lib includes $inc ($target is not below $lib; the floors: cmake/floors.cmake)"; bad=1
    fi
  done < <(grep -nE '^[[:space:]]*#[[:space:]]*include' "$f" || true)
done

# ---- docs/architecture.md: one row per floor, its "may include" column = the table's closure ----
doc=docs/architecture.md
declare -A doc_row
while IFS= read -r row; do
  IFS='|' read -r _ c1 c2 c3 _ <<< "$row"
  dir=$(sed -E 's/^[[:space:]]*`([^`]*)\/`[[:space:]]*$/\1/' <<< "$c2")
  may=$(sed -E 's/^[[:space:]]+|[[:space:]]+$//g' <<< "$c3")
  doc_row[$dir]=$may
done < <(grep -E '^\| [^|]+ \| `[^`|]+/` \|' "$doc" || true)
for name in "${floors[@]}"; do
  dir=${folder_of[$name]}
  want=""
  for x in "${floors[@]}"; do  # bottom-up order, without the floor itself
    [ "$x" != "$name" ] && [[ "${allowed[$name]}" == *" $x "* ]] && want+="${want:+, }$x"
  done
  [ -n "$want" ] || want="nothing of ours"
  if [ -z "${doc_row[$dir]+set}" ]; then
    echo "$doc: no row for $name (\`$dir/\`) in the library table"; bad=1
  elif [ "${doc_row[$dir]}" != "$want" ]; then
    echo "$doc: $name may include '$want' (cmake/floors.cmake), the table says '${doc_row[$dir]}'"; bad=1
  fi
done

# ---- words that are true: every cited Note is defined; one type per name across headers ----
while IFS= read -r note; do
  if ! grep -rqF -- "$note:" "${sources[@]}" docs 2> /dev/null; then
    where=$(grep -rlF -- "$note" "${sources[@]}" docs 2> /dev/null | head -3 | tr '\n' ' ')
    echo "$note is cited (${where% }) but defined nowhere (expected a comment '$note: ...')"; bad=1
  fi
done < <(grep -rhoE 'Note \[[^]]+\]' "${sources[@]}" docs 2> /dev/null | sort -u)
while read -r count name; do
  files=$(grep -lE "^(struct|class|enum class|enum|union) $name( final)?( *: *[^:;{][^;{]*)? *\{" -- $(printf '%s\n' "${sources[@]}" | grep '\.h$') | tr '\n' ' ')
  echo "type $name is defined in $count headers (${files% }): one name, one meaning"; bad=1
done < <(printf '%s\n' "${sources[@]}" | grep '\.h$' | xargs grep -hoE '^(struct|class|enum class|enum|union) [A-Za-z_][A-Za-z0-9_]*( final)?( *: *[^:;{][^;{]*)? *\{' |
         sed -E 's/^(struct|class|enum class|enum|union) ([A-Za-z0-9_]+).*/\2/' | sort | uniq -c | awk '$1 > 1')

if [ "$bad" -ne 0 ]; then
  echo "check-layering: FAILED (a library may include only itself and the floors below it: cmake/floors.cmake)"
  exit 1
fi
echo "check-layering: ok"
