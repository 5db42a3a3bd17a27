"""Replaying records into video: interpolation, cameras that frame the UAM, the file written, the CLI."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aeromanip.cli import main
from aeromanip.plant.mjcf import CAMERAS
from aeromanip.reporting.video import VideoOptions, frame_times, replay_qpos, slerp
from aeromanip.rotations import euler_to_matrix, matrix_to_quat


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("render") / "run"
    assert main(["run", "paper-s1", "--controller", "geometric", "--duration", "1.0", "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def record(run_dir):
    from aeromanip.experiment import load_record

    return load_record(run_dir)


def _quat_z(angle: float) -> np.ndarray:
    return np.array([math.cos(angle / 2), 0.0, 0.0, math.sin(angle / 2)])


def test_slerp_closed_form():
    """Halfway between the identity and a rotation by 1.2 rad about z is the rotation by 0.6 rad (to 1e-15),
    also when q1 is given as -q1 (same rotation, the shorter arc is taken); the ends are exact."""
    q0 = np.tile(_quat_z(0.0), (4, 1))
    q1 = np.tile(_quat_z(1.2), (4, 1))
    q1[1] *= -1.0
    out = slerp(q0, q1, np.array([0.5, 0.5, 0.0, 1.0]))
    np.testing.assert_allclose(out[0], _quat_z(0.6), atol=1e-15)
    np.testing.assert_allclose(out[1], _quat_z(0.6), atol=1e-15)
    np.testing.assert_allclose(out[2], q0[2], atol=1e-15)
    np.testing.assert_allclose(out[3], q1[3], atol=1e-15)
    # Equal quaternions (sin(theta) = 0): the quaternion itself, unit norm.
    same = slerp(q1[:1], q1[:1], np.array([0.3]))
    np.testing.assert_allclose(same[0], q1[0], atol=1e-15)


def test_frame_times_count():
    """floor(T fps / speed) + 1 frames spaced speed / fps: 31 for 1 s at 30 fps, 16 at speed 2 (exact)."""
    assert frame_times(1.0, 30.0, 1.0).size == 31
    t = frame_times(1.0, 30.0, 2.0)
    assert t.size == 16 and t[-1] == pytest.approx(1.0, abs=1e-12)
    assert np.allclose(np.diff(t), 2.0 / 30.0, atol=1e-15)


def test_replay_qpos_at_and_between_samples(record):
    """At the record's sample times qpos is its state (quaternion of its Euler angles to 1e-12); halfway
    between two samples position and joints are their mean (linear interpolation, to 1e-12)."""
    t = record.t
    qpos = replay_qpos(record, t)
    np.testing.assert_allclose(qpos[:, 0:3], record["state.pos"], atol=1e-12)
    np.testing.assert_allclose(qpos[:, 7:], record["state.q"], atol=1e-12)
    quat = np.array([matrix_to_quat(euler_to_matrix(e)) for e in record["state.euler"]])
    sign = np.sign(np.sum(quat * qpos[:, 3:7], axis=1))[:, None]
    np.testing.assert_allclose(qpos[:, 3:7] * sign, quat, atol=1e-12)
    mid = replay_qpos(record, 0.5 * (t[:-1] + t[1:]))
    np.testing.assert_allclose(
        mid[:, 0:3], 0.5 * (record["state.pos"][:-1] + record["state.pos"][1:]), atol=1e-12
    )
    np.testing.assert_allclose(mid[:, 7:], 0.5 * (record["state.q"][:-1] + record["state.q"][1:]), atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(mid[:, 3:7], axis=1), 1.0, atol=1e-12)


@pytest.mark.parametrize("camera", ["chase", "side"])
@pytest.mark.parametrize("q", [(0.0, 0.0, 0.0), (0.55, -0.55, 0.55), (-0.55, 0.55, -0.55)])
def test_uam_cameras_frame_the_whole_uam(camera, q):
    """Every rotor site and the end effector project inside the image with a 5 % margin (pinhole model of
    the camera's pose and fovy), at rest and with the joints at paper-s2's amplitude; and the segmentation
    of the 320 x 240 image holds every link of the arm (a set property: all ids seen)."""
    import mujoco

    from aeromanip.config import load_config
    from aeromanip.plant.mjcf import build_mjcf
    from aeromanip.plant.render import RenderingUnavailable, make_renderer

    cfg = load_config("paper")
    model = mujoco.MjModel.from_xml_string(build_mjcf(cfg.uam, 0.001, "wrench"))
    data = mujoco.MjData(model)
    data.qpos[:3] = [0.3, -0.2, 2.0]
    data.qpos[7:] = q
    mujoco.mj_fwdPosition(model, data)
    cam = model.camera(camera).id
    pos, rot = data.cam_xpos[cam], data.cam_xmat[cam].reshape(3, 3)
    half = math.tan(math.radians(model.cam_fovy[cam]) / 2)
    w, h = 320, 240
    sites = [model.site(f"rotor{i}").id for i in range(cfg.uam.uav.rotors.count)] + [model.site("ee").id]
    for s_id in sites:
        local = rot.T @ (data.site_xpos[s_id] - pos)  # camera frame: looks along -z, y up
        assert local[2] < 0
        x, y = -local[0] / local[2] / half, -local[1] / local[2] / half  # in [-1, 1] on the image height
        assert abs(y) <= 0.95 and abs(x) <= 0.95 * w / h, (model.site(s_id).name, x, y)
    try:
        r = make_renderer(model, w, h)
    except RenderingUnavailable as exc:
        pytest.skip(str(exc))
    r.enable_segmentation_rendering()
    r.update_scene(data, camera=camera)
    seg = r.render()
    r.close()
    seen = set(np.unique(seg[..., 0][seg[..., 1] == mujoco.mjtObj.mjOBJ_GEOM]))
    links = {model.body(f"link{i}").id for i in (1, 2, 3)}
    wanted = {g for g in range(model.ngeom) if model.geom_bodyid[g] in links and model.geom_rgba[g, 3] > 0}
    assert wanted and wanted <= seen, f"{camera}: link geoms not in view: {sorted(wanted - seen)}"


def test_render_video_frames_and_duration(record, tmp_path):
    """The mp4 decodes to the frames written (31 for 1 s at 30 fps) and lasts 31 / 30 s (to one frame)."""
    import imageio.v2 as imageio

    from aeromanip.plant.render import RenderingUnavailable
    from aeromanip.reporting.video import render_video

    try:
        res = render_video(record, tmp_path / "v.mp4", VideoOptions(width=160, height=128, camera="side"))
    except RenderingUnavailable as exc:
        pytest.skip(str(exc))
    assert res.frames == 31 and res.duration_s == pytest.approx(31 / 30, abs=1e-12)
    with imageio.get_reader(res.path) as reader:
        frames = [f for f in reader]
        meta = reader.get_meta_data()
    assert len(frames) == 31 and frames[0].shape == (128, 160, 3)
    assert meta["fps"] == 30.0 and abs(meta["duration"] - 31 / 30) <= 1 / 30
    assert np.abs(frames[0].astype(int) - frames[-1].astype(int)).mean() > 0.5  # the UAM moved
    assert list(tmp_path.iterdir()) == [res.path]  # no temporary file left behind


def test_video_options_reject_bad_input():
    from aeromanip.params import ConfigError

    with pytest.raises(ConfigError, match="camera"):
        VideoOptions(camera="nope")
    with pytest.raises(ConfigError, match="fps"):
        VideoOptions(fps=0.0)
    with pytest.raises(ConfigError, match="speed"):
        VideoOptions(speed=-1.0)
    assert set(CAMERAS) <= {"chase", "side", "overview"}


def test_cli_render(run_dir, tmp_path, capsys):
    out = tmp_path / "clip.mp4"
    code = main(["render", str(run_dir), "--out", str(out), "--speed", "2", "--size", "160x128"])
    if code == 2 and "OpenGL" in capsys.readouterr().err:
        pytest.skip("no OpenGL backend")
    assert code == 0 and out.is_file()
    assert "16 frames" in capsys.readouterr().out  # floor(1 s * 30 / 2) + 1


@pytest.mark.parametrize(
    ("argv", "field"),
    [
        (["--camera", "top"], "camera"),
        (["--size", "big"], "--size"),
        (["--out", "x.avi"], "out"),
    ],
)
def test_cli_render_bad_input_is_one_line(run_dir, tmp_path, capsys, argv, field):
    code = main(["render", str(run_dir), *argv])
    err = capsys.readouterr().err
    assert code == 2 and field in err and err.count("\n") == 1


def test_cli_render_missing_run(tmp_path, capsys):
    assert main(["render", str(tmp_path)]) == 2
    assert "record.npz" in capsys.readouterr().err
