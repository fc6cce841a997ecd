"""Exports read back by the library that consumes each format (csv, NumPy, MuJoCo, json) and
compared with the trajectory file as plain h5py reads it (not with roloma's reader)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import h5py
import numpy as np
import pinocchio as pin
import pytest

from roloma.__main__ import main
from roloma.exports import ExportError, default_path, export_file
from roloma.mrp import matrix_to_mrp
from roloma.sim.testing import slow_joint_trajectory
from roloma.trajectory import save_trajectory

RATE_HZ = 20.0


@pytest.fixture(scope="module")
def h5_file(robots, tmp_path_factory) -> Path:
    """A short trajectory with a tilted, yawed and moving base (so frame conventions show)."""
    robot = robots["anymal_kinova"]
    traj = slow_joint_trajectory(robot, duration_s=0.5, rate_hz=RATE_HZ)
    rot = pin.rpy.rpyToMatrix(0.05, -0.03, 0.7)
    traj.q[:, 3:6] = matrix_to_mrp(rot)
    traj.v[:, 0:3] = [0.1, -0.05, 0.02]
    traj.v[:, 3:6] = [0.0, 0.01, 0.03]
    traj.hand_force[:] = [1.0, 2.0, -3.0]
    traj.extras = {"suf/hand/rho": np.linspace(1.0, 2.0, traj.n_knots)}
    traj.friction_margin, traj.reach_margin = 0.2, 0.1  # recorded as planned, carried by the exports
    return save_trajectory(traj, tmp_path_factory.mktemp("export") / "traj.h5")


@pytest.fixture(scope="module")
def raw(h5_file: Path) -> dict:
    with h5py.File(h5_file) as f:
        out = {k: f[k][()] for k in ("t", "q", "v", "tau", "contact_forces", "hand_force",
                                     "contact_schedule", "suf/hand/rho")}
        out["joint_names"] = [s.decode() for s in f["joint_names"][()]]
        out["foot_frames"] = [s.decode() for s in f["foot_frames"][()]]
        out["hand_frame"] = f["hand_frame"][()].decode()
    return out


def test_csv_round_trip(h5_file: Path, raw: dict, tmp_path: Path) -> None:
    out = export_file(h5_file, "csv", tmp_path / "t.csv")
    with out.open(newline="") as fh:
        rows = list(csv.reader(fh))
    header, body = rows[0], rows[1:]
    assert header[0] == "t [s]" and f"q/{raw['joint_names'][0]} [rad]" in header
    assert f"tau/{raw['joint_names'][0]} [N m]" in header
    assert f"f/{raw['foot_frames'][0]}/z [N]" in header
    m, nj, nf = len(raw["t"]), len(raw["joint_names"]), len(raw["foot_frames"])
    assert len(body) == m and all(len(r) == len(header) for r in body)
    data = np.genfromtxt(out, delimiter=",", skip_header=1)
    col = {name.split(" [")[0]: i for i, name in enumerate(header)}
    assert np.array_equal(data[:, col["t"]], raw["t"])
    q_cols = [col[f"base_{a}"] for a in "xyz"] + [col[f"base_q{a}"] for a in "xyzw"]
    q_cols += [col[f"q/{j}"] for j in raw["joint_names"]]
    assert np.array_equal(data[:, q_cols], raw["q"])
    v_cols = [col[f"base_v{a}"] for a in "xyz"] + [col[f"base_w{a}"] for a in "xyz"]
    assert np.array_equal(data[:, v_cols + [col[f"v/{j}"] for j in raw["joint_names"]]], raw["v"])
    tau = data[:, [col[f"tau/{j}"] for j in raw["joint_names"]]]
    assert np.array_equal(tau[:-1], raw["tau"]) and np.all(np.isnan(tau[-1]))  # last knot: no interval
    forces = data[:-1, [col[f"f/{f}/{a}"] for f in raw["foot_frames"] for a in "xyz"]]
    assert np.array_equal(forces.reshape(m - 1, nf, 3), raw["contact_forces"])
    assert np.array_equal(data[:-1, [col[f"hand_f/{a}"] for a in "xyz"]], raw["hand_force"])
    stance = data[:, [col[f"stance/{f}"] for f in raw["foot_frames"]]]
    assert np.array_equal(stance.astype(bool), raw["contact_schedule"])
    assert rows[-1][col[f"tau/{raw['joint_names'][nj - 1]}"]] == ""


def test_npz_round_trip(h5_file: Path, raw: dict, tmp_path: Path) -> None:
    out = export_file(h5_file, "npz", tmp_path / "t.npz")
    with np.load(out, allow_pickle=False) as z:
        for key in ("t", "q", "v", "tau", "contact_forces", "hand_force", "contact_schedule", "suf/hand/rho"):
            assert np.array_equal(z[key], raw[key]), key
        assert list(z["joint_names"]) == raw["joint_names"] and str(z["hand_frame"]) == raw["hand_frame"]
        assert float(z["friction_margin"]) == 0.2 and float(z["reach_margin"]) == 0.1
        units = json.loads(str(z["units"]))
    assert units["t"] == "s" and units["contact_forces"].startswith("N") and units["suf/hand/rho"] == "N"


def test_mjcf_keyframes_reproduce_the_file(h5_file: Path, raw: dict, robots, tmp_path: Path) -> None:
    """Each keyframe, loaded by MuJoCo and forwarded, puts the hand where Pinocchio puts it from
    the file's q; joints, base velocity (world frame in MuJoCo) and torques match."""
    mujoco = pytest.importorskip("mujoco")
    robot = robots["anymal_kinova"]
    out = export_file(h5_file, "mjcf", tmp_path / "t.xml")
    model = mujoco.MjModel.from_xml_path(str(out))
    data = mujoco.MjData(model)
    m = len(raw["t"])
    assert model.nkey == m
    hand_site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, raw["hand_frame"])
    pdata = robot.model.createData()
    hand_id = robot.model.getFrameId(raw["hand_frame"])
    for k in range(m):
        mujoco.mj_resetDataKeyframe(model, data, k)
        mujoco.mj_forward(model, data)
        assert data.time == pytest.approx(raw["t"][k], abs=1e-12)
        q = raw["q"][k]
        assert np.allclose(data.qpos[7:], q[7:], atol=1e-12)
        quat_wxyz = data.qpos[3:7]
        assert np.allclose(np.abs(quat_wxyz @ np.r_[q[6], q[3:6]]), 1.0, atol=1e-12)
        pin.framesForwardKinematics(robot.model, pdata, q)
        assert np.allclose(data.site_xpos[hand_site], pdata.oMf[hand_id].translation, atol=1e-9)
        rot = pin.Quaternion(q[6], q[3], q[4], q[5]).matrix()
        assert np.allclose(data.qvel[0:3], rot @ raw["v"][k, 0:3], atol=1e-12)
        assert np.allclose(data.qvel[3:], raw["v"][k, 3:], atol=1e-12)
        assert np.allclose(data.ctrl, raw["tau"][min(k, m - 2)], atol=1e-12)


