"""package.xml, setup.py, requirements and the code's imports agree."""

from __future__ import annotations

import ast
import os
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PKG_XML = REPO / "package.xml"

#: top-level import name -> (rosdep key in package.xml, or None for a pip-only dependency that
#: has no rosdep key (docs/rosdep_keys.yaml); pip distribution in requirements.txt)
IMPORT_TO_DEP = {
    "numpy": ("python3-numpy", "numpy"),
    "scipy": ("python3-scipy", "scipy"),
    "yaml": ("python3-yaml", "PyYAML"),
    "rclpy": ("rclpy", "ros-jazzy-rclpy"),
    "rcl_interfaces": ("rcl_interfaces", "ros-jazzy-rclpy"),   # rclpy's own dependency
    "std_msgs": ("std_msgs", "ros-jazzy-std-msgs"),
    "geometry_msgs": ("geometry_msgs", "ros-jazzy-geometry-msgs"),
    "diagnostic_msgs": ("diagnostic_msgs", "ros-jazzy-diagnostic-msgs"),
    "rosgraph_msgs": ("rosgraph_msgs", "ros-jazzy-rosgraph-msgs"),
    "visualization_msgs": ("visualization_msgs", "ros-jazzy-visualization-msgs"),
    # no wheel: built by scripts/setup_env.sh (interfaces/tf2_msgs) unless the system has it
    "tf2_msgs": ("tf2_msgs", None),
    "builtin_interfaces": ("builtin_interfaces", "ros-jazzy-builtin-interfaces"),
    "ezc3d": (None, "ezc3d"),
    "rosbags": (None, "rosbags"),
    "mcap": (None, "mcap"),
    "mcap_ros2": (None, "mcap-ros2-support"),
    "rerun": (None, "rerun-sdk"),
    "pyarrow": (None, "pyarrow"),
    "matplotlib": ("python3-matplotlib", "matplotlib"),
    "dask": (None, "dask"),
    "distributed": (None, "distributed"),
    "pinocchio": ("pinocchio", "pin"),
    "numba": (None, "numba"),        # optional: core/_jit.py (no noble rosdep key)
}


def _xml():
    return ET.parse(PKG_XML).getroot()


