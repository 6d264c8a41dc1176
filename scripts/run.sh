#!/usr/bin/env bash
# `make run`: the main job, in the environment of env.sh (the Makefile sources it first).
# The ROS 2 bringup of N drones (bearing_as_sim.bringup: it picks results/run-<date>-<mode>/ and prints it);
# until it exists, the best demo that does: the offline experiment (bearing_as_sim.experiment), written to
# results/run-<timestamp>/. Extra arguments: make run RUN_ARGS="..."
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

if python3 -c "import bearing_as_sim.bringup" 2>/dev/null; then
    # the output folder is chosen here (unless given) so that the animation goes next to the results
    out="" prev=""
    for a in "$@"; do
        [[ $prev == --out ]] && out=$a
        [[ $a == --out=* ]] && out=${a#--out=}
        prev=$a
    done
    out_args=()
    [[ -n $out ]] || { out="results/run-$(date +%Y%m%d-%H%M%S)"; out_args=(--out "$out"); }
    echo "run: python3 -m bearing_as_sim.bringup ${out_args[*]} $*"
    rc=0
    python3 -m bearing_as_sim.bringup "${out_args[@]}" "$@" || rc=$?
    if [[ -f $out/trajectory.npz ]]; then
        python3 -m bearing_as_sim.animate "$out" --out "$out/run.gif" --quiet || echo "run: no run.gif" >&2
    fi
    exit $rc
fi
if python3 -c "import bearing_as_sim.experiment" 2>/dev/null; then
    out_args=()
    case " $* " in
        *" --out "*|*" --out="*) ;;
        *) out_args=(--out "results/run-$(date +%Y%m%d-%H%M%S)") ;;
    esac
    echo "run: bearing_as_sim.bringup not available yet; running the offline experiment instead"
    echo "run: python3 -m bearing_as_sim.experiment ${out_args[*]} $*"
    rc=0
    python3 -m bearing_as_sim.experiment "${out_args[@]}" "$@" || rc=$?
    [[ ${#out_args[@]} -eq 0 ]] || echo "run: results in ${out_args[1]}/"
    exit $rc
fi
echo "run: neither bearing_as_sim.bringup nor bearing_as_sim.experiment is importable (run 'make setup')" >&2
exit 1
