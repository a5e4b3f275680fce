#!/usr/bin/env bash
# Side-by-side wall and CPU time of granjet and LAMMPS on the same scenes.
#
#   REPEATS=3 benches/lammps.sh [JOB.toml ...]
#
# Default jobs: campaigns/jobs/reference.toml and reference-mu0.2.toml.
# Builds nothing: it uses target/release/granjet as it is (build it first
# with `cargo build --release`) and `lmp` from PATH (Debian: apt-get install
# lammps). For each job it exports the scene (`granjet export lammps`), then
# runs granjet (`granjet job`, frames, checkpoints and telemetry at the job's
# defaults) and LAMMPS (`lmp -in in.granjet`, no dumps) one after the other,
# REPEATS times, every process and all its threads pinned to one core with
# `taskset -c $CORE` (default 1). Wall and CPU (user + system) times come
# from /usr/bin/time; CPU time is the less noisy one on a shared machine.
#
# Prints a table of min/median/max per engine and of the ratio
# LAMMPS/granjet (per repeat pair, wall and CPU), and writes $RESULTS.md and $RESULTS.csv
# (default results/bench/lammps). Run directories go to $WORK (default: a
# new temporary directory, removed at the end unless KEEP=1).
set -euo pipefail

cd "$(dirname "$0")/.."
REPEATS=${REPEATS:-3}
CORE=${CORE:-1}
RESULTS=${RESULTS:-results/bench/lammps}
GRANJET=${GRANJET:-target/release/granjet}
LMP=${LMP:-lmp}
if [ $# -eq 0 ]; then
    set -- campaigns/jobs/reference.toml campaigns/jobs/reference-mu0.2.toml
fi

die() { echo "benches/lammps.sh: $*" >&2; exit 1; }
[ -x "$GRANJET" ] || die "$GRANJET not found: build it first with cargo build --release"
command -v "$LMP" >/dev/null || die "$LMP not found: install LAMMPS (Debian: apt-get install lammps) or set LMP"
[ -x /usr/bin/time ] || die "/usr/bin/time not found (Debian: apt-get install time)"
command -v taskset >/dev/null || die "taskset not found (Debian: util-linux)"
case "$REPEATS" in '' | *[!0-9]* | 0) die "REPEATS=$REPEATS: give a whole number >= 1" ;; esac
for j in "$@"; do [ -f "$j" ] || die "$j: no such job file"; done

if [ -z "${WORK:-}" ]; then
    WORK=$(mktemp -d)
    [ "${KEEP:-0}" = 1 ] || trap 'rm -rf "$WORK"' EXIT
fi
mkdir -p "$WORK" "$(dirname "$RESULTS")"
GRANJET_ABS=$(cd "$(dirname "$GRANJET")" && pwd)/$(basename "$GRANJET")

csv="$WORK/times.csv"
echo "job,engine,repeat,wall_s,cpu_s,grains_at_end" >"$csv"
# "wall,cpu" from a /usr/bin/time -f '%e %U %S' file.
times() { tail -n 1 "$1" | awk '{ printf "%s,%.2f", $1, $2 + $3 }'; }
load_before=$(cut -d' ' -f1-3 /proc/loadavg)
started=$(date -u +%Y-%m-%dT%H:%M:%SZ)

