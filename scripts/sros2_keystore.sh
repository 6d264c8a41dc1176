#!/usr/bin/env bash
# SROS2 (DDS-Security) for the apt path: a keystore with one enclave per node of a run of N drones,
#   scripts/sros2_keystore.sh KEYSTORE N
# enclaves /bearing_as/sim and /bearing_as/drone_0 .. /bearing_as/drone_<N-1>. Then run each node with
#   ROS_SECURITY_KEYSTORE=KEYSTORE ROS_SECURITY_ENABLE=true ROS_SECURITY_STRATEGY=Enforce
#   ... --ros-args --enclave /bearing_as/drone_<i>        (or ROS_SECURITY_ENCLAVE_OVERRIDE=/bearing_as/drone_<i>)
# and a participant without a certificate of this keystore's CA cannot join the domain (docs/ros.md, "SROS2").
# Needs apt's ROS 2 Jazzy sourced (the `ros2 security` verbs of sros2, and a Fast DDS built with security):
# the PyPI wheels of the venv path have DDS-Security compiled out, so this script refuses to run there.
set -euo pipefail
keystore=${1:?usage: scripts/sros2_keystore.sh KEYSTORE N}
n=${2:?usage: scripts/sros2_keystore.sh KEYSTORE N}
[[ $n =~ ^[1-9][0-9]*$ ]] || { echo "error: N must be a positive integer, got '$n'" >&2; exit 2; }
if ! ros2 security --help >/dev/null 2>&1; then
    echo "error: 'ros2 security' not found: source apt's ROS 2 Jazzy (/opt/ros/jazzy/setup.bash) with sros2" >&2
    exit 2
fi
ros2 security create_keystore "$keystore"
ros2 security create_enclave "$keystore" /bearing_as/sim
for ((i = 0; i < n; i++)); do
    ros2 security create_enclave "$keystore" "/bearing_as/drone_$i"
done
# the private keys of the enclaves are for their own node only
find "$keystore" -name key.pem -exec chmod 600 {} +
echo "sros2 keystore $keystore: enclaves /bearing_as/sim, /bearing_as/drone_0 .. /bearing_as/drone_$((n - 1))"
echo "run each node with ROS_SECURITY_KEYSTORE=$keystore ROS_SECURITY_ENABLE=true ROS_SECURITY_STRATEGY=Enforce"
echo "and --ros-args --enclave /bearing_as/<sim|drone_i>"
