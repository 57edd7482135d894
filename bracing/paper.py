"""The paper's numbers, once: the set-up of its experiments (Sec. 4) and the values it reports.

Everything that names the paper's circle centres, its grid of brace positions and payloads, or
a figure it quotes reads it from here: the sweep's default grid (:mod:`bracing.sweep`), the
map's default payloads (:mod:`bracing.optimize.brace_map`), the experiments, the plots and the
report. Plain data, no imports: the lowest layer of the house (docs/architecture.md).
"""

from __future__ import annotations

from typing import Any

#: circle centres A, B, C of Eq. 36: (y_c, z_c) [m]
CENTERS: dict[str, tuple[float, float]] = {"A": (0.8, 0.5), "B": (0.9, 0.5), "C": (1.0, 0.5)}
#: brace positions w1..w17 of Fig. 15: y_d2 = 0.20 ... 1.00 m in steps of 0.05 m
YD2_M: tuple[float, ...] = tuple(round(0.20 + 0.05 * i, 12) for i in range(17))
#: payloads M of Fig. 16-22 [kg]: 0 to 1.2 kg in steps of 0.2 kg (Fig. 16 is M = 0)
PAYLOADS_KG: tuple[float, ...] = tuple(round(0.2 * i, 12) for i in range(7))
#: the figure of the first payload of :data:`PAYLOADS_KG` (Fig. 16 ... Fig. 22)
FIRST_ENERGY_FIGURE = 16

#: Sec. 4.2: E braced / E free "by one tenth", i_1 "about one tenth", v_1 "about one seventh"
ENERGY: dict[str, float] = {"energy_ratio": 0.1, "i1_ratio": 0.1, "v1_ratio": 1 / 7}
#: Sec. 4.5: free e_ij < 0.019 m after 3 s, braced e_12 < 5.8e-5 m after 3 s
TRACKING: dict[str, float] = {"free_bound_m": 0.019, "braced_bound_m": 5.8e-5, "after_s": 3.0}
#: Sec. 4.6: optimal S = y_c - y_d2 and minimum E* per payload (case A), optimal y_d2 at 0 kg
OPTIMUM: dict[str, Any] = {
    "payload_kg": list(PAYLOADS_KG),
    "S_opt_m": [0.40, 0.35, 0.30, 0.25, 0.20, 0.15, 0.15],
    "E_min_J": [800.0, 1100.0, 1600.0, 2000.0, 2500.0, 3100.0, 3800.0],
    "yd2_opt_0kg_m": {"A": 0.4, "B": 0.5, "C": 0.6},
    "E_range_A_J": {0.0: 2500.0, 1.2: 12500.0},
}


def center_name(yc: float, zc: float) -> str:
    """``"A"``, ``"B"`` or ``"C"`` for a centre of Eq. 36 (to 1 µm), else ``"(yc, zc)"``."""
    for name, (y, z) in CENTERS.items():
        if abs(y - yc) < 1e-6 and abs(z - zc) < 1e-6:
            return name
    return f"({yc:g}, {zc:g})"


def energy_figure(payload_kg: float) -> int | None:
    """The number of the paper's figure (16 ... 22) of a payload [kg], or None."""
    for k, m in enumerate(PAYLOADS_KG):
        if abs(m - payload_kg) < 1e-6:
            return FIRST_ENERGY_FIGURE + k
    return None
