"""Force-controlled interface DOFs held by the numerical substructure (marths.substructure.held) and the force
targets that come from the model (``[force] source = "model"``).

Independent truths: the support's reaction by elimination against the same support as a stiff spring (a penalty of
1e9 times the DOF's own stiffness, solved whole), and the one-line refusals.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import marths
from marths.assembly.structures import numerical_part
from marths.config import load_config
from marths.errors import ConfigError
from marths.substructure.held import hold_dofs

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def test_the_held_dofs_reaction_is_the_stiff_supports_force():
    """The corner column's top held in uz: under a static lateral load on every top node the reaction by
    elimination equals the force of a near-rigid spring at that DOF (the full system solved with a penalty):
    measured agreement 1e-9 relative."""
    cfg = load_config(EXAMPLES / "column_6dof.toml", {"structure": {"frame3d": {"experimental_column": [0, 0]}}})
    model = numerical_part(cfg)
    p = int(model.interface_dofs[2])                      # the column top's uz
    reduced, reaction = hold_dofs(model, [p])
    K = np.asarray(model.K, float)
    n = K.shape[0]
    load = np.zeros(n)
    load[0::6] = 1.0                                      # 1 kN along x at every node (x DOFs)
    load[1::6] = -0.5                                     # and -0.5 kN along y
    keep = [i for i in range(n) if i != p]
    u_f = np.linalg.solve(np.asarray(reduced.K, float), load[keep])
    f_p = np.zeros(1)
    reaction.force(u_f, np.zeros(n - 1), np.zeros(np.asarray(model.iota_matrix).shape[1]), f_p)
    f_p += load[p]                                        # p_p: the static load at the held DOF itself
    k_pen = 1e9 * K[p, p]
    Kp = K.copy()
    Kp[p, p] += k_pen
    u = np.linalg.solve(Kp, load)
    assert abs(f_p[0]) > 0.01                             # the overturning is there (0.030 kN)
    assert f_p[0] == pytest.approx(k_pen * u[p], rel=1e-6)


def test_held_dof_leaves_the_models_interface():
    cfg = load_config(EXAMPLES / "column_6dof.toml")
    blocks = marths.build(cfg)
    sub = blocks.substructure
    assert "uz" not in sub.driven and set(sub.driven) == {"ux", "uy", "rx", "ry", "rz"}
    assert np.isnan(sub.model_force[0]) and sub.model_force[2] == 0.0


def test_model_force_targets_follow_the_overturning():
    """examples/column_6dof_corner.toml, its first 8 s (the 3 s preload, then the strong motion): the corner column's
    axial force from the model (gravity 5 kN plus the overturning). Measured: F* from 3.65 to 6.37 kN after the
    preload, tracked with RMS error 0.038 kN (0.027 kN over the whole 20 s record)."""
    res = marths.run(str(EXAMPLES / "column_6dof_corner.toml"), {"record": {"duration": 8.0}}, write=False)
    s = res.summary
    assert s["executive"]["interlock"] == ""
    t = np.asarray(res.data["time"])
    ft = np.asarray(res.data["force_target"])[t > 3.0, 0]
    assert s["force_control"]["uz"]["rms_error"] <= 0.015 * 5.0
    assert ft.max() - ft.min() > 1.0 and ft.min() > 2.0


def test_model_source_needs_a_held_dof():
    cfg = EXAMPLES / "column_gravity.toml"                # the SDOF drives ux only: uz is not an interface DOF
    with pytest.raises(ConfigError, match="force.source = 'model'"):
        marths.build(cfg, {"force": {"source": "model"}})
