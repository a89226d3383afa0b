from __future__ import annotations

import json
import re
import sys

import h5py
import numpy as np
import pandas as pd
import pytest
import yaml

from dataset_tools import schema
from dataset_tools.cli import main
from dataset_tools.convert import convert
from dataset_tools.reader import read_episodes
from dataset_tools.rotations import quat_mul, rotvec_to_quat
from dataset_tools.validate import validate

from .conftest import window_dataset

WRENCH = ["fx", "fy", "fz", "tx", "ty", "tz"]
POS = ["x", "y", "z"]
QUAT = ["qw", "qx", "qy", "qz"]
VEL = ["vx", "vy", "vz", "wx", "wy", "wz"]
ACT = ["dx", "dy", "dz", "drx", "dry", "drz"]
HID = ["obj_x", "obj_y", "obj_yaw"]
Q_REF = rotvec_to_quat(np.array([[np.pi, 0.0, 0.0]]))[0]  # tool pointing down


def truth(seed: int, T: int = 15, k: int = 5) -> dict:
    """One episode in the project's representation plus the raw columns a user would have logged."""
    rng = np.random.default_rng(seed)
    rot = rng.normal(scale=0.1, size=(T, 3))  # rotvec of R_ref^T R
    q = quat_mul(Q_REF[None], rotvec_to_quat(rot))  # (T, 4) world orientation of the tool
    cols = {n: rng.normal(size=T) for n in WRENCH + POS + VEL}
    cols.update({n: rng.normal(scale=0.02, size=T) for n in ACT})  # small steps keep targets within |r| < pi
    cols.update({n: v for n, v in zip(QUAT, q.T, strict=True)})
    cols["phase"] = (np.arange(T) >= k).astype(float)
    cols["t"] = 0.1 * np.arange(T) + 100.0
    hid = rng.uniform(-0.05, 0.05, size=3)
    cols.update({n: np.full(T, v) for n, v in zip(HID, hid, strict=True)})
    states = np.concatenate(
        [np.stack([cols[n] for n in WRENCH + POS], 1), rot, np.stack([cols[n] for n in VEL], 1)], 1
    )
    return {
        "cols": cols,
        "states": states,
        "actions": np.stack([cols[n] for n in ACT], 1),
        "phases": cols["phase"],
        "hidden": hid,
        "T": T,
        "k": k,
    }


def tabular_mapping(**over) -> dict:
    m = {
        "fps": 10,
        "task": "open the door",
        "wrench": WRENCH,
        "position": POS,
        "orientation": {"quaternion": QUAT},
        "reference_quaternion": [float(v) for v in Q_REF],
        "velocity": VEL,
        "action": ACT,
        "boundary": {"phase_column": "phase"},
        "timestamp": "t",
        "hidden_state": HID,
    }
    m.update(over)
    return m


