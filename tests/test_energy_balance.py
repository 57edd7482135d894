"""Power balance over whole 30 s runs of Fig. 4.

Multiplying Eq. 21 by i and Eq. 20 by dq and integrating:

    sum_j int v_j i_j dt = int R i^2 dt + Delta sum L i^2 / 2
                           + Delta (1/2 dq^T (M + J_m) dq + V(q))
                           + int (D + D_m) dq^2 dt + int K f_n (s · rdot) dt - int f_n P dC/dt dt

The mechanical and magnetic energies are computed here from the recorded q, dq, i with a Pinocchio
model parsed from URDF text (armature J_m = k^2 I_m set by hand); only the running loss integrals
come from the simulator (``result.losses``: R i^2, viscous, friction, normal-force work).
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers import power_balance as _balance

REL_TOL = 1e-4            # of the input energy (the brief's bound; measured ~1e-9)
REL_TOL_OTHERS = 1e-5     # of the non-resistive energy flows (measured ~1e-7)


@pytest.mark.slow
@pytest.mark.parametrize("which", ["braced", "free"])
def test_power_balance_closes_over_the_30s_run(which: str, request: pytest.FixtureRequest) -> None:
    result = request.getfixturevalue(f"{which}_run")
    assert result.stop_reason is None
    assert result.t[-1] == pytest.approx(30.0)
    residual, e_in, parts = _balance(result)
    rel = np.abs(residual).max() / e_in[-1]
    print(
        f"\n{which}: max |residual| = {np.abs(residual).max():.3e} J over the run, "
        f"final {residual[-1]:+.3e} J, relative {rel:.2e}; terms "
        + ", ".join(f"{k} {v:.4g}" for k, v in parts.items())
    )
    assert e_in[-1] > 100.0  # a real run, not a trivially small balance
    assert rel < REL_TOL
    # R i^2 is ~98 % of the input; measured against the other flows alone the residual must still
    # be small, so that a wrong sign of any mechanical or magnetic term is caught too
    others = sum(abs(parts[k]) for k in ("viscous", "friction", "normal_work", "d_kin", "d_pot",
                                         "d_mag"))
    rel_others = np.abs(residual).max() / others
    print(f"{which}: residual relative to the non-resistive flows ({others:.4g} J): "
          f"{rel_others:.2e}")
    assert rel_others < REL_TOL_OTHERS
    if which == "free":
        assert parts["friction"] == 0.0 and parts["normal_work"] == 0.0
    else:
        assert parts["friction"] > 0.0  # the elbow slides against friction K = 0.1
