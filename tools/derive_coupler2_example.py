"""Numbers of examples/coupler2.toml: the specimen of the multi-axial RTHS benchmark as stiffnesses in mm, kN.

Source: src/marths/data/benchmarks/marths_bmk/parameters.json (FermandoisLab/maRTHS-bmk-RoDeAC, commit eb0f21b):
``specimen_feedback_model.derived.K5``, the 5-DOF one-bay frame q = [X, th1, th2, th3, th4] (N/m, N/rad, N m/rad).
The slave rotations th2..th4 are condensed statically (as the benchmark does), leaving (X, th1) = (x, theta) of the
interface node; converted to kN/mm, kN/rad and kN mm/rad. The actuator-space stiffness follows from the coupler's
Jacobian at home, K_q = J^-T K_u J^-1 (tau = K_q q, f = J^T tau). The numerical substructure of the example is a
two-DOF (x, theta) model of the rest of the first floor: the benchmark's floor-1 lateral mass M_N(27,27) = 6778.4 kg,
a rotational inertia and stiffnesses chosen for a first mode near the benchmark's (2.2 Hz); it is an illustration,
not the benchmark (issue 12 builds the benchmark itself).

Run: python tools/derive_coupler2_example.py
"""

import json
from pathlib import Path

import numpy as np

from marths.setup.build import coupler2_setup, COUPLER2_KEYS
from marths.config import check_options

root = Path(__file__).resolve().parents[1]
p = json.loads((root / "src/marths/data/benchmarks/marths_bmk/parameters.json").read_text())
K5 = np.array(p["specimen_feedback_model"]["derived"]["K5"])
t, o = [0, 1], [2, 3, 4]
Kc = K5[np.ix_(t, t)] - K5[np.ix_(t, o)] @ np.linalg.solve(K5[np.ix_(o, o)], K5[np.ix_(o, t)])
# N/m -> kN/mm: 1e-6; N/rad -> kN/rad: 1e-3; N m/rad -> kN mm/rad: 1
Ku = Kc * np.array([[1e-6, 1e-3], [1e-3, 1.0]])
setup = coupler2_setup(check_options(COUPLER2_KEYS, {}, "setup.coupler2"), None)
J = setup.jacobian(np.zeros(2))
Ji = np.linalg.inv(J)
Kq = Ji.T @ Ku @ Ji
print("specimen K in (x mm, theta rad): kN/mm, kN/rad, kN mm/rad\n", np.array2string(Ku, precision=6))
print("J (mm/mm, mm/rad)\n", J)
print("specimen stiffness in actuator space (kN/mm)\n", np.array2string(Kq, precision=6))
m = 6778.376e-6           # kN s^2/mm, M_N(27,27) of the benchmark
Kn = np.array([[2.0 * Ku[0, 0], 0.0], [0.0, 2.0 * Ku[1, 1]]])
Kref = Kn + Ku
J_rot = Kref[1, 1] / (2 * np.pi * 12.0) ** 2  # rotational inertia for a second mode near 12 Hz
M = np.diag([m, J_rot])
w = np.sqrt(np.linalg.eigvals(np.linalg.solve(M, Kref)).real)
print("reference M diag", M.diagonal(), "K_ref\n", Kref, "\nfrequencies Hz", np.sort(w) / 2 / np.pi)