def write_mapping(tmp_path, m: dict, name: str = "mapping.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(m) if name.endswith(".yaml") else json.dumps(m))
    return path


def write_csvs(folder, eps, fmt="csv"):
    folder.mkdir(parents=True, exist_ok=True)
    for i, e in enumerate(eps):
        df = pd.DataFrame(e["cols"])
        if fmt == "csv":
            df.to_csv(folder / f"ep_{i:03d}.csv", index=False)
        else:
            df.to_parquet(folder / f"ep_{i:03d}.parquet")


def check_converted(root, eps):
    rep = validate(root)
    assert rep.ok, rep.problems
    got = read_episodes(root)
    assert len(got) == len(eps)
    for g, e in zip(got, eps, strict=True):
        np.testing.assert_allclose(g.states, e["states"], atol=2e-6)
        np.testing.assert_allclose(g.actions, e["actions"], atol=1e-6)
        np.testing.assert_array_equal(g.phases, e["phases"])
        np.testing.assert_allclose(g.hidden_state, e["hidden"], atol=1e-7)
    ds, L, _ = window_dataset(root)
    assert ds[0][schema.OBS_STATE].shape == (2 * L - 1, 18)


@pytest.mark.parametrize("fmt", ["csv", "parquet"])
@pytest.mark.slow
def test_convert_tabular(tmp_path, fmt):
    eps = [truth(s, T=12 + s) for s in range(3)]
    write_csvs(tmp_path / "logs", eps, fmt)
    mp = write_mapping(tmp_path, tabular_mapping(), "mapping.yaml" if fmt == "csv" else "mapping.json")
    assert (
        main(
            [
                "convert",
                "--mapping",
                str(mp),
                "--input",
                str(tmp_path / "logs"),
                "--root",
                str(tmp_path / "out"),
            ]
        )
        == 0
    )
    check_converted(tmp_path / "out", eps)


def test_convert_npz_with_boundary_index_and_target_pose(tmp_path):
    eps = [truth(s) for s in range(2)]
    (tmp_path / "npz").mkdir()
    for i, e in enumerate(eps):
        c = e["cols"]
        # the commanded pose whose per-step difference is the action: c_t = pose_0 + cumsum(a)
        pose0 = e["states"][0, 6:12]
        target = pose0 + np.cumsum(e["actions"], axis=0)
        np.savez(
            tmp_path / "npz" / f"demo{i}.npz",
            ft=np.stack([c[n] for n in WRENCH], 1),
            ee_pos=np.stack([c[n] for n in POS], 1),
            ee_quat_xyzw=np.stack([c[n] for n in ["qx", "qy", "qz", "qw"]], 1),
            ee_vel=np.stack([c[n] for n in VEL], 1) * 1000.0,  # mm/s and mrad/s
            target_pos=target[:, :3],
            target_rotvec=target[:, 3:],
            obj=np.stack([c[n] for n in HID], 1),
        )
    # rotvec targets are already relative to R_ref here: give no reference for them by using rotvec of R
    m = {
        "wrench": "ft",
        "position": "ee_pos",
        "orientation": {"quaternion": "ee_quat_xyzw"},
        "quaternion_order": "xyzw",
        "reference_quaternion": [float(v) for v in Q_REF],
        "velocity": "ee_vel",
        "scale": {"linear_velocity": 1e-3, "angular_velocity": 1e-3},
        "target": {
            "position": "target_pos",
            "orientation": {"rotvec": ["target_rotvec[0]", "target_rotvec[1]", "target_rotvec[2]"]},
        },
        "boundary": {"index": {"demo0": 5, "demo1": 5}},
        "hidden_state": "obj",
    }
    # target_rotvec is relative to R_ref already; map it back to world so the converter's R_ref applies
    for i in range(len(eps)):
        z = dict(np.load(tmp_path / "npz" / f"demo{i}.npz"))
        z["target_rotvec"] = _world_rotvec(z["target_rotvec"])
        np.savez(tmp_path / "npz" / f"demo{i}.npz", **z)
    mp = write_mapping(tmp_path, m)
    convert([tmp_path / "npz"], mp, tmp_path / "out")
    check_converted(tmp_path / "out", eps)


def _world_rotvec(rel):
    from dataset_tools.rotations import quat_to_rotvec

    return quat_to_rotvec(quat_mul(Q_REF[None], rotvec_to_quat(rel)))


@pytest.mark.slow
def test_convert_robomimic_hdf5_with_boundary_time(tmp_path):
    eps = [truth(s, T=14) for s in range(3)]
    with h5py.File(tmp_path / "demos.hdf5", "w") as f:
        for i, e in enumerate(eps):
            c = e["cols"]
            g = f.create_group(f"data/demo_{i}")
            g["obs/force"] = np.stack([c[n] for n in WRENCH[:3]], 1)
            g["obs/torque"] = np.stack([c[n] for n in WRENCH[3:]], 1)
            g["obs/eef_pos"] = np.stack([c[n] for n in POS], 1)
            g["obs/eef_quat"] = np.stack([c[n] for n in QUAT], 1)
            g["obs/eef_vel_lin"] = np.stack([c[n] for n in VEL[:3]], 1)
            g["obs/eef_vel_ang"] = np.stack([c[n] for n in VEL[3:]], 1)
            g["obs/object"] = np.stack([c[n] for n in HID], 1)
            g["actions"] = e["actions"]
            g["timestamps"] = c["t"] * 1000.0  # ms
    m = {
        "force": "obs/force",
        "torque": "obs/torque",
        "position": "obs/eef_pos",
        "orientation": {"quaternion": "obs/eef_quat"},
        "reference_quaternion": [float(v) for v in Q_REF],
        "linear_velocity": "obs/eef_vel_lin",
        "angular_velocity": "obs/eef_vel_ang",
        "action": "actions",
        "timestamp": "timestamps",
        "time_unit": "ms",
        "boundary": {"time": 100450.0},
        "hidden_state": "obs/object",
    }
    convert([tmp_path / "demos.hdf5"], write_mapping(tmp_path, m), tmp_path / "out")
    check_converted(tmp_path / "out", eps)


# ── bad input: one test per class, each asserting the message and that no target folder appears ──────


def _convert_fails(tmp_path, capsys, inputs, mapping: dict) -> str:
    mp = write_mapping(tmp_path, mapping)
    out = tmp_path / "out"
    rc = main(["convert", "--mapping", str(mp), "--input", *map(str, inputs), "--root", str(out)])
    err = capsys.readouterr().err
    assert rc == 1, err
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".out")] == []
    return err


