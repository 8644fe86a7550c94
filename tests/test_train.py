"""Train: the matrices reproduce eqs (1)-(10); steady deceleration transfers load as statics says."""

import numpy as np
import pytest

import brake_env
from brake_env import TrainParams
from brake_env.layout import TV_W0
from brake_env.model import train_forcing, train_matrices


def lhs_by_hand(tr, z, zd):
    """Spring and damper terms of eqs (1)-(10), transcribed from docs/physics.md section 2.

    Rows in the layout's order: uc, thc, ubf, thbf, ubr, thbr, uw1..uw4 = eqs 1, 2, 3, 5, 4, 6, 7-10.
    """
    uc, thc, ubf, thbf, ubr, thbr, u1, u2, u3, u4 = z
    d = dict(zip(("uc", "thc", "ubf", "thbf", "ubr", "thbr", "u1", "u2", "u3", "u4"), zd))
    ks, kp, cs, cp, l1, l2 = tr.ks, tr.kp, tr.cs, tr.cp, tr.l1, tr.l2
    eqs = [
        cs * (2 * d["uc"] - d["ubf"] - d["ubr"]) + ks * (2 * uc - ubf - ubr),
        cs * l1 * (d["ubf"] - d["ubr"] + 2 * l1 * d["thc"]) + ks * l1 * (ubf - ubr + 2 * l1 * thc),
        cs * (d["ubf"] - d["uc"] + l1 * d["thc"]) + cp * (2 * d["ubf"] - d["u1"] - d["u2"])
        + ks * (ubf - uc + l1 * thc) + kp * (2 * ubf - u1 - u2),
        cs * (d["ubr"] - d["uc"] - l1 * d["thc"]) + cp * (2 * d["ubr"] - d["u3"] - d["u4"])
        + ks * (ubr - uc - l1 * thc) + kp * (2 * ubr - u3 - u4),
        cp * l2 * (d["u1"] - d["u2"] + 2 * l2 * d["thbf"]) + kp * l2 * (u1 - u2 + 2 * l2 * thbf),
        cp * l2 * (d["u3"] - d["u4"] + 2 * l2 * d["thbr"]) + kp * l2 * (u3 - u4 + 2 * l2 * thbr),
        cp * (d["u1"] - d["ubf"] + l2 * d["thbf"]) + kp * (u1 - ubf + l2 * thbf),
        cp * (d["u2"] - d["ubf"] - l2 * d["thbf"]) + kp * (u2 - ubf - l2 * thbf),
        cp * (d["u3"] - d["ubr"] + l2 * d["thbr"]) + kp * (u3 - ubr + l2 * thbr),
        cp * (d["u4"] - d["ubr"] - l2 * d["thbr"]) + kp * (u4 - ubr - l2 * thbr),
    ]
    return np.array([eqs[i] for i in (0, 1, 2, 4, 3, 5, 6, 7, 8, 9)])


def test_matrices_reproduce_equations_1_to_10():
    tr = TrainParams()
    m, c, k = train_matrices(tr)
    rng = np.random.default_rng(0)
    for _ in range(5):
        z, zd = rng.normal(size=10), rng.normal(size=10)
        np.testing.assert_allclose(k @ z + c @ zd, lhs_by_hand(tr, z, zd), rtol=1e-12, atol=1e-6)
    assert np.allclose(k, k.T) and np.allclose(c, c.T)
    assert np.diag(m).tolist() == [tr.mc, tr.Jc, tr.mb, tr.Jb, tr.mb, tr.Jb] + [tr.mw] * 4


def moment_balance_loads(tr, a, fr, f):
    """Wheel loads of a steadily decelerating train from free-body moment balances."""
    mc_moment = -tr.mc * tr.h1 * a - fr * tr.h1                         # car, nose-down
    s_front = 0.5 * (tr.mc * tr.g + mc_moment / tr.l1)
    s_rear = 0.5 * (tr.mc * tr.g - mc_moment / tr.l1)
    inertia = 2 * tr.mw * (tr.h2 + tr.h3) + tr.mb * tr.h2
    q = []
    for s, (fa, fb) in ((s_front, f[:2]), (s_rear, f[2:])):
        moment = inertia * a + (tr.h2 + tr.h3) * (fa + fb)                # bogie, nose-down
        q += [0.5 * (s + tr.mb * tr.g + moment / tr.l2), 0.5 * (s + tr.mb * tr.g - moment / tr.l2)]
    return np.array(q) + tr.mw * tr.g


def test_steady_deceleration_transfers_load_by_the_moment_balance():
    tr = TrainParams(h1=1.1, h2=0.35, h3=0.25)
    f = np.array([21e3, 20e3, 22e3, 19e3])
    fr = 4e3
    a = -(f.sum() + fr) / tr.total_mass
    m, c, k = train_matrices(tr)
    k_support = 1e9     # the train is statically determinate: the support stiffness does not matter
    ks = k.copy()
    for i in range(4):
        ks[TV_W0 + i, TV_W0 + i] += k_support
    z = np.linalg.solve(ks, train_forcing(tr, a, fr, f, np.zeros(4)))
    loads = -k_support * z[TV_W0:TV_W0 + 4]
    np.testing.assert_allclose(loads, moment_balance_loads(tr, a, fr, f), rtol=1e-9)
    assert loads.sum() == pytest.approx(tr.total_mass * tr.g)
    # braking loads the leading wheel of each bogie and the front bogie; wheel 4 is the lightest
    assert loads[0] > loads[1] and loads[2] > loads[3] and loads[0] + loads[1] > loads[2] + loads[3]
    assert np.argmin(loads) == 3


def test_simulator_contact_forces_follow_the_moment_balance_while_braking():
    sim = brake_env.Simulator(brake_env.build_scenario(70.0, "dry", "rigid", irregularity="smooth"))
    sim.advance(8e3, 5.0)
    tr = sim.scenario.train
    ref = moment_balance_loads(tr, sim.acceleration_mps2, sim.running_resistance_n, sim.adhesion_force_n)
    np.testing.assert_allclose(sim.contact_force_n, ref, rtol=2e-3)
