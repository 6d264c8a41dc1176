"""Docker cannot run on these machines: check docker/ statically against the README instead.

- The Dockerfile's build and test commands are the ones the README documents for the apt path, verbatim
  (README.md).
- Every RUN step that builds, installs ROS dependencies or tests sources /opt/ros/jazzy/setup.bash first.
- docker/compose.yaml parses and has the simulator plus N agent services (N = Params().n), each agent with
  its own id, all on one network, with the discovery range for a container network and a shared IPC
  namespace (Fast DDS shared memory).
"""
import re
from pathlib import Path

import pytest

yaml = pytest.importorskip("yaml")

ROOT = Path(__file__).resolve().parents[2]
DOCKERFILE = ROOT / "docker" / "Dockerfile"
COMPOSE = ROOT / "docker" / "compose.yaml"
SOURCE_ROS = ". /opt/ros/jazzy/setup.bash"
# Fragments of a RUN step that are the workspace's build/test commands (apt-get lines are image plumbing).
DOCUMENTED_PREFIXES = ("rosdep install", "cd ros_ws", "colcon build", "make ", SOURCE_ROS)


def readme_path() -> Path:
    return ROOT / "README.md"


def run_steps(text: str) -> list[str]:
    """The RUN instructions of a Dockerfile, continuation lines joined."""
    joined = re.sub(r"\\\n", " ", text)
    return [re.sub(r"\s+", " ", line[4:]).strip() for line in joined.splitlines() if line.startswith("RUN ")]


def fragments(command: str) -> list[str]:
    return [part.strip() for part in command.split("&&") if part.strip()]


def readme_commands(text: str) -> set[str]:
    """Every `&&`-separated command of the README's shell code blocks, comments stripped."""
    commands = set()
    for block in re.findall(r"```(?:bash|sh|console)?\n(.*?)```", text, flags=re.S):
        for line in block.splitlines():
            line = line.split(" #", 1)[0].strip()
            if line and not line.startswith("#"):
                commands.update(fragments(line.lstrip("$ ")))
    return commands


def test_dockerfile_uses_the_official_jazzy_image():
    froms = [line.split()[1] for line in DOCKERFILE.read_text().splitlines() if line.startswith("FROM ")]
    assert froms == ["ros:jazzy"]


def test_dockerfile_commands_are_the_documented_ones():
    documented = readme_commands(readme_path().read_text())
    steps = run_steps(DOCKERFILE.read_text())
    used = [f for step in steps for f in fragments(step) if f.startswith(DOCUMENTED_PREFIXES)]
    assert "colcon build --symlink-install" in used and "make test" in used, used
    missing = [f for f in used if f not in documented]
    assert not missing, (f"Dockerfile commands not documented verbatim in {readme_path().name}: {missing} "
                         "(README.md must contain the apt/Docker commands the Dockerfile runs)")


def test_every_ros_step_sources_ros_first():
    for step in run_steps(DOCKERFILE.read_text()):
        parts = fragments(step)
        if any(p.startswith(("rosdep ", "colcon ", "make ")) for p in parts):
            assert parts[0] == SOURCE_ROS, f"RUN step does not source ROS first: {step}"


def test_compose_names_the_simulator_and_n_agents():
    from bearing_as_agent.core.params import Params

    n = Params().n
    compose = yaml.safe_load(COMPOSE.read_text())
    services = compose["services"]
    agents = sorted((s for s in services if s.startswith("drone_")), key=lambda s: int(s.split("_")[1]))
    assert agents == [f"drone_{i}" for i in range(n)]
    assert "sim" in services and "sim_node" in services["sim"]["command"]
    assert len(compose["networks"]) == 1
    for name, svc in services.items():
        assert svc["ipc"] == "host", name
        assert svc["environment"]["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET", name
        assert svc["networks"] == list(compose["networks"]), name
    for i, name in enumerate(agents):
        cmd = services[name]["command"]
        assert "agent_node" in cmd and f"-p id:={i} " in cmd and f"-p n:={n} " in cmd, cmd
    assert f"-p n:={n} " in services["sim"]["command"]
    domains = {svc["environment"]["ROS_DOMAIN_ID"] for svc in services.values()}
    assert len(domains) == 1, domains
