#!/usr/bin/env bash
# `make run`: the main job, in the environment of env.sh (the Makefile sources it first).
# The ROS 2 bringup of N drones (bearing_as_sim.bringup) once it exists; until then the best demo that does:
# the offline experiment (bearing_as_sim.experiment). Results go to results/run-<timestamp>/ unless the
# arguments name --out. Extra arguments: make run RUN_ARGS="..."
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

out_args=()
case " $* " in
    *" --out "*|*" --out="*) ;;
    *) out_args=(--out "results/run-$(date +%Y%m%d-%H%M%S)") ;;
esac

for mod in bearing_as_sim.bringup bearing_as_sim.experiment; do
    if python -c "import $mod" 2>/dev/null; then
        [[ $mod == bearing_as_sim.bringup ]] || echo "run: bearing_as_sim.bringup not available yet; running $mod instead"
        echo "run: python -m $mod ${out_args[*]} $*"
        rc=0
        python -m "$mod" "${out_args[@]}" "$@" || rc=$?
        [[ ${#out_args[@]} -eq 0 ]] || echo "run: results in ${out_args[1]}/"
        exit $rc
    fi
done
echo "run: neither bearing_as_sim.bringup nor bearing_as_sim.experiment is importable (run 'make setup')" >&2
exit 1
