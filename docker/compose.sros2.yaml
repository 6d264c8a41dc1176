# SROS2 variant of docker/compose.yaml (the apt path's DDS-Security; docs/ros.md, "SROS2"): every node joins
# the domain with its own enclave of one keystore, authenticated and encrypted, and a participant without a
# certificate of the keystore's CA cannot join. From the repository root:
#   docker compose -f docker/compose.yaml -f docker/compose.sros2.yaml up --build --abort-on-container-exit
# The `keystore` service writes the keystore (scripts/sros2_keystore.sh) into a volume once; each node mounts
# it read-only and selects its enclave with ROS_SECURITY_ENCLAVE_OVERRIDE (no change to the commands of
# compose.yaml). All containers of one host see the whole volume: on several hosts, give each host only its
# own enclave's directory and the keystore's public certificates (docs/ros.md).
# Checked as text only (tests/unit/test_docker_files.py): Docker does not run on the development machines, and
# the PyPI Fast DDS of the venv path has no DDS-Security.

services:
  keystore:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: bearing-as:jazzy
    volumes:
    - sros2_keystore:/keystore
    command: bash -c ". /opt/ros/jazzy/setup.bash && test -f /keystore/enclaves/bearing_as/sim/key.pem || bash scripts/sros2_keystore.sh /keystore 7"
  sim:
    depends_on:
      keystore:
        condition: service_completed_successfully
    volumes:
    - sros2_keystore:/keystore:ro
    environment:
      ROS_SECURITY_KEYSTORE: /keystore
      ROS_SECURITY_ENABLE: 'true'
      ROS_SECURITY_STRATEGY: Enforce
      ROS_SECURITY_ENCLAVE_OVERRIDE: /bearing_as/sim
  drone_0:
    depends_on:
      keystore:
        condition: service_completed_successfully
    volumes:
    - sros2_keystore:/keystore:ro
    environment:
      ROS_SECURITY_KEYSTORE: /keystore
      ROS_SECURITY_ENABLE: 'true'
      ROS_SECURITY_STRATEGY: Enforce
      ROS_SECURITY_ENCLAVE_OVERRIDE: /bearing_as/drone_0
  drone_1:
    depends_on:
      keystore:
        condition: service_completed_successfully
    volumes:
    - sros2_keystore:/keystore:ro
    environment:
      ROS_SECURITY_KEYSTORE: /keystore
      ROS_SECURITY_ENABLE: 'true'
      ROS_SECURITY_STRATEGY: Enforce
      ROS_SECURITY_ENCLAVE_OVERRIDE: /bearing_as/drone_1
  drone_2:
    depends_on:
      keystore:
        condition: service_completed_successfully
    volumes:
    - sros2_keystore:/keystore:ro
    environment:
      ROS_SECURITY_KEYSTORE: /keystore
      ROS_SECURITY_ENABLE: 'true'
      ROS_SECURITY_STRATEGY: Enforce
      ROS_SECURITY_ENCLAVE_OVERRIDE: /bearing_as/drone_2
  drone_3:
    depends_on:
      keystore:
        condition: service_completed_successfully
    volumes:
    - sros2_keystore:/keystore:ro
    environment:
      ROS_SECURITY_KEYSTORE: /keystore
      ROS_SECURITY_ENABLE: 'true'
      ROS_SECURITY_STRATEGY: Enforce
      ROS_SECURITY_ENCLAVE_OVERRIDE: /bearing_as/drone_3
  drone_4:
    depends_on:
      keystore:
        condition: service_completed_successfully
    volumes:
    - sros2_keystore:/keystore:ro
    environment:
      ROS_SECURITY_KEYSTORE: /keystore
      ROS_SECURITY_ENABLE: 'true'
      ROS_SECURITY_STRATEGY: Enforce
      ROS_SECURITY_ENCLAVE_OVERRIDE: /bearing_as/drone_4
  drone_5:
    depends_on:
      keystore:
        condition: service_completed_successfully
    volumes:
    - sros2_keystore:/keystore:ro
    environment:
      ROS_SECURITY_KEYSTORE: /keystore
      ROS_SECURITY_ENABLE: 'true'
      ROS_SECURITY_STRATEGY: Enforce
      ROS_SECURITY_ENCLAVE_OVERRIDE: /bearing_as/drone_5
  drone_6:
    depends_on:
      keystore:
        condition: service_completed_successfully
    volumes:
    - sros2_keystore:/keystore:ro
    environment:
      ROS_SECURITY_KEYSTORE: /keystore
      ROS_SECURITY_ENABLE: 'true'
      ROS_SECURITY_STRATEGY: Enforce
      ROS_SECURITY_ENCLAVE_OVERRIDE: /bearing_as/drone_6
volumes:
  sros2_keystore: {}