def _csv(tmp_path, e, name="ep_000.csv"):
    (tmp_path / "logs").mkdir(exist_ok=True)
    path = tmp_path / "logs" / name
    pd.DataFrame(e["cols"]).to_csv(path, index=False)
    return path


def test_bad_missing_column(tmp_path, capsys):
    e = truth(0)
    del e["cols"]["fz"]
    path = _csv(tmp_path, e)
    err = _convert_fails(tmp_path, capsys, [path], tabular_mapping())
    assert f"{path}: episode ep_000, row -, field 'wrench': missing column 'fz'; available columns:" in err


def test_bad_wrong_dimension(tmp_path, capsys):
    path = _csv(tmp_path, truth(0))
    err = _convert_fails(tmp_path, capsys, [path], tabular_mapping(wrench=WRENCH[:5]))
    assert re.search(
        rf"{re.escape(str(path))}: episode ep_000, row -, field 'wrench': 5 value\(s\) per row from "
        r".*, expected 6",
        err,
    )


def test_bad_nan(tmp_path, capsys):
    e = truth(0)
    e["cols"]["vy"][7] = np.nan
    path = _csv(tmp_path, e)
    err = _convert_fails(tmp_path, capsys, [path], tabular_mapping())
    assert f"{path}: episode ep_000, row 7, field 'velocity': empty cell in 'vy', expected a number" in err


def test_bad_nan_npz(tmp_path, capsys):
    e = truth(0)
    arr = np.stack([e["cols"][n] for n in VEL], 1)
    arr[4, 5] = np.inf
    path = tmp_path / "d.npz"
    np.savez(path, **{n: e["cols"][n] for n in WRENCH + POS + QUAT + ACT + ["phase"]}, vel=arr)
    err = _convert_fails(
        tmp_path, capsys, [path], tabular_mapping(velocity="vel", timestamp=None, hidden_state=None)
    )
    assert f"{path}: episode d, row 4, field 'velocity': inf in 'vel', expected a finite number" in err


def test_bad_text_cell(tmp_path, capsys):
    e = truth(0)
    e["cols"]["fx"] = e["cols"]["fx"].astype(object)
    e["cols"]["fx"][3] = "oops"
    path = _csv(tmp_path, e)
    err = _convert_fails(tmp_path, capsys, [path], tabular_mapping())
    assert (
        f"{path}: episode ep_000, row 3, field 'wrench': 'oops' in 'fx' is not a number, expected a number"
        in err
    )


def test_bad_truncated_files(tmp_path, capsys):
    path = _csv(tmp_path, truth(0))
    data = path.read_bytes()
    path.write_bytes(data[: data.rfind(b",", 0, len(data) - 40)])  # cut in the middle of the last row
    pq = tmp_path / "logs" / "ep_001.parquet"
    pd.DataFrame(truth(1)["cols"]).to_parquet(pq)
    pq.write_bytes(pq.read_bytes()[:-100])
    err = _convert_fails(tmp_path, capsys, [path, pq], tabular_mapping())
    assert f"{path}: episode ep_000, row 14, field" in err and "the file looks truncated" in err
    assert (
        f"{pq}: episode -, row -, field '-': cannot read parquet file" in err
        and "truncated or corrupt" in err
    )


def test_bad_truncated_hdf5_and_npz(tmp_path, capsys):
    h5 = tmp_path / "d.hdf5"
    with h5py.File(h5, "w") as f:
        f["data/demo_0/actions"] = np.zeros((10, 6))
    h5.write_bytes(h5.read_bytes()[:500])
    npz = tmp_path / "e.npz"
    np.savez(npz, a=np.zeros((10, 6)))
    npz.write_bytes(npz.read_bytes()[:-30])
    err = _convert_fails(tmp_path, capsys, [h5, npz], tabular_mapping())
    assert f"{h5}: episode -, row -, field '-': cannot read HDF5 file" in err
    assert f"{npz}: episode -, row -, field '-': cannot read npz archive" in err


