#!/usr/bin/env bash
# test_eval.sh — `jwm eval` under MPI with the oracle world model on Wall: 1 and 3 ranks give identical per-episode
# results; an evaluation killed (SIGKILL) half-way and restarted (on another rank count) gives the same table; the
# video (its size, frame rate and frame count, by ffprobe) and PNG outputs; bad input fails with one line and a
# non-zero exit.
# Usage: bash test_eval.sh <path-to-jwm> <source-dir>
set -u
JWM=$1
SRC=$2
T=$(mktemp -d)
trap 'kill -9 $BG 2>/dev/null; rm -rf "$T"' EXIT
BG=
fail() { echo "FAIL: $*"; exit 1; }
export OMP_NUM_THREADS=1 OMP_WAIT_POLICY=passive OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
MPI="mpirun --oversubscribe"
# the per-episode columns that must not depend on the rank count (timings excluded)
stable() { cut -d, -f1-4,7-8 "$1"; }
summary() { cut -d, -f1-7 "$1"; }
SMALL=(--set episodes=10 --set samples=40 --set elites=5 --set iterations=4 --no-progress)

$MPI -n 1 "$JWM" eval --oracle --env wall --out "$T/np1" "${SMALL[@]}" > /dev/null || fail "np=1 eval failed"
$MPI -n 3 "$JWM" eval --oracle --env wall --out "$T/np3" "${SMALL[@]}" > /dev/null || fail "np=3 eval failed"
[ "$(wc -l < "$T/np1/episodes.csv")" -eq 11 ] || fail "np=1: expected header + 10 episodes"
[ "$(stable "$T/np1/episodes.csv")" == "$(stable "$T/np3/episodes.csv")" ] || \
  fail "np=1 and np=3 differ: $(diff <(stable "$T/np1/episodes.csv") <(stable "$T/np3/episodes.csv"))"
[ "$(summary "$T/np1/eval.csv")" == "$(summary "$T/np3/eval.csv")" ] || fail "eval.csv differs between np=1 and np=3"
[ "$(ls "$T/np3" | grep -c 'episodes.r.*jsonl')" -eq 3 ] || fail "np=3: expected one record file per rank"
head -1 "$T/np1/eval.csv" | grep -q '^episodes,episode_success,episode_success_se,episode_reward,ep_end_dist' || \
  fail "eval.csv header: $(head -1 "$T/np1/eval.csv")"

# kill -9 an evaluation half-way (paper budget: ~1 s per episode), restart it on 3 ranks
FULL=(--set episodes=8 --no-progress)
$MPI -n 1 "$JWM" eval --oracle --env wall --out "$T/ref" "${FULL[@]}" > /dev/null || fail "reference eval failed"
$MPI -n 2 "$JWM" eval --oracle --env wall --out "$T/killed" "${FULL[@]}" > /dev/null 2>&1 &
BG=$!
for _ in $(seq 600); do
  n=$(cat "$T"/killed/episodes.r*.jsonl 2>/dev/null | wc -l)
  [ "$n" -ge 3 ] && break
  sleep 0.1
done
kill -9 $BG; wait $BG 2>/dev/null; BG=
done_before=$(cat "$T"/killed/episodes.r*.jsonl | wc -l)
[ "$done_before" -lt 8 ] || fail "the run finished before it could be killed ($done_before records)"
[ -f "$T/killed/eval.csv" ] && fail "a killed run left an eval.csv"
$MPI -n 3 "$JWM" eval --oracle --env wall --out "$T/killed" "${FULL[@]}" > /dev/null || fail "restart failed"
[ "$(stable "$T/ref/episodes.csv")" == "$(stable "$T/killed/episodes.csv")" ] || \
  fail "killed+restarted table differs: $(diff <(stable "$T/ref/episodes.csv") <(stable "$T/killed/episodes.csv"))"
[ "$(summary "$T/ref/eval.csv")" == "$(summary "$T/killed/eval.csv")" ] || fail "eval.csv differs after the restart"
echo "killed after $done_before of 8 episodes; restart completed the same table"

# videos and cost plots
"$JWM" eval --oracle --env wall --out "$T/vid" --set episodes=1 --set samples=20 --set elites=4 --set iterations=3 \
  --set "video_dir=$T/vid/videos" --no-progress > /dev/null || fail "video eval failed"
head -c 12 "$T/vid/videos/episode_000000.mp4" | grep -q ftyp || fail "no MP4 for episode 0"
# a video a person can watch: observation | goal at 4x nearest-neighbour (2 x 4 x 65 = 520 wide, 4 x 65 plus two
# 24-px label strips = 308 high), 10 fps, one frame per env step (the start and the 30 steps)
command -v ffprobe > /dev/null || fail "ffprobe missing (apt-get install ffmpeg; scripts/install-deps.sh has it)"
probe=$(ffprobe -v error -select_streams v:0 -count_frames -show_entries stream=width,height,r_frame_rate,nb_read_frames \
  -of csv=p=0 "$T/vid/videos/episode_000000.mp4") || fail "ffprobe cannot read the episode video"
[ "$probe" = "520,308,10/1,31" ] || fail "video width,height,fps,frames: expected 520,308,10/1,31, got $probe"
[ -s "$T/vid/videos/episode_000000_cost.png" ] || fail "no cost PNG"
ls "$T/vid/videos" | grep -q partial && fail "temporary video left"

# bad input: one line, non-zero exit
for args in "--env wall --set elites=400" "--env wall --set planner=ngopt" "--env wall --set window=0" \
            "--env wall --set alpha=-1" "--env nowhere" "--env wall --set episodes=x"; do
  # shellcheck disable=SC2086
  if "$JWM" eval --oracle --out "$T/bad" $args 2> "$T/err.txt" > /dev/null; then fail "accepted $args"; fi
  [ "$(wc -l < "$T/err.txt")" -eq 1 ] || fail "$args: expected one error line, got: $(cat "$T/err.txt")"
done
"$JWM" eval --env wall --out "$T/bad" 2> "$T/err.txt" && fail "accepted neither --oracle nor --checkpoint"
grep -q "exactly one of --checkpoint or --oracle" "$T/err.txt" || fail "no checkpoint message: $(cat "$T/err.txt")"
# success per second (scripts/plot_success_per_second.py) from these real evaluations: a PNG and its table
tab=$(/usr/bin/python3 "$SRC/scripts/plot_success_per_second.py" --out "$T/sps.png" "np1=$T/np1" "np3=$T/np3:$T/np1" 2>&1) \
  || fail "plot_success_per_second.py: $tab"
[ "$(head -c 4 "$T/sps.png" | od -An -tx1 | tr -d ' \n')" = 89504e47 ] || fail "plot_success_per_second.py wrote no PNG"
echo "$tab" | grep -q "^| np3 | " || fail "success-per-second table: $tab"
err=$(/usr/bin/python3 "$SRC/scripts/plot_success_per_second.py" --out "$T/sps2.png" "x=$T/nothere" 2>&1) \
  && fail "plot_success_per_second.py accepted a missing directory"
echo "$err" | grep -q "nothere/eval.csv: missing" && [ ! -e "$T/sps2.png" ] || fail "missing-input message: $err"
echo "PASS"
