#!/usr/bin/env bash
# test_full_disk.sh — a disk that fills while `jwm gen-data` and `jwm cache` write: one-line error, exit 1
# (never a segfault/abort), and nothing left that looks complete (no final file; any leftover is a
# ".partial" without complete=1). Uses a 2 MiB tmpfs when this process may mount one, else RLIMIT_FSIZE.
# Also: `cache --out <existing directory>` is refused before work and leaves no "<dir>.partial".
# Usage: bash test_full_disk.sh <path-to-jwm> <source-dir>
set -u
JWM=$1
PY=/usr/bin/python3
export OMP_NUM_THREADS=1
T=$(mktemp -d /tmp/jwm_test_full_disk.XXXXXX)
FULL="$T/full"
mkdir -p "$FULL"
MODE=fsize
if mount -t tmpfs -o size=2m tmpfs "$FULL" 2> /dev/null; then MODE=tmpfs; fi
trap '[ $MODE = tmpfs ] && umount "$FULL"; rm -rf "$T"' EXIT
fails=0
fail() { echo "FAIL: $*"; fails=$((fails + 1)); }
ok() { echo "ok: $*"; }
echo "full-disk mode: $MODE"

# run_full <name> <cmd...>: run with the disk limit (tmpfs: the mount; fsize: ulimit -f 2048 KiB with
# SIGXFSZ ignored so the write fails with EFBIG like ENOSPC instead of killing the process).
run_full() {
  local name=$1; shift
  if [ $MODE = tmpfs ]; then
    "$@" > /dev/null 2> "$T/$name.err"; echo $? > "$T/$name.rc"
  else
    (trap '' XFSZ; ulimit -f 2048; exec "$@") > /dev/null 2> "$T/$name.err"; echo $? > "$T/$name.rc"
  fi
  local rc; rc=$(cat "$T/$name.rc")
  [ "$rc" = 1 ] || fail "$name: exit $rc (expected 1; 139 = segfault, 134 = abort): $(tail -3 "$T/$name.err")"
  grep -q "Segmentation\|signal\|Aborted" "$T/$name.err" && fail "$name: crashed: $(cat "$T/$name.err")"
  [ "$(grep -c 'jwm: error' "$T/$name.err")" = 1 ] || fail "$name: expected one error line, got: $(cat "$T/$name.err")"
  [ "$(wc -l < "$T/$name.err")" -le 2 ] || fail "$name: more than the error on stderr: $(cat "$T/$name.err")"
  ok "$name: $(grep 'jwm: error' "$T/$name.err" | cut -c1-150)"
}

# No file that looks complete: every .h5 left in $FULL must be a .partial without complete=1.
check_nothing_complete() {
  local name=$1 f
  for f in "$FULL"/*; do
    [ -e "$f" ] || continue
    case "$f" in
      *.partial | *.parts) ;;
      *) fail "$name: left $f, which looks like a finished output" ;;
    esac
    if [ -f "$f" ] && $PY -c "import h5py,sys; f=h5py.File(sys.argv[1],'r'); sys.exit(0 if f.attrs.get('complete',0)==1 else 1)" "$f" 2> /dev/null; then
      fail "$name: $f is marked complete=1"
    fi
  done
}

run_full "gen-data wall" "$JWM" gen-data --env wall --episodes 40 --out "$FULL/w.h5" --no-progress
check_nothing_complete "gen-data"
rm -rf "$FULL"/*

# A dataset on the normal disk, its cache onto the full one (the merge's H5Ocopy used to segfault).
"$JWM" gen-data --env wall --episodes 12 --out "$T/w.h5" --no-progress 2> /dev/null || fail "gen-data on a free disk"
if [ $MODE = tmpfs ]; then
  dd if=/dev/zero of="$FULL/filler" bs=64k count=20 2> /dev/null  # leave ~700 KiB: parts fit, the merge does not
fi
run_full "cache onto a full disk" "$JWM" cache --data "$T/w.h5" --out "$FULL/c.h5" --quiet
rm -f "$FULL/filler"
check_nothing_complete "cache"

# --out an existing directory: refused up front; no "<dir>.partial" marked complete.
mkdir -p "$T/outdir"
if "$JWM" cache --data "$T/w.h5" --out "$T/outdir" --quiet 2> "$T/dir.err"; then fail "cache --out <dir> exited 0"; fi
grep -q "is a directory" "$T/dir.err" || fail "cache --out <dir>: unexpected error $(cat "$T/dir.err")"
[ -e "$T/outdir.partial" ] && fail "cache --out <dir> left $T/outdir.partial"
if "$JWM" gen-data --env wall --episodes 2 --out "$T/outdir" --no-progress 2> "$T/dir2.err"; then fail "gen-data --out <dir> exited 0"; fi
[ -e "$T/outdir.partial" ] && fail "gen-data --out <dir> left $T/outdir.partial"

if [ $fails -ne 0 ]; then echo "$fails failure(s)"; exit 1; fi
echo "all passed"
