"""Docker cannot run on these machines: check docker/ statically against the README instead.

- The Dockerfile's build and test commands are the ones the README documents for the apt path, verbatim
  (README.md).
- Every RUN step that builds, installs ROS dependencies or tests sources /opt/ros/jazzy/setup.bash first.
- docker/compose.yaml parses and has the simulator plus N agent services (N = Params().n), each agent with
  its own id, all on one network, with the discovery range for a container network and a shared IPC
  namespace (Fast DDS shared memory).
- docker/compose.sros2.yaml (SROS2, the apt path's DDS-Security) gives every service of compose.yaml its own
  enclave of the keystore that scripts/sros2_keystore.sh writes for those N nodes, with security enabled and
  enforced; the script parses (bash -n) and makes one enclave per node.
"""
import re
from pathlib import Path

import pytest

yaml = pytest.importorskip("yaml")

ROOT = Path(__file__).resolve().parents[2]
DOCKERFILE = ROOT / "docker" / "Dockerfile"
COMPOSE = ROOT / "docker" / "compose.yaml"
COMPOSE_SROS2 = ROOT / "docker" / "compose.sros2.yaml"
SROS2_SCRIPT = ROOT / "scripts" / "sros2_keystore.sh"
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


def test_the_sros2_variant_gives_every_node_its_own_enclave_enforced():
    import subprocess

    base = yaml.safe_load(COMPOSE.read_text())["services"]
    sros2 = yaml.safe_load(COMPOSE_SROS2.read_text())
    services = sros2["services"]
    nodes = [s for s in base]
    assert sorted(services) == sorted(nodes + ["keystore"])
    n = len([s for s in nodes if s.startswith("drone_")])
    assert f"scripts/sros2_keystore.sh /keystore {n}" in services["keystore"]["command"]
    volume = next(iter(sros2["volumes"]))
    assert services["keystore"]["volumes"] == [f"{volume}:/keystore"]
    enclaves = set()
    for name in nodes:
        env = services[name]["environment"]
        assert env["ROS_SECURITY_ENABLE"] == "true" and env["ROS_SECURITY_STRATEGY"] == "Enforce", name
        assert env["ROS_SECURITY_KEYSTORE"] == "/keystore", name
        assert f"{volume}:/keystore:ro" in services[name]["volumes"], name
        assert services[name]["depends_on"]["keystore"]["condition"] == "service_completed_successfully"
        enclaves.add(env["ROS_SECURITY_ENCLAVE_OVERRIDE"])
        assert env["ROS_SECURITY_ENCLAVE_OVERRIDE"] == f"/bearing_as/{name}", name
    assert len(enclaves) == len(nodes)
    script = SROS2_SCRIPT.read_text()
    assert subprocess.run(["bash", "-n", str(SROS2_SCRIPT)]).returncode == 0
    assert 'ros2 security create_keystore "$keystore"' in script
    assert "ros2 security create_enclave \"$keystore\" /bearing_as/sim" in script
    assert 'ros2 security create_enclave "$keystore" "/bearing_as/drone_$i"' in script
    assert "for ((i = 0; i < n; i++))" in script


def test_the_sros2_script_refuses_the_venv_path(tmp_path):
    """Without apt's `ros2 security` (the PyPI wheels have no DDS-Security) the script says so and exits 2."""
    import os
    import subprocess

    env = {"PATH": "/usr/bin:/bin", "HOME": str(tmp_path)}
    out = subprocess.run(["bash", str(SROS2_SCRIPT), str(tmp_path / "ks"), "3"], capture_output=True, text=True,
                         env=env, timeout=60)
    assert out.returncode == 2 and out.stderr.startswith("error: ") and out.stderr.count("\n") == 1, out.stderr
    assert not os.path.exists(tmp_path / "ks")
    bad = subprocess.run(["bash", str(SROS2_SCRIPT), str(tmp_path / "ks"), "x"], capture_output=True, text=True,
                         env=env, timeout=60)
    assert bad.returncode == 2 and "positive integer" in bad.stderr
