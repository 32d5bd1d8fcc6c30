"""ament_python package definition for aedist_ros (colcon build and pip install)."""
import os
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "aedist_ros"
HERE = os.path.dirname(os.path.abspath(__file__))
#: the line of requirements.txt after which only test and tooling requirements follow
TEST_TOOLS_MARKER = "# tests and tooling"


def runtime_requirements(path=os.path.join(HERE, "requirements.txt")):
    """The runtime requirements: requirements.txt up to its test/tooling section (one source:
    ``pip install -r requirements.txt`` and ``pip install .`` get the same runtime set)."""
    out = []
    with open(path, encoding="utf-8") as f:
        for line in f:
            line = line.strip()
            if line.startswith(TEST_TOOLS_MARKER):
                break
            if line and not line.startswith("#"):
                out.append(line)
    return out


def tree(top):
    """data_files entries installing every file under ``top`` into share/aedist_ros/top."""
    entries = {}
    for path in glob(os.path.join(top, "**", "*"), recursive=True):
        if os.path.isfile(path):
            dest = os.path.join("share", PACKAGE, os.path.dirname(path))
            entries.setdefault(dest, []).append(path)
    return sorted(entries.items())


CONSOLE_SCRIPTS = [
    # ROS 2 nodes (ros2 run aedist_ros <name>)
    "sim_node = aedist_ros.nodes.sim_node:main",
    "policy_node = aedist_ros.nodes.policy_node:main",
    "aedist_node = aedist_ros.nodes.aedist_node:main",
    "recorder_node = aedist_ros.nodes.recorder_node:main",
    "bringup = aedist_ros.nodes.bringup:main",
    "replay_bag = aedist_ros.nodes.replay_bag:main",
    "watch_scores = aedist_ros.nodes.watch_scores:main",
    # offline tools (no running graph needed)
    "score_bag = aedist_ros.tools.score_bag:main",
    "reindex_bag = aedist_ros.bag.recover:main",
    "bag_info = aedist_ros.bag.reader:main",
    "train_maml = aedist_ros.learn.train:main",
    "adapt_maml = aedist_ros.learn.adapt:main",
    "train_experts = aedist_ros.learn.experts:main",
    "evaluate_policy = aedist_ros.learn.evaluate:main",
    "aedist_score = aedist_ros.metric.cli:main",
    "aedist_sanity = aedist_ros.experiments.sanity:main",
    "reproduce = aedist_ros.experiments.reproduce:main",
    "study = aedist_ros.experiments.study.cli:main",
    "tensegrity_demo = aedist_ros.sim.gait:main",
    "render_tensegrity = aedist_ros.sim.render_gait:main",
    "main_job = aedist_ros.tools.main_job:main",
]

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*", "benchmarks"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        *tree("mjcf"),
        *tree("params"),
        *tree("launch"),
    ],
    install_requires=["setuptools", *runtime_requirements()],
    zip_safe=True,
    maintainer="aedist_ros maintainers",
    maintainer_email="maintainers@aedist-ros.invalid",
    description="AEDist transferability metrics, MAML and a MuJoCo tensegrity as a ROS 2 graph",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={"console_scripts": CONSOLE_SCRIPTS},
)
