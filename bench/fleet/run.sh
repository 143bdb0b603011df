#!/bin/bash
# A fleet on one Zenoh router, inside a private network namespace with
# only loopback (run it as `unshare -n bench/fleet/run.sh OUT`): the
# registry, ROBOTS robots (each `vlp ros run`: its camera node replaying
# the corridor's frames at FPS and its locator, in namespace /robotN,
# following the registry) and a monitor of what they publish, for SECONDS.
# While they run, hazard notes are set and a re-surveyed map loaded; the
# router's, the registry's and each robot's CPU time and memory are read
# from /proc every 5 s. `bench/fleet/analyze.py OUT` prints the figures.
#
#   bench/fleet/run.sh OUT [ROBOTS=10] [SECONDS=600] [FPS=3]
#
# VLP (default target/release/vlp, built with --features ros2) and
# VLP_PYTHON (a Python with eclipse-zenoh and rosbags) name the programs.
set -eu
OUT=$1; N=${2:-10}; SECS=${3:-600}; FPS=${4:-3}
V=${VLP:-target/release/vlp}
PY=${VLP_PYTHON:-python3}
HERE=$(cd "$(dirname "$0")" && pwd)
ip link set lo up
mkdir -p "$OUT"
cd "$OUT"
R=tcp/127.0.0.1:17480
stamp() { while IFS= read -r l; do printf '%s %s\n' "$(date +%s.%N)" "$l"; done; }
# The plant as built (no installation errors: those are calibration's).
[ -d co ] || "$V" simulate corridor --ideal -o co 2> simulate.log
rm -rf state
echo "{\"robots\": $N, \"seconds\": $SECS, \"fps\": $FPS, \"frames\": $(ls co/images | wc -l)}" > run.json

"$PY" "$HERE/router.py" $R $((SECS + 60)) & router=$!
sleep 2
"$V" registry serve --state state --map co/map.toml --camera co/camera.yaml --connect $R \
    --duration $((SECS + 40)) 2> >(stamp > registry.log) & registry=$!
"$PY" "$HERE/monitor.py" $R $((SECS + 30)) > monitor.jsonl 2> monitor.log & monitor=$!
for i in $(seq 100); do "$V" registry show --connect $R > /dev/null 2>&1 && break; sleep 0.1; done
pids=()
for i in $(seq "$N"); do
    "$V" ros run --namespace /robot$i --frame-id robot${i}_camera --robot-frame robot$i/base_link --connect $R \
        --map co/map.toml --camera co/camera.yaml co/images/*.png --fps "$FPS" --loop --wait 0 \
        --registry --registry-connect $R --duration "$SECS" 2> >(stamp > robot$i.log) &
    pids+=($!)
done

sample() {
    local name=$1 pid=$2
    [ -r /proc/$pid/stat ] || return 0
    local ticks rss
    ticks=$(awk '{print $14 + $15}' /proc/$pid/stat)
    rss=$(awk '/VmRSS/ {print $2}' /proc/$pid/status)
    echo "{\"at\": $(date +%s.%N), \"who\": \"$name\", \"ticks\": $ticks, \"rss_kb\": $rss}" >> load.jsonl
}
change() {
    echo "$(date +%s.%N) $*" >> changes.log
    "$V" registry "$@" --connect $R >> changes.out 2>&1 || true
}
# A re-survey: the registry's map fetched, lamp 110 found 2 mm off in it,
# loaded back.
resurvey() {
    "$V" registry fetch --connect $R -o current.toml >> changes.out 2>&1 || true
    sed 's/^position = \[24.599999999999998, 1.2, 3.2\]/position = [24.602, 1.2, 3.2]/' current.toml > resurveyed.toml
    echo "$(date +%s.%N) load resurveyed.toml" >> changes.log
    "$V" registry load resurveyed.toml --connect $R >> changes.out 2>&1 || true
}
# The changes, at a fifth, two fifths, ... of the run.
next=1
start=$(date +%s)
while [ $(( $(date +%s) - start )) -lt "$SECS" ]; do
    el=$(( $(date +%s) - start ))
    if [ $next -le 4 ] && [ $el -ge $(( next * SECS / 5 )) ]; then
        case $next in
            1) change set-hazard --lamp 104 --note "spill by pump 2" ;;
            2) change set-hazard --lamp 104 --note "spill by pump 2, cleaned: wet floor" ;;
            3) resurvey ;;
            4) change set-hazard --lamp 104 --clear ;;
        esac
        next=$((next + 1))
    fi
    sample router $router; sample registry $registry
    for i in $(seq "$N"); do sample robot$i "${pids[$((i - 1))]}"; done
    sleep 5 || true
done
wait "${pids[@]}" || true
sample router $router; sample registry $registry
wait $registry $monitor || true
kill $router 2> /dev/null || true
wait 2> /dev/null || true
