#!/usr/bin/env bash
# test_rank_identity.sh — under `mpirun -np 2`, ranks that see different files behind the same relative path
# (per-rank working directories standing in for node-local disks) must refuse with one error on every rank
# instead of writing a cache mixed from both (jwm cache) or training on both (jwm train, data.cache);
# identical copies are accepted.
# Usage: bash test_rank_identity.sh <path-to-jwm> <source-dir>
set -u
JWM=$1
SRC=$2
. "$SRC/tests/cli/cli_test_lib.sh" rank_identity
need_mpirun
mkdir -p "$T/r0" "$T/r1"
"$JWM" gen-data --env wall --episodes 4 --steps 8 --seed 1 --out "$T/r0/d.h5" --no-progress 2> /dev/null || fail "gen-data 1"
"$JWM" gen-data --env wall --episodes 4 --steps 8 --seed 2 --out "$T/r1/d.h5" --no-progress 2> /dev/null || fail "gen-data 2"
cat > "$T/run.sh" <<EOF2
cd "$T/r\$OMPI_COMM_WORLD_RANK" && exec "$JWM" cache --data d.h5 --out "$T/\$1" --quiet
EOF2
if timeout 300 mpirun --oversubscribe -n 2 bash "$T/run.sh" mix.h5 > /dev/null 2> "$T/err"; then
  fail "two different files behind one path: exited 0"
fi
grep -q "rank 1 reads a different file" "$T/err" || fail "no rank-identity error: $(cat "$T/err")"
[ -e "$T/mix.h5" ] && fail "a mixed cache was written"
cp "$T/r0/d.h5" "$T/r1/d.h5"  # identical copies on both "nodes": fine
timeout 300 mpirun --oversubscribe -n 2 bash "$T/run.sh" same.h5 > /dev/null 2> "$T/err2" || fail "identical copies refused: $(cat "$T/err2")"
[ -e "$T/same.h5" ] || fail "no cache from identical copies"

# jwm train and jwm eval read on every rank too: data.cache / the checkpoint behind one path must be one file.
"$JWM" gen-data --env wall --episodes 12 --steps 45 --seed 1 --out "$T/r0/w.h5" --no-progress 2> /dev/null || fail "gen-data 3"
"$JWM" gen-data --env wall --episodes 12 --steps 45 --seed 2 --out "$T/r1/w.h5" --no-progress 2> /dev/null || fail "gen-data 4"
for r in 0 1; do
  "$JWM" cache --data "$T/r$r/w.h5" --out "$T/r$r/c.h5" --encoder pyramid --grid 2 --quiet 2> /dev/null || fail "cache $r"
done
cat > "$T/train.sh" <<EOF2
cd "$T/r\$OMPI_COMM_WORLD_RANK" && exec "$JWM" train --config "$2/configs/train/wall_cpu.yaml" --set data.cache=c.h5 \
  --set predictor.depth=2 --set optimization.epochs=1 --set optimization.iterations_per_epoch=2 \
  --set optimization.global_batch=4 --set training.val_every=0 --quiet --run-dir "$T/\$1"
EOF2
if timeout 300 mpirun --oversubscribe -n 2 bash "$T/train.sh" run_mix > /dev/null 2> "$T/err3"; then
  fail "train on two different caches behind one path: exited 0"
fi
grep -q "data.cache c.h5: rank 1 reads a different file" "$T/err3" || fail "train: no rank-identity error: $(tail -3 "$T/err3")"
ls "$T/run_mix/checkpoints"/epoch-* > /dev/null 2>&1 && fail "train wrote a checkpoint from mixed caches"

# jwm train --resume: every rank reads <run>/checkpoints/latest itself. Node-local run directories holding
# different checkpoints (here: one rank's latest points at epoch 1, the other's at epoch 2) must be refused.
cp "$T/r0/c.h5" "$T/r1/c.h5"
cat > "$T/train2.sh" <<EOF2
cd "$T/r\$OMPI_COMM_WORLD_RANK" && exec "$JWM" train --config "$2/configs/train/wall_cpu.yaml" --set data.cache=c.h5 \
  --set predictor.depth=2 --set optimization.epochs=2 --set optimization.iterations_per_epoch=2 \
  --set optimization.global_batch=4 --set training.val_every=0 --quiet --run-dir run
EOF2
cat > "$T/resume.sh" <<EOF2
cd "$T/r\$OMPI_COMM_WORLD_RANK" && exec "$JWM" train --resume --quiet --run-dir run
EOF2
(cd "$T/r0" && timeout 300 mpirun --oversubscribe -n 2 bash "$T/train2.sh" > /dev/null 2> "$T/err4") \
  || fail "train for resume: $(tail -3 "$T/err4")"
rm -rf "$T/r1/run" && cp -a "$T/r0/run" "$T/r1/run"  # identical copies first: a resume must accept them
timeout 300 mpirun --oversubscribe -n 2 bash "$T/resume.sh" > /dev/null 2> "$T/err5" \
  || fail "resume from identical run copies refused: $(tail -3 "$T/err5")"
e1=$(basename "$(ls -d "$T/r0/run/checkpoints"/epoch-* | head -1)")
ln -sfn "$e1" "$T/r0/run/checkpoints/latest"  # rank 0 sees epoch 1, rank 1 the last epoch
if timeout 300 mpirun --oversubscribe -n 2 bash "$T/resume.sh" > /dev/null 2> "$T/err6"; then
  fail "resume from different checkpoints behind one path: exited 0"
fi
grep -q "rank 1 read a different checkpoint than rank 0" "$T/err6" \
  || fail "resume: no rank-identity error: $(tail -3 "$T/err6")"

if [ $fails -ne 0 ]; then echo "$fails failure(s)"; exit 1; fi
echo "all passed"
