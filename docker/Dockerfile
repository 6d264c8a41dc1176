# bearing-as on the official ROS 2 Jazzy image (Ubuntu 24.04): the apt path of the README, step by step.
#   docker build -f docker/Dockerfile -t bearing-as .        (from the repository root)
# Building the image runs the whole test suite (`make test`); docker/compose.yaml runs the system.
FROM ros:jazzy

SHELL ["/bin/bash", "-c"]
ENV DEBIAN_FRONTEND=noninteractive \
    ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST \
    ROS_LOG_DIR=/tmp/ros_log \
    MPLCONFIGDIR=/tmp/matplotlib

# make + the Python libraries from apt (Ubuntu's Python refuses pip installs, PEP 668; apt's ROS is built
# against apt's numpy 1.26). The same keys are declared in package.xml, so rosdep installs them too.
RUN apt-get update && apt-get install -y --no-install-recommends make python3-numpy python3-scipy \
        python3-matplotlib python3-yaml python3-tqdm python3-nacl python3-pytest python3-pytest-timeout \
    && rm -rf /var/lib/apt/lists/*

WORKDIR /ws
COPY . /ws
# (docker/Dockerfile.dockerignore keeps local build state out of the context; this covers older builders.)
RUN rm -rf .venv .setup .cache ros_ws/build ros_ws/install ros_ws/log

# Dependencies declared in the packages' package.xml files.
RUN . /opt/ros/jazzy/setup.bash && apt-get update && rosdep update && \
    rosdep install --from-paths ros_ws/src --ignore-src -y && \
    rm -rf /var/lib/apt/lists/*

# Build the workspace (what `make setup` does on the apt path).
RUN . /opt/ros/jazzy/setup.bash && cd ros_ws && colcon build --symlink-install

# The whole test suite, as CI runs it.
RUN . /opt/ros/jazzy/setup.bash && make test

# Containers start with ROS and the workspace overlay sourced.
RUN echo '. /opt/ros/jazzy/setup.bash && . /ws/ros_ws/install/setup.bash' >> /root/.bashrc
CMD ["bash", "-c", ". /opt/ros/jazzy/setup.bash && . ros_ws/install/setup.bash && exec bash"]
