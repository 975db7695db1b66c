"""toppra 0.6 on a planar2 joint path exported by the plan_timing example: the same path (a cubic
spline through the grid points), the same grid, the paper's arm (m = 1 kg, l = 2 m, CoM at l/2,
I = 1 kg m^2, g = 9.81) with torque limits +-40 N m. Prints the median wall time of setup plus
parameterization for the seidel and qpOASES solver wrappers, and T. Used by
scripts/planner-vs-toppra."""
import sys
import time

import numpy as np
import toppra as ta
import toppra.algorithm as algo
import toppra.constraint as constraint

ta.setup_logging("WARNING")
data = np.loadtxt(sys.argv[1], delimiter=",", skiprows=1)
ss, qs = data[:, 0], data[:, 1:]
LIMIT = 40.0


def inv_dyn(q, qd, qdd):
    """Paper (58)-(66): tau = M(q) qdd + C(q, qd) qd + G(q) for the planar arm."""
    m1 = m2 = 1.0
    l1, c1, c2, i1, i2, g = 2.0, 1.0, 1.0, 1.0, 1.0, 9.81
    cos2, sin2 = np.cos(q[1]), np.sin(q[1])
    m22 = m2 * c2 * c2 + i2
    m12 = m22 + m2 * l1 * c2 * cos2
    m11 = m1 * c1 * c1 + i1 + m2 * (l1 * l1 + 2 * l1 * c2 * cos2) + m22
    h = -m2 * l1 * c2 * sin2
    g12 = m2 * c2 * g * np.cos(q[0] + q[1])
    g1 = (m1 * c1 + m2 * l1) * g * np.cos(q[0]) + g12
    return np.array([
        m11 * qdd[0] + m12 * qdd[1] + h * (2 * qd[0] + qd[1]) * qd[1] + g1,
        m12 * qdd[0] + m22 * qdd[1] - h * qd[0] * qd[0] + g12,
    ])


def plan(wrapper):
    path = ta.SplineInterpolator(ss, qs)
    pc = constraint.JointTorqueConstraint(inv_dyn, np.array([[-LIMIT, LIMIT]] * 2), np.zeros(2))
    instance = algo.TOPPRA([pc], path, gridpoints=ss, solver_wrapper=wrapper)
    sd = instance.compute_parameterization(0, 0)[1]
    return np.sum(2 * np.diff(ss) / (sd[1:] + sd[:-1]))


for wrapper, runs in [("seidel", 11), ("qpoases", 5)]:
    try:
        times, t = [], None
        for _ in range(runs):
            started = time.perf_counter()
            t = plan(wrapper)
            times.append((time.perf_counter() - started) * 1e3)
        print(f"toppra {wrapper} (setup + parameterization): median {sorted(times)[len(times) // 2]:.3f} ms, T = {t:.6f} s")
    except Exception as e:  # a solver wrapper whose backend is not installed
        print(f"toppra {wrapper}: not run ({type(e).__name__}: {e})")
