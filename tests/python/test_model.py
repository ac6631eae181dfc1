"""glo_env.model gives the values the Rust unit tests (nodes/glo-model/tests/equations.rs)
check against hand computation: the same literals, through the Python boundary."""

import numpy as np
import pytest

import glo_env
from glo_env import model

REL = 1e-9


def close(actual, expected):
    np.testing.assert_allclose(actual, expected, rtol=REL, atol=0)


def test_eq8_los_probability_degrees():
    # 1 / (1 + 4.88 exp(-0.43 (phi - 4.88)))
    close(model.los_probability([90.0, 45.0, 30.0, 10.0, 4.88]),
          [0.9999999999999993, 0.9999998429112551, 0.9999006194527955, 0.6494118148773322, 0.17006802721088435])


def test_eq8_radians_option_through_a_scenario():
    sc = glo_env.make_scenario(channel__elevation_unit="radians")
    close(model.los_probability(90.0, scenario=sc), 0.047061155227757744)


def test_eq10_path_loss_3d_distance():
    # UAV at the origin, EDs at horizontal distance 0, 100, 477 m, H = 150 m
    eds = [[0.0, 0.0], [100.0, 0.0], [0.0, 477.0]]
    close(model.path_loss_db([0.0, 0.0], eds), [74.84000290652685, 76.4370113605649, 85.74532286649594])
    close(model.path_loss_db([0.0, 0.0], [100.0, 0.0]), 76.4370113605649)
    g = model.gain_matrix([[0.0, 0.0], [100.0, 0.0]], eds)
    assert g.shape == (2, 3)
    close(g[0], [3.280950735345843e-08, 2.2714274188973023e-08, 2.663592070625303e-09])
    close(g[1, 1], 3.280950735345843e-08)


def test_eq24_propulsion_power():
    close(model.propulsion_power([0.0, 10.0, 30.0]), [168.49, 126.0336867737212, 356.28865091975166])
    close(model.propulsion_power([6.0, 12.0, 18.0, 24.0]),
          [137.40992232448164, 127.80674791647446, 158.9719907016027, 232.08979449618818])


TWO_UAV_GAINS = np.array([[2e-12, 1e-12, 5e-13, 3e-13], [1e-13, 2e-13, 3e-12, 1.5e-12]])


def test_eq19_two_uavs_on_the_same_sf_interfere():
    m = model.link_metrics(TWO_UAV_GAINS, [0, 0, 1, 1], [9, 9], [5.0, 11.0])
    close(m["rate_bps"], [26542.838467831272, 208654.3645520406])
    close(m["ed_tx_power_w"], [0.006324555320336759, 0.02517850823588335])
    close(m["ed_power_w"], [0.0065245553203367584, 0.02537850823588335])
    close(m["zeta"], [4068145.209083964, 8221695.40513097])
    close(m["ee_sys"], 6144920.307107467)
    close(m["ee_global"], 7372245.069988451)
    assert list(m["decoded"]) == [2, 2]


def test_eq19_two_uavs_on_different_sfs_do_not():
    m = model.link_metrics(TWO_UAV_GAINS, [0, 0, 1, 1], [9, 10], [5.0, 11.0])
    close(m["rate_bps"], [231362.4883564116, 263533.3275256172])
    close(m["zeta"], [35460269.24398429, 10384114.191274663])
    close(m["ee_sys"], 22922191.717629477)


def test_eq19_fifteen_co_channel_eds():
    gains = (1e-13 * np.arange(1, 16))[None, :]
    m = model.link_metrics(gains, np.zeros(15, dtype=int), [12], [14.0])
    close(m["rate_bps"], [187991.673654473])
    close(m["ed_power_w"], [0.3782829647264369])
    close(m["zeta"], [496960.45337495714])
    assert list(m["associated"]) == [15]


def test_alg1_association_quota_and_range():
    # Quota 16 per UAV; 3-D range test with R_comm = 500 m and H = 150 m: horizontal 476 m is in
    # range (sqrt(476^2 + 150^2) = 499.07), 477 m is not (500.03).
    sc = glo_env.make_scenario(association__quota=1)
    uav = [[0.0, 0.0], [1000.0, 0.0]]
    eds = [[10.0, 0.0], [20.0, 0.0], [476.0, 0.0], [1000.0, 477.0]]
    g = model.gain_matrix(uav, eds, scenario=sc)
    a = model.associate(g, uav, eds, scenario=sc)
    # ED 0 takes UAV 0's only slot; EDs 1 and 2 are in range of UAV 0 alone, which is full;
    # ED 3 is 477 m (horizontal) from UAV 1: out of range.
    assert list(a) == [0, -1, -1, -1]
    a = model.associate(g, uav, eds)
    assert list(a) == [0, 0, 0, -1]