def test_bad_empty_episode(tmp_path, capsys):
    e = truth(0)
    path = tmp_path / "ep_000.csv"
    pd.DataFrame(e["cols"]).iloc[:0].to_csv(path, index=False)
    err = _convert_fails(tmp_path, capsys, [path], tabular_mapping())
    assert f"{path}: episode ep_000, row -, field 'observation.state': empty episode (0 rows)" in err


def test_bad_skill_before_exploration(tmp_path, capsys):
    e = truth(0)
    e["cols"]["phase"][9] = 0.0
    path = _csv(tmp_path, e)
    err = _convert_fails(tmp_path, capsys, [path], tabular_mapping())
    assert f"{path}: episode ep_000, row 9, field 'observation.phase': skill before exploration" in err
    e["cols"]["phase"][:] = 1.0
    path2 = _csv(tmp_path, e, "ep_001.csv")
    err = _convert_fails(tmp_path, capsys, [path2], tabular_mapping())
    assert (
        f"{path2}: episode ep_001, row 0, field 'observation.phase': episode starts in the skill phase" in err
    )


def test_bad_mismatched_lengths(tmp_path, capsys):
    e = truth(0)
    path = tmp_path / "d.npz"
    arrays = {n: e["cols"][n] for n in WRENCH + POS + QUAT + VEL + ["phase"]}
    arrays["act"] = e["actions"][:-2]
    np.savez(path, **arrays)
    err = _convert_fails(
        tmp_path, capsys, [path], tabular_mapping(action="act", timestamp=None, hidden_state=None)
    )
    assert f"{path}: episode d, row -, field 'action': 13 rows from 'act', expected 15 like the wrench" in err


def test_bad_unknown_format(tmp_path, capsys):
    path = tmp_path / "ep.txt"
    path.write_text("1,2,3\n")
    err = _convert_fails(tmp_path, capsys, [path], tabular_mapping())
    assert (
        f"{path}: episode -, row -, field '-': unknown format '.txt', expected one of csv, parquet, npz, hdf5"
        in err
    )
    err = _convert_fails(tmp_path, capsys, [path], tabular_mapping(format="xlsx"))
    assert "field 'format': unknown format 'xlsx', expected one of csv, parquet, npz, hdf5" in err


def test_all_problems_listed_at_once(tmp_path, capsys):
    a, b = truth(0), truth(1)
    a["cols"]["fx"][2] = np.nan
    b["cols"]["phase"][:] = 0.0
    p1, p2 = _csv(tmp_path, a, "ep_000.csv"), _csv(tmp_path, b, "ep_001.csv")
    err = _convert_fails(tmp_path, capsys, [tmp_path / "logs"], tabular_mapping())
    assert "2 problem(s)" in err
    assert f"{p1}: episode ep_000, row 2, field 'wrench'" in err
    assert f"{p2}: episode ep_001, row -, field 'observation.phase': no skill rows" in err


def test_existing_target_not_overwritten(tmp_path, capsys):
    path = _csv(tmp_path, truth(0))
    mp = write_mapping(tmp_path, tabular_mapping())
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "keep.txt").write_text("mine")
    assert main(["convert", "--mapping", str(mp), "--input", str(path), "--root", str(tmp_path / "out")]) == 1
    assert "already exists; pass --overwrite" in capsys.readouterr().err
    assert (tmp_path / "out" / "keep.txt").read_text() == "mine"
    assert (
        main(
            [
                "convert",
                "--mapping",
                str(mp),
                "--input",
                str(path),
                "--root",
                str(tmp_path / "out"),
                "--overwrite",
            ]
        )
        == 0
    )
    assert not (tmp_path / "out" / "keep.txt").exists()
    assert validate(tmp_path / "out").ok


def test_hdf5_without_h5py_names_the_extra(tmp_path, capsys, monkeypatch):
    h5 = tmp_path / "d.hdf5"
    with h5py.File(h5, "w") as f:
        f["data/demo_0/actions"] = np.zeros((10, 6))
    monkeypatch.setitem(sys.modules, "h5py", None)  # what `import h5py` meets when it is not installed
    err = _convert_fails(tmp_path, capsys, [h5], tabular_mapping())
    assert "reading HDF5 logs needs h5py, which is not installed" in err
    assert "pip install 'lerobot_policy_seq2seq[hdf5]'" in err
    assert not (tmp_path / "out").exists()
