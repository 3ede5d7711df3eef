"""Resampling a run to frames, and the camera path every strategy of a gait shares."""

import numpy as np

from render.camera import CameraSettings
from render.clip import plan_shot, shared_camera
from render.playback import Motion, frame_times, resample

STAND = np.zeros(16)


def _line(vx: float, seconds: float, y: float = 0.0, dt: float = 0.005) -> Motion:
    t = np.arange(0.0, seconds - dt / 2, dt)  # the run loop logs t = 0 ... duration - dt
    base = np.column_stack([vx * t, np.full_like(t, y), np.full_like(t, 0.22)])
    return Motion(t, base, np.zeros((len(t), 3)), np.tile(STAND, (len(t), 1)))


def test_a_ten_second_log_gives_three_hundred_frames_at_thirty_fps() -> None:
    shot = plan_shot(_line(0.3, 10.0), 30, CameraSettings())
    assert shot.frames == 300
    np.testing.assert_allclose(shot.motion.t[[0, 1, -1]], [0.0, 1 / 30, 299 / 30])
    np.testing.assert_allclose(shot.motion.base_pos[150], [0.3 * 5.0, 0.0, 0.22])  # linear between log rows
    assert len(frame_times(0.01, 30)) == 1


def test_yaw_crossing_pi_is_interpolated_the_short_way() -> None:
    t = np.array([0.0, 1.0])
    rpy = np.array([[0.0, 0.0, np.pi - 0.1], [0.0, 0.0, -np.pi + 0.1]])  # 0.2 rad of turning across ±π
    motion = Motion(t, np.zeros((2, 3)), rpy, np.zeros((2, 16)))
    middle = resample(motion, np.array([0.5])).base_rpy[0, 2]
    assert abs(abs(middle) - np.pi) < 1e-9


def test_outside_the_log_the_pose_is_held() -> None:
    frames = resample(_line(0.3, 1.0), np.array([-1.0, 5.0]))
    np.testing.assert_allclose(frames.base_pos[:, 0], [0.0, 0.3 * 0.995])


def test_every_strategy_of_a_gait_gets_the_same_eye_and_look_at_path() -> None:
    camera = CameraSettings()
    shots = [plan_shot(m, 30, camera) for m in (_line(0.3, 10.0), _line(0.2, 10.0, y=0.1), _line(0.3, 9.0))]
    shared = shared_camera(shots)
    assert [s.frames for s in shared] == [300, 300, 270]  # a short run stays short: the stimulus checks name it
    for shot in shared[1:]:
        np.testing.assert_array_equal(shot.eye, shared[0].eye)
        np.testing.assert_array_equal(shot.targets[:270], shared[0].targets[:270])
    expected = np.mean([s.targets[:270] for s in shots], axis=0)
    np.testing.assert_allclose(shared[0].targets[:270], expected)
    np.testing.assert_allclose(shared[0].eye, [1.68, 1.57 + 0.1 / 3, 1.22])
    np.testing.assert_array_equal(
        shared[1].motion.base_pos, shots[1].motion.base_pos
    )  # each robot keeps its own motion
