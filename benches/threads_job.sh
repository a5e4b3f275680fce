#!/usr/bin/env bash
# A 512 000-grain job on one thread and on two, side by side.
#
#   REPEATS=5 benches/threads_job.sh [JOB.toml]
#
# Default job: campaigns/jobs/wide.toml (the scaling bench's widest jet, run
# as `granjet job` runs it: frames, telemetry, checkpoints and the in-job
# measurement at their defaults, 40 d/u0 after the impact). Builds nothing:
# it uses target/release/granjet as it is. Each round runs the job with
# `--threads 1` and `--threads 2`, one after the other (which goes first
# alternates), and takes the ratio of their wall times (from /usr/bin/time)
# within the round, since the host's speed drifts. Both runs of every round
# must list the same products (size and SHA-256 in DONE).
#
# Prints and writes $RESULTS.md (default results/bench/threads_job): wall and
# CPU time per thread count and the speed-up, min/median/max over the rounds.
# Run directories go to a temporary directory, removed at the end.
set -euo pipefail

cd "$(dirname "$0")/.."
REPEATS=${REPEATS:-5}
RESULTS=${RESULTS:-results/bench/threads_job}
GRANJET=${GRANJET:-target/release/granjet}
JOB=${1:-campaigns/jobs/wide.toml}

die() { echo "benches/threads_job.sh: $*" >&2; exit 1; }
[ -x "$GRANJET" ] || die "$GRANJET not found: build it first with cargo build --release"
[ -x /usr/bin/time ] || die "/usr/bin/time not found (Debian: apt-get install time)"
case "$REPEATS" in '' | *[!0-9]* | 0) die "REPEATS=$REPEATS: give a whole number >= 1" ;; esac
[ -f "$JOB" ] || die "$JOB: no such job file"

WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT
mkdir -p "$(dirname "$RESULTS")"
rows="$WORK/rows"
: >"$rows"
products() { python3 -c 'import json,sys; print(json.dumps(json.load(open(sys.argv[1]))["products"], sort_keys=True))' "$1"; }

for r in $(seq 1 "$REPEATS"); do
    order="1 2"
    [ $((r % 2)) -eq 0 ] && order="2 1"
    for t in $order; do
        dir="$WORK/t$t"
        rm -rf "$dir"
        /usr/bin/time -o "$WORK/time" -f '%e %U %S' \
            "$GRANJET" job "$JOB" --out "$dir" --threads "$t" >"$WORK/out" 2>&1 ||
            { cat "$WORK/out" >&2; die "the job failed on $t thread(s)"; }
        read -r wall user sys <"$WORK/time"
        awk -v r="$r" -v t="$t" -v w="$wall" -v u="$user" -v s="$sys" 'BEGIN { print r, t, w, u + s }' >>"$rows"
        products "$dir/DONE" >"$WORK/products.$t"
        echo "[round $r/$REPEATS] --threads $t: $wall s wall" >&2
    done
    cmp -s "$WORK/products.1" "$WORK/products.2" ||
        die "round $r: the products differ between 1 and 2 threads"
done

# The engine's version as the binary reports it (the tree may have changed since its build).
rev=$("$GRANJET" --version | awk '{print $2}')
python3 - "$rows" "$JOB" "$REPEATS" "$rev" >"$RESULTS.md" <<'PY'
import statistics, sys
rows = [l.split() for l in open(sys.argv[1])]
job, repeats, rev = sys.argv[2], int(sys.argv[3]), sys.argv[4]
by = {}
for r, t, wall, cpu in rows:
    by.setdefault(int(r), {})[int(t)] = (float(wall), float(cpu))
def mmm(v):
    return f"{statistics.median(v):.2f} ({min(v):.2f}–{max(v):.2f})"
w1 = [by[r][1][0] for r in by]; w2 = [by[r][2][0] for r in by]
c1 = [by[r][1][1] for r in by]; c2 = [by[r][2][1] for r in by]
ratio = [by[r][1][0] / by[r][2][0] for r in by]
print("# Threads on a whole job\n")
print(f"`benches/threads_job.sh` ({rev}) on `{job}`: `granjet job` with `--threads 1` and `--threads 2`, "
      f"one after the other in each of {repeats} rounds (alternating which goes first); frames, telemetry, "
      "checkpoints and the in-job measurement at the job's defaults. Median (min–max) over the rounds; "
      "the speed-up is each round's ratio of wall times. Both runs of every round list the same products "
      "(size and SHA-256 in `DONE`).\n")
print("| threads | wall (s) | CPU, every thread (s) |\n|---|---|---|")
print(f"| 1 | {mmm(w1)} | {mmm(c1)} |")
print(f"| 2 | {mmm(w2)} | {mmm(c2)} |\n")
print(f"Speed-up of two threads: **{mmm(ratio)}×**; the products are identical.")
PY
cat "$RESULTS.md"