def test_joint_trajectory_round_trip(h5_file: Path, raw: dict, tmp_path: Path) -> None:
    out = export_file(h5_file, "joint-trajectory", tmp_path / "t.json")
    msg = json.loads(out.read_text())
    assert msg["joint_names"] == raw["joint_names"]
    points = msg["points"]
    assert len(points) == len(raw["t"])
    assert np.array_equal([p["positions"] for p in points], raw["q"][:, 7:])
    assert np.array_equal([p["velocities"] for p in points], raw["v"][:, 6:])
    assert np.array_equal([p["effort"] for p in points][:-1], raw["tau"])
    assert points[-1]["effort"] == points[-2]["effort"]
    times = [p["time_from_start"]["sec"] + p["time_from_start"]["nanosec"] * 1e-9 for p in points]
    assert np.allclose(times, raw["t"] - raw["t"][0], atol=1e-9)
    assert all(0 <= p["time_from_start"]["nanosec"] < 1_000_000_000 for p in points)


def test_cli_writes_the_default_path(h5_file: Path, capsys) -> None:
    # a hand-made motion (its torques are not its dynamics): exported on trust (re-check: tests/test_cli_export_recheck.py)
    assert main(["export", str(h5_file), "--format", "joint-trajectory", "--trust-file"]) == 0
    out = default_path(h5_file, "joint-trajectory")
    assert out.name == "traj_joint_trajectory.json" and out.is_file()
    assert str(out) in capsys.readouterr().out
    with pytest.raises(SystemExit) as exc:
        main(["export", str(h5_file), "--format", "urdf"])
    assert exc.value.code == 2
    with pytest.raises(ExportError, match="choose one of csv, npz, mjcf, joint-trajectory"):
        export_file(h5_file, "urdf")


def test_every_dataset_of_the_file_has_units(h5_file: Path) -> None:
    """The writer labels each dataset; the npz export carries the same units."""
    seen: dict[str, str] = {}
    with h5py.File(h5_file) as f:
        f.visititems(lambda name, obj: seen.__setitem__(name, obj.attrs.get("units"))
                     if isinstance(obj, h5py.Dataset) else None)
    assert None not in seen.values(), [k for k, v in seen.items() if v is None]
    assert seen["t"] == "s" and seen["tau"] == "N m" and seen["suf/hand/rho"] == "N"
    assert seen["contact_forces"].startswith("N") and seen["joint_names"] == ""