for job in "$@"; do
    name=$(basename "$job" .toml)
    dir="$WORK/$name"
    rm -rf "$dir"
    mkdir -p "$dir"
    "$GRANJET" export lammps "$job" --out "$dir/lammps" >"$dir/export.txt"
    for r in $(seq 1 "$REPEATS"); do
        out="$dir/granjet-$r"
        rm -rf "$out"
        echo "[$name $r/$REPEATS] granjet job $job" >&2
        /usr/bin/time -f '%e %U %S' -o "$dir/time-granjet-$r" \
            taskset -c "$CORE" "$GRANJET_ABS" job "$job" --out "$out" >"$dir/granjet-$r.txt" 2>&1 ||
            die "granjet failed on $job: see $dir/granjet-$r.txt"
        left=$(sed -n 's/.* \([0-9][0-9]*\) remain.*/\1/p' "$dir/granjet-$r.txt" | tail -n 1)
        echo "$name,granjet,$r,$(times "$dir/time-granjet-$r"),${left:-}" >>"$csv"
        rm -rf "$out"
        echo "[$name $r/$REPEATS] lmp -in in.granjet" >&2
        (cd "$dir/lammps" && /usr/bin/time -f '%e %U %S' -o "../time-lammps-$r" \
            taskset -c "$CORE" "$LMP" -in in.granjet -log "log-$r.lammps" -screen none) ||
            die "LAMMPS failed on $job: see $dir/lammps/log-$r.lammps"
        # Atoms at the end: the thermo line just before "Loop time".
        left=$(awk '/^Loop time/ { print prev; exit } { prev = $3 }' "$dir/lammps/log-$r.lammps")
        echo "$name,lammps,$r,$(times "$dir/time-lammps-$r"),${left:-}" >>"$csv"
    done
done
load_after=$(cut -d' ' -f1-3 /proc/loadavg)

cp "$csv" "$RESULTS.csv"
table=$(python3 - "$csv" <<'EOF'
import csv, statistics, sys
rows = list(csv.DictReader(open(sys.argv[1])))
jobs = list(dict.fromkeys(r["job"] for r in rows))
def mmm(v):
    return f"{min(v):.2f} | {statistics.median(v):.2f} | {max(v):.2f}"
print("| job | quantity | min | median | max | runs |")
print("|---|---|---|---|---|---|")
for j in jobs:
    for col, what in (("wall_s", "wall"), ("cpu_s", "CPU")):
        g = {int(r["repeat"]): float(r[col]) for r in rows if r["job"] == j and r["engine"] == "granjet"}
        l = {int(r["repeat"]): float(r[col]) for r in rows if r["job"] == j and r["engine"] == "lammps"}
        ratio = [l[k] / g[k] for k in sorted(g) if k in l]
        print(f"| {j} | granjet {what} [s] | {mmm(list(g.values()))} | {len(g)} |")
        print(f"| {j} | LAMMPS {what} [s] | {mmm(list(l.values()))} | {len(l)} |")
        print(f"| {j} | LAMMPS/granjet, {what} | {mmm(ratio)} | {len(ratio)} |")
EOF
)
echo "$table"

{
    echo "# granjet and LAMMPS side by side"
    echo
    echo "Written by \`benches/lammps.sh\` (started $started, REPEATS=$REPEATS)."
    echo
    echo "Machine: $(nproc) cores ($(uname -m), $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2- | sed 's/^ //')),"
    echo "shared with other work while this ran (load average $load_before before, $load_after after);"
    echo "every run pinned to core $CORE with \`taskset -c $CORE\` (granjet's writer thread too)."
    echo "granjet $("$GRANJET" --version | cut -d' ' -f2-), LAMMPS $("$LMP" -h | sed -n 's/.*Simulator - \(.*\)$/\1/p' | head -n 1)."
    echo
    echo "Per job: \`granjet export lammps JOB --out DIR\`, then REPEATS times, alternately:"
    echo
    echo '```sh'
    echo "taskset -c $CORE target/release/granjet job JOB --out RUN     # frames, checkpoints, telemetry at the job's defaults"
    echo "cd DIR && taskset -c $CORE lmp -in in.granjet -log LOG -screen none   # no dumps"
    echo '```'
    echo
    echo "Wall time and CPU time (user + system, all threads) of the whole process (\`/usr/bin/time -f '%e %U %S'\`);"
    echo "the ratios are taken per repeat pair. On one core the two agree unless other work preempts the run."
    echo "Both engines run the same grains, contact law, target springs, time step and number"
    echo "of steps; what differs (integrator, bond dashpots, exits every 100 steps) is listed in"
    echo "the header of the exported \`in.granjet\`."
    echo
    echo "$table"
    echo
    echo "Grains at the end (granjet: remaining after exits; LAMMPS: atoms after the last"
    echo "fix evaporate), per run, and the raw times: \`$(basename "$RESULTS").csv\`."
} >"$RESULTS.md"
echo "wrote $RESULTS.md and $RESULTS.csv" >&2