def _setup_py(*flags: str) -> list[str]:
    out = subprocess.run([sys.executable, "setup.py", *flags], cwd=REPO, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    return out.stdout.split()


def test_package_xml_is_format_3_with_name_version_and_valid_maintainer():
    root = _xml()
    assert root.tag == "package" and root.get("format") == "3"
    assert root.findtext("name") == "loadcarriage_ros"
    assert re.fullmatch(r"\d+\.\d+\.\d+", root.findtext("version"))
    email = root.find("maintainer").get("email")
    assert re.fullmatch(r"[\w.+-]+@[\w-]+(\.[\w-]+)*\.[a-z]{2,}", email), email
    assert root.findtext("member_of_group") == "rosidl_interface_packages"
    assert root.find("export").findtext("build_type") == "ament_cmake"
    buildtools = {e.text for e in root.findall("buildtool_depend")}
    assert {"ament_cmake", "ament_cmake_python", "rosidl_default_generators"} <= buildtools


def test_package_xml_parses_with_catkin_pkg():
    """The parser colcon and rosdep use accepts it (catches e.g. a rejected e-mail)."""
    catkin_pkg = pytest.importorskip("catkin_pkg.package")
    pkg = catkin_pkg.parse_package(str(PKG_XML))
    pkg.validate()
    assert pkg.name == "loadcarriage_ros"


def test_setup_py_and_package_xml_agree_on_name_and_version():
    import loadcarriage_ros

    name, version = _setup_py("--name", "--version")[-2:]
    root = _xml()
    assert name == root.findtext("name") == "loadcarriage_ros"
    assert version == root.findtext("version") == loadcarriage_ros.__version__


def test_console_entry_point_declared():
    text = (REPO / "setup.py").read_text(encoding="utf-8")
    assert '"loadcarriage = loadcarriage_ros.cli:main"' in text


def _third_party_imports() -> dict[str, list[str]]:
    """Top-level names imported anywhere in loadcarriage_ros/ (stdlib and own package excluded),
    with the files importing them."""
    found: dict[str, list[str]] = {}
    for path in sorted((REPO / "loadcarriage_ros").rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                top = name.split(".")[0]
                if top in sys.stdlib_module_names or top in ("loadcarriage_ros", "__future__"):
                    continue
                found.setdefault(top, []).append(str(path.relative_to(REPO)))
    return found


def test_every_imported_package_is_a_runtime_dependency():
    root = _xml()
    runtime = {e.text for tag in ("exec_depend", "depend") for e in root.findall(tag)}
    imports = _third_party_imports()
    unknown = {k: v for k, v in imports.items() if k not in IMPORT_TO_DEP}
    assert not unknown, (f"imports with no known dependency key (add them to IMPORT_TO_DEP and "
                         f"package.xml): {unknown}")
    missing = {k: IMPORT_TO_DEP[k][0] for k in imports
               if IMPORT_TO_DEP[k][0] is not None and IMPORT_TO_DEP[k][0] not in runtime}
    assert not missing, f"package.xml lacks <exec_depend> for imports: {missing}"
    pip_only = _keys()["pip_only"]
    undocumented = [k for k in imports if IMPORT_TO_DEP[k][0] is None and k not in pip_only]
    assert not undocumented, f"pip-only imports not listed in docs/rosdep_keys.yaml: {undocumented}"


def _keys() -> dict:
    import yaml
    return yaml.safe_load((REPO / "docs" / "rosdep_keys.yaml").read_text(encoding="utf-8"))


def test_package_xml_uses_only_keys_that_exist_in_rosdistro():
    """Every dependency key of package.xml is a rosdep key of rosdistro's rosdep files or a ROS
    package of Jazzy, as recorded (with its source) in docs/rosdep_keys.yaml; pip-only packages
    are named in a package.xml comment instead of as keys rosdep cannot resolve."""
    keys = _keys()
    assert "rosdistro" in keys["source_rosdep"] and re.search(r"[0-9a-f]{40}", keys["source_rosdep"])
    known = set(keys["rosdep_keys"]) | set(keys["ros_packages"])
    root = _xml()
    used = {e.text for tag in ("depend", "exec_depend", "build_depend", "buildtool_depend",
                               "test_depend", "build_export_depend") for e in root.findall(tag)}
    unknown = sorted(used - known)
    assert not unknown, f"package.xml keys not found in rosdistro (docs/rosdep_keys.yaml): {unknown}"
    text = PKG_XML.read_text(encoding="utf-8")
    for dist in keys["pip_only"].values():
        assert dist in text, f"pip-only dependency {dist} not documented in package.xml"


def test_every_imported_package_is_pinned_in_requirements():
    pins = {}
    for line in (REPO / "requirements.txt").read_text(encoding="utf-8").splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            name, _, version = line.partition("==")
            assert version, f"requirements.txt: {line!r} is not pinned with =="
            pins[re.sub(r"\[.*\]", "", name).lower()] = version
    missing = [IMPORT_TO_DEP[k][1] for k in _third_party_imports()
               if IMPORT_TO_DEP.get(k, (None, k))[1] is not None
               and IMPORT_TO_DEP.get(k, (None, k))[1].lower() not in pins]
    assert not missing, f"requirements.txt lacks pins for {missing}"


def test_message_build_dependencies_declared():
    """Every package a .msg refers to is a build and run dependency (CMakeLists uses them)."""
    root = _xml()
    deps = {e.text for e in root.findall("depend")}
    used = set()
    for path in (REPO / "msg").glob("*.msg"):
        for line in path.read_text(encoding="utf-8").splitlines():
            m = re.match(r"\s*([a-z_]+)/\w+", line)
            if m:
                used.add(m.group(1))
    assert used and used <= deps, f"msg/ uses {sorted(used)}, package.xml <depend>s {sorted(deps)}"
    cmake = (REPO / "CMakeLists.txt").read_text(encoding="utf-8")
    for pkg in used:
        assert f"find_package({pkg} REQUIRED)" in cmake


def _node_names() -> tuple[str, ...]:
    """The graph's node roles, from the node table (io/topics.py, rclpy-free) that graph.py's
    NODE_NAMES is."""
    from loadcarriage_ros.io.topics import ROLES
    text = (REPO / "loadcarriage_ros" / "ros" / "graph.py").read_text(encoding="utf-8")
    assert "NODE_NAMES = topics.ROLES" in text
    return tuple(ROLES)


def test_one_executable_per_node_in_setup_py_cmake_and_node_main():
    roles = _node_names()
    text = (REPO / "setup.py").read_text(encoding="utf-8")
    m = re.search(r"NODE_ROLES = \(([^)]*)\)", text)
    assert m and tuple(ast.literal_eval("(" + m.group(1) + ")")) == roles
    assert 'f"{role}_node = loadcarriage_ros.ros.node_main:{role}_node"' in text
    cmake = (REPO / "CMakeLists.txt").read_text(encoding="utf-8")
    m = re.search(r"foreach\(_role ([a-z_ ]+)\)", cmake)
    assert m and tuple(m.group(1).split()) == roles
    assert 'RENAME "${_role}_node"' in cmake
    node_main = (REPO / "loadcarriage_ros" / "ros" / "node_main.py").read_text(encoding="utf-8")
    for role in roles:
        assert re.search(rf'^{role}_node = _entry\("{role}"\)$', node_main, re.MULTILINE), role
    assert os.access(REPO / "scripts" / "loadcarriage_node", os.X_OK)


class _Recorder:
    """Stand-ins for the launch / launch_ros classes the launch file uses (no launch wheel
    here): they record what the file builds."""

    def __init__(self, kind, *args, **kwargs):
        self.kind, self.args, self.kwargs = kind, args, kwargs


def _run_launch_file(configs: dict):
    import types
    mods = {}
    for name in ("launch", "launch.actions", "launch_ros", "launch_ros.actions"):
        mods[name] = types.ModuleType(name)
    mods["launch"].LaunchDescription = lambda entities: _Recorder("LaunchDescription", entities)
    mods["launch.actions"].DeclareLaunchArgument = \
        lambda name, **kw: _Recorder("DeclareLaunchArgument", name, **kw)
    mods["launch.actions"].OpaqueFunction = lambda function: _Recorder("OpaqueFunction",
                                                                      function=function)
    mods["launch_ros.actions"].Node = lambda **kw: _Recorder("Node", **kw)
    saved = {k: sys.modules.get(k) for k in mods}
    sys.modules.update(mods)
    try:
        ns: dict = {}
        path = REPO / "launch" / "loadcarriage.launch.py"
        exec(compile(path.read_text(encoding="utf-8"), str(path), "exec"), ns)
        ld = ns["generate_launch_description"]()
        ctx = types.SimpleNamespace(launch_configurations=dict(configs))
        opaque = [e for e in ld.args[0] if e.kind == "OpaqueFunction"]
        args = [e.args[0] for e in ld.args[0] if e.kind == "DeclareLaunchArgument"]
        nodes = [n for f in opaque for n in f.kwargs["function"](ctx)]
        return args, nodes
    finally:
        for k, v in saved.items():
            if v is None:
                sys.modules.pop(k, None)
            else:
                sys.modules[k] = v


def test_launch_file_parses_and_starts_only_installed_executables(tmp_path):
    """The launch file cannot run here (no launch / launch_ros wheels): it is executed against
    stand-ins that record its actions. It declares its arguments, names only executables that
    CMakeLists.txt installs, and hands every node the namespace, the graph.* parameters and the
    params file."""
    path = REPO / "launch" / "loadcarriage.launch.py"
    ast.parse(path.read_text(encoding="utf-8"))
    params = tmp_path / "p.yaml"
    params.write_text("/**:\n  ros__parameters:\n    end_timeout: 5.0\n")
    args, nodes = _run_launch_file({"bag": str(REPO / "bags" / "gait2354_walk1"),
                                    "output": str(tmp_path), "namespace": "/subject3",
                                    "params_file": str(params), "pack_mass": "20.0"})
    assert {"bag", "live", "output", "namespace", "params_file", "rerun", "tf"} <= set(args)
    installed = {f"{r}_node" for r in _node_names()}
    exes = [n.kwargs["executable"] for n in nodes]
    assert set(exes) <= installed and "source_node" in exes and "rerun_node" not in exes
    assert len(exes) == len(installed) - 1          # everything but the Rerun node by default
    for n in nodes:
        kw = n.kwargs
        assert kw["package"] == "loadcarriage_ros" and kw["namespace"] == "/subject3"
        graph, pfile = kw["parameters"]
        assert graph["graph.pack_mass"] == 20.0 and Path(graph["graph.bag"]).is_dir()
        assert Path(pfile).is_file()
        assert kw["name"] + "_node" == kw["executable"]
    # the graph.* names are the ones the standalone node reads
    from loadcarriage_ros.ros.node_main import GRAPH_PARAMS
    assert {k.split(".", 1)[1] for k in nodes[0].kwargs["parameters"][0]} <= set(GRAPH_PARAMS)
    _, unloaded = _run_launch_file({"bag": "b", "output": "o", "pack": "false", "tf": "false",
                                    "rerun": "true"})
    names = {n.kwargs["name"] for n in unloaded}
    assert "pack" not in names and "viz" not in names and "rerun" in names
