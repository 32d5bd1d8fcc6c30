"""The declared dependencies cover what the package imports (a static check by parsing imports).

* setup.py's ``install_requires`` is requirements.txt's runtime part (no test tools), every
  entry names an installed distribution that satisfies it, and together with what those
  distributions require they provide every third-party module ``aedist_ros`` imports (so
  ``pip install .`` in a fresh environment gives working executables);
* package.xml has a dependency (a ROS package or a rosdep key) for every third-party import of
  the package and the launch file, or names it in a comment as pip-only without a key.
"""
import ast
import importlib.metadata as md
import os
import re
import runpy
import sys
from unittest import mock

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PKG_DIR = os.path.join(ROOT, "aedist_ros")
LAUNCH = os.path.join(ROOT, "launch", "aedist_graph.launch.py")
TEST_TOOLS = {"pytest", "flake8", "colcon-common-extensions", "rosbags", "imageio"}

#: third-party module -> its package.xml dependency (ROS package or rosdep key)
ROSDEP = {
    "numpy": "python3-numpy", "scipy": "python3-scipy", "yaml": "python3-yaml",
    "matplotlib": "python3-matplotlib", "PIL": "python3-pil", "tqdm": "python3-tqdm",
    "torch": "python3-torch", "mujoco": "python3-mujoco-pip",
    "gymnasium": "python3-gymnasium-pip",
}
#: modules with no rosdep key at all (package.xml must say so in a comment)
PIP_ONLY = {"mcap", "mcap_ros2", "safetensors", "lz4", "ray"}   # lz4: a requirement of mcap


def _setup_kwargs() -> dict:
    import setuptools
    got = {}
    with mock.patch.object(setuptools, "setup", lambda **kw: got.update(kw)):
        runpy.run_path(os.path.join(ROOT, "setup.py"), run_name="__main__")
    return got


def _name(req: str) -> str:
    return re.split(r"[\[<>=!~; ]", req, maxsplit=1)[0].strip().lower().replace("_", "-")


def _optional(node, parents) -> bool:
    """An import inside ``try: ... except ImportError`` (an optional dependency)."""
    for p in parents.get(node, []):
        if isinstance(p, ast.Try) and any(
                h.type is not None and "ImportError" in ast.unparse(h.type) for h in p.handlers):
            return True
    return False


def third_party_imports(paths) -> dict:
    """Top-level third-party modules imported (not optionally) by ``paths``: module -> files."""
    std = set(sys.stdlib_module_names)
    out = {}
    for path in paths:
        tree = ast.parse(open(path, encoding="utf-8").read())
        parents = {}
        stack = [(tree, [])]
        while stack:
            node, chain = stack.pop()
            parents[node] = chain
            for child in ast.iter_child_nodes(node):
                stack.append((child, chain + [node]))
        for node in parents:
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            if _optional(node, parents):
                continue
            for name in names:
                top = name.split(".")[0]
                if top not in std and top != "aedist_ros":
                    out.setdefault(top, set()).add(os.path.relpath(path, ROOT))
    return out


def _package_files():
    for dirpath, _dirs, files in os.walk(PKG_DIR):
        for f in files:
            if f.endswith(".py"):
                yield os.path.join(dirpath, f)


def _closure(requirements) -> set:
    """Distribution names required, directly or through their own requirements."""
    from packaging.requirements import Requirement

    seen, todo = set(), [Requirement(r) for r in requirements]
    while todo:
        req = todo.pop()
        name = req.name.lower().replace("_", "-")
        key = (name, tuple(sorted(req.extras)))
        if key in seen:
            continue
        seen.add(key)
        try:
            dist = md.distribution(req.name)
        except md.PackageNotFoundError:
            continue
        for sub in dist.requires or []:
            r = Requirement(sub)
            envs = [{"extra": e} for e in req.extras] or [{"extra": ""}]
            if r.marker is None or any(r.marker.evaluate(env) for env in envs):
                todo.append(r)
    return {name for name, _ in seen}


def test_install_requires_is_the_runtime_part_of_requirements_txt():
    declared = _setup_kwargs()["install_requires"]
    lines = [ln.strip() for ln in open(os.path.join(ROOT, "requirements.txt"))
             if ln.strip() and not ln.startswith("#")]
    runtime = [r for r in declared if r != "setuptools"]
    assert runtime and runtime == lines[:len(runtime)]
    assert not {_name(r) for r in runtime} & TEST_TOOLS
    assert {_name(r) for r in lines[len(runtime):]} <= TEST_TOOLS


def test_install_requires_name_installed_distributions_that_satisfy_them():
    from packaging.requirements import Requirement

    for spec in _setup_kwargs()["install_requires"]:
        req = Requirement(spec)
        try:
            version = md.version(req.name)
        except md.PackageNotFoundError:
            pytest.fail(f"install_requires names {req.name!r}, which is not a distribution "
                        "installed here")
        assert req.specifier.contains(version, prereleases=True), (spec, version)


def test_install_requires_cover_every_third_party_import():
    provided = md.packages_distributions()
    closure = _closure(_setup_kwargs()["install_requires"])
    missing = {}
    for module, files in third_party_imports(_package_files()).items():
        dists = {d.lower().replace("_", "-") for d in provided.get(module, [])}
        if not dists & closure:
            missing[module] = sorted(files)
    assert not missing, f"imported but not installed by install_requires: {missing}"


def test_package_xml_declares_every_third_party_import():
    text = open(os.path.join(ROOT, "package.xml"), encoding="utf-8").read()
    body = re.sub(r"<!--.*?-->", "", text, flags=re.S)
    comments = " ".join(re.findall(r"<!--(.*?)-->", text, flags=re.S))
    deps = set(re.findall(r"<(?:exec_|build_|test_)?depend>([^<]+)</", body))
    imports = third_party_imports([*_package_files(), LAUNCH])
    for module in imports:
        if module in PIP_ONLY:
            assert module in comments, f"{module}: say in package.xml that it is pip-only"
            continue
        key = ROSDEP.get(module, module)   # ROS packages: the import name
        assert key in deps, f"{module} (imported by {sorted(imports[module])}) needs " \
                            f"<exec_depend>{key}</exec_depend> in package.xml"
    assert "python3-mcap" not in deps and "python3-mujoco" not in deps   # no such keys
