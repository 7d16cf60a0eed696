"""The emulated robot: the model at 1 ms, read by the wheel encoders."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wmr_opt.deploy.emulator import mismatched_line, wire_time_s
from wmr_opt.deploy.plant import ENCODER_COUNTS_PER_REV, EncoderPlant
from wmr_opt.model.params import RobotParams


def test_straight_line_under_equal_torques():
    robot = RobotParams()
    plant = EncoderPlant(robot)
    for _ in range(500):  # 0.5 s at 0.4 N m per wheel
        plant.step(0.4, 0.4)
    v_expected = robot.b1 * 0.8 * 0.5
    assert plant.state[3] == pytest.approx(v_expected, rel=1e-12)
    assert plant.state[4] == 0.0
    distance = 0.5 * robot.b1 * 0.8 * 0.5**2
    assert plant.state[0] == pytest.approx(distance, rel=1e-9)
    counts = distance / robot.wheel_radius_m * ENCODER_COUNTS_PER_REV / (2 * math.pi)
    assert plant.encoder_counts() == (math.floor(counts),) * 2


def test_turning_on_the_spot_counts_opposite():
    robot = RobotParams()
    plant = EncoderPlant(robot)
    for _ in range(300):
        plant.step(0.3, -0.3)
    right, left = plant.encoder_counts()
    assert right > 0 and left < 0 and abs(right + left) <= 1
    assert plant.state[4] == pytest.approx(robot.b2 * 0.6 * 0.3, rel=1e-12)
    assert np.hypot(plant.state[0], plant.state[1]) < 1e-12


def test_wire_time_and_mismatched_line():
    assert wire_time_s(17, 115200) == pytest.approx(1.476e-3, abs=1e-6)
    frame = b"\x05\x01\x01\x1f\x3e\x00"
    assert mismatched_line(frame, 115200, 115200) == frame
    slow = mismatched_line(frame, 9600, 115200)
    assert len(slow) == 9 * len(frame) and set(slow) <= {0x00, 0xFF}
    assert len(mismatched_line(bytes(120), 115200, 9600)) == 10


def test_step_is_rk4_of_the_model():
    from wmr_opt.model.dynamics import reduced_rhs

    robot = RobotParams()
    plant = EncoderPlant(robot, (0.1, -0.2, 0.3, 0.4, -0.5), disturbance_Nm=(0.05, -0.02))
    q = np.array([plant.state])
    u, d, par, h = np.array([[0.7, 0.1]]), np.array([[0.05, -0.02]]), robot.as_vector()[None], 1e-3
    k1 = reduced_rhs(q, u, d, par)
    k2 = reduced_rhs(q + h / 2 * k1, u, d, par)
    k3 = reduced_rhs(q + h / 2 * k2, u, d, par)
    k4 = reduced_rhs(q + h * k3, u, d, par)
    plant.step(0.4, 0.3)
    np.testing.assert_allclose(plant.state, (q + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4))[0],
                               rtol=1e-13, atol=1e-15)
