"""Importing the core must not import rclpy (it runs in plain Python and in the agents)."""
import os
import subprocess
import sys


def test_core_does_not_import_rclpy():
    code = ("import sys, bearing_as_agent.core as c\n"
            "from bearing_as_agent.core import graphs, bearings, observer, gramian, active_sensing, qp_clf, "
            "cbf, metrics, params, scenario\n"
            "bad = [m for m in sys.modules if m.split('.')[0] in ('rclpy', 'rosidl_runtime_py')]\n"
            "print(bad); sys.exit(1 if bad else 0)\n")
    r = subprocess.run([sys.executable, "-c", code], env=dict(os.environ), capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
