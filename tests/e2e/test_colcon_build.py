"""colcon builds the workspace from the venv and installs each package's executables to lib/<pkg>."""
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
EXPECTED = {"quad_model": ["bebop_batch_sim"], "flight_ros": ["flight_container"], "quad_sim": ["plant", "mock_optitrack"],
            "state_estimator": ["ekf_node", "moment_estimator"], "gcnet_controller": ["gcnet_controller"],
            "dfbc_indi": ["dfbc_indi"], "flight_bringup": ["recorder", "replay", "flight-run"],
            "flight_analysis": ["flight-analysis"], "gcnet_training": ["gcnet-dataset", "gcnet-train"]}


def test_colcon_build_installs_executables(tmp_path):
    colcon = Path(sys.executable).parent / "colcon"
    r = subprocess.run([colcon, "--log-base", tmp_path / "log", "build", "--build-base", tmp_path / "build",
                        "--install-base", tmp_path / "install", "--base-paths", ROOT / "ros2_ws" / "src"],
                       cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    for pkg, exes in EXPECTED.items():
        for exe in exes:
            assert (tmp_path / "install" / pkg / "lib" / pkg / exe).is_file(), f"{pkg}/{exe} not installed"
        assert (tmp_path / "install" / pkg / "share" / pkg / "package.xml").is_file()
    assert (tmp_path / "install" / "quad_model" / "share" / "quad_model" / "config" / "bebop.yaml").is_file()
