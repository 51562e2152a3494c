"""colcon builds the workspace from the venv and installs each package's executables to lib/<pkg>."""
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
EXPECTED = {"quad_model": ["bebop_batch_sim"], "flight_ros": ["flight_container"], "quad_sim": ["plant", "mock_optitrack"],
            "state_estimator": ["ekf_node", "moment_estimator"], "gcnet_controller": ["gcnet_controller"],
            "dfbc_indi": ["dfbc_indi"], "flight_bringup": ["recorder", "replay", "flight-run"],
            "flight_analysis": ["flight-analysis"], "gcnet_training": ["gcnet-dataset", "gcnet-train"],
            "flight_campaigns": ["flight-experiment", "flight-reliability", "flight-robustness"]}


def test_colcon_build_installs_executables(tmp_path, monkeypatch):
    colcon = Path(sys.executable).parent / "colcon"
    r = subprocess.run([colcon, "--log-base", tmp_path / "log", "build", "--build-base", tmp_path / "build",
                        "--install-base", tmp_path / "install", "--base-paths", ROOT / "ros2_ws" / "src"],
                       cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    for pkg, exes in EXPECTED.items():
        for exe in exes:
            assert (tmp_path / "install" / pkg / "lib" / pkg / exe).is_file(), f"{pkg}/{exe} not installed"
        assert (tmp_path / "install" / pkg / "share" / pkg / "package.xml").is_file()
    assert (tmp_path / "install" / "quad_model" / "share" / "quad_model" / "config" / "vehicles" / "bebop.yaml").is_file()

    # `ros2 run <pkg> <exe>` on a full install: the package prefix from the ament index, then the
    # executable in <prefix>/lib/<pkg>/ (ros2run's lookup); each answers --help and exits 0
    import os

    from ament_index_python.packages import get_package_prefix

    monkeypatch.setenv("AMENT_PREFIX_PATH", os.pathsep.join(str(tmp_path / "install" / pkg) for pkg in EXPECTED))
    for pkg, exe in NODES:
        path = Path(get_package_prefix(pkg)) / "lib" / pkg / exe
        assert path.is_file() and os.access(path, os.X_OK), path
        h = subprocess.run([path, "--help"], capture_output=True, text=True, timeout=60, cwd=tmp_path)
        assert h.returncode == 0 and "usage" in h.stdout, (pkg, exe, h.stdout[-500:], h.stderr[-500:])
        if exe != "flight_container":
            assert "parameters" in h.stdout and "--ros-args" in h.stdout, (pkg, exe)
    assert not (tmp_path / "bags").exists()   # --help has no side effects (the recorder made no bag)


NODES = [("quad_sim", "plant"), ("quad_sim", "mock_optitrack"), ("state_estimator", "ekf_node"),
         ("state_estimator", "moment_estimator"), ("gcnet_controller", "gcnet_controller"),
         ("dfbc_indi", "dfbc_indi"), ("flight_bringup", "recorder"), ("flight_bringup", "replay"),
         ("flight_ros", "flight_container")]
