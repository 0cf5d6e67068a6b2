"""Airframes: rotor layouts and vehicle presets, each value with its source.

A scenario picks a preset by name (``vehicle.preset``); any ``vehicle:`` key it also gives overrides
the preset's value. The default preset, ``paper``, is [Z25] Table 1 with C_M and ω_max from [S21]
(docs/model.md), the values every shipped paper scenario spells out.

Sources:
  [Z25]  Zhang et al., Drones 2025, 9, 82, Table 1 (which says it adopts [S21]'s Bebop 2 parameters).
  [S21]  Sun et al., "Incremental Nonlinear Fault-Tolerant Control of a Quadrotor With Complete Loss of
         Two Opposing Rotors", IEEE T-RO 37 (2021) 116-130 (Parrot Bebop 2).
  [F15]  Förster, "System Identification of the Crazyflie 2.0 Nano Quadrocopter", BSc thesis, ETH Zürich, 2015,
         as Bitcraze's firmware quotes it (bitcraze/crazyflie-firmware: the inertia in
         src/modules/src/controller/controller_lee.c, the torque/thrust ratio THRUST_TO_TORQUE_m = 0.005964552 m in
         its power distribution and physical constants, "based on Julian Förster's System Identification").
  [RP]   RotorPy's Crazyflie (rotorpy/vehicles/crazyflie_params.py, spencerfolk/rotorpy), whose own notes say
         "k_thrust is inferred from 14.5 g thrust at 2500 rad/s" and "k_drag is mostly made up".
  [BC]   Bitcraze, Crazyflie 2.0 specifications: take-off weight 27 g.

This module imports nothing from qsmc but `qsmc.resources` (a leaf, where tuned/ is): the schema (scenario.py)
and the plant (plant.py) both read it.
"""

from __future__ import annotations

import math
from pathlib import Path

from . import resources

_S = math.sqrt(0.5)
# Unit arm directions in the body frame (x forward, y left), rotor 1 first. The spin pattern
# (plant.ROTOR_SPIN: rotors 1 and 3 clockwise) is the same in both: opposite rotors spin alike.
LAYOUTS: dict[str, tuple[tuple[float, float], ...]] = {
    "+": ((1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0)),  # [Z25]: rotor 1 at +x, 2 at +y, 3 at -x, 4 at -y
    "x": ((_S, _S), (-_S, _S), (-_S, -_S), (_S, -_S)),  # "+" turned 45 deg: 1 front-left, 2 rear-left, ...
}

CF_THRUST_TO_TORQUE = 0.005964552  # m: [F15]'s reaction torque per newton of thrust (the firmware's THRUST_TO_TORQUE_m)

# The spinning-flight effects (qsmc/rotor_effects.py, docs/model.md), off: 0 for each.
_NO_SPIN: dict[str, object] = {
    "rotor_inertia": 0.0,  # kg m^2
    "rotational_drag": (0.0, 0.0, 0.0),  # N m s/rad
    "rotor_drag": {"k_d": 0.0, "k_z": 0.0},  # N s/m per rad/s
}

# Every value with its source. `motor_tau` is the motor time constant of docs/model.md (0 = ideal).
PRESETS: dict[str, dict[str, object]] = {
    "paper": {  # the vehicle of [Z25]'s simulations
        "mass": 0.41,  # kg [Z25] Table 1
        "inertia": (1.45e-3, 1.45e-3, 2.52e-3),  # kg m^2 [Z25] Table 1
        "arm_length": 0.145,  # m [Z25] Table 1
        "c_t": 1.9e-6,  # N s^2 [Z25] Table 1
        "c_m": 1.92e-8,  # N m s^2 [S21] (Table 1 prints 1.5e-3, see docs/model.md)
        "c_f": 5.6e-4,  # N s/m [Z25] Table 1, eq. 7
        "omega_max": 1200.0,  # rad/s [S21]
        "layout": "+",  # [Z25] eq. 57
        "motor_tau": 0.0,  # s: [Z25] models no motor dynamics
        **_NO_SPIN,  # [Z25] models no rotor inertia, rotational drag or rotor drag
    },
    "bebop2": {  # Parrot Bebop 2 as [S21] models it, through [Z25] Table 1's transcription
        "mass": 0.41,  # kg [Z25] Table 1 (from [S21])
        "inertia": (1.45e-3, 1.45e-3, 2.52e-3),  # kg m^2 [Z25] Table 1 (from [S21])
        "arm_length": 0.145,  # m [Z25] Table 1 (from [S21])
        "c_t": 1.9e-6,  # N s^2 [Z25] Table 1 (from [S21])
        "c_m": 1.92e-8,  # N m s^2 [S21]
        "c_f": 5.6e-4,  # N s/m [Z25] Table 1
        "omega_max": 1200.0,  # rad/s [S21]
        "layout": "x",  # the Bebop 2 is an X airframe (its arms point diagonally) [S21]
        "motor_tau": 1.0 / 30.0,  # s: the first-order motor model of [S21]
        # [Z25]'s transcription of [S21] gives none of them: off. A Bebop 2 rotor inertia (1.1e-5 kg m^2, LADAC after
        # Silano et al. 2019) was found but is not adopted, and no yaw drag (docs/active_ftc.md, docs/model.md);
        # scenarios/total_rotor_loss.yaml sets estimates.
        **_NO_SPIN,
    },
    "crazyflie2": {  # Bitcraze Crazyflie 2.0: each value from the source named beside it (docs/model.md)
        "mass": 0.027,  # kg [BC]
        # kg m^2 [F15]'s identified principal moments as the firmware quotes them (its small products of inertia are
        # left out: qsmc's body is diagonal). RotorPy's (1.43e-5, 1.43e-5, 2.89e-5) breaks the triangle inequality
        # (Jxx + Jyy < Jzz): no rigid body has it, and qsmc refuses it.
        "inertia": (16.571710e-6, 16.655602e-6, 29.261652e-6),
        "arm_length": 0.043,  # m [RP] 'd' (centre to rotor; the firmware's CRAZYFLIE_ARM_LENGTH is 0.046)
        "c_t": 2.3e-8,  # N s^2 [RP] 'k_eta', from 14.5 g of thrust at 2500 rad/s (not [F15]'s identification)
        "c_m": CF_THRUST_TO_TORQUE * 2.3e-8,  # N m s^2: [F15]'s torque/thrust ratio times this c_t (1.37e-10)
        "c_f": 0.0,  # N s/m [RP]: its parasitic drag of the Crazyflie is 0 ('c_Dx' = 'c_Dy' = 'c_Dz' = 0)
        "omega_max": 2500.0,  # rad/s [RP] 'rotor_speed_max'
        "layout": "x",  # [RP] 'rotor_pos': d * (±sqrt(1/2), ±sqrt(1/2), 0)
        "motor_tau": 0.072,  # s [RP] 'tau_m'
        # [RP] has no rotor inertia and no rotational drag. Its rotor drag ('k_d' = 10.2506e-7, 'k_z' = 7.553e-7
        # N s/m per rad/s) is left off: the preset's tuned gains (tuned/crazyflie2/) were tuned without it;
        # --set vehicle.rotor_drag.k_d=10.2506e-7 --set vehicle.rotor_drag.k_z=7.553e-7 flies RotorPy's.
        **_NO_SPIN,
    },
}
PRESET_NAMES = tuple(PRESETS)

# Presets the registered default gains (chosen for the paper's 0.41 kg vehicle) do not fly: each has its own gains,
# tuned by `qsmc tune tuned/<preset>/train.yaml --controller KIND` into tuned/<preset>/<KIND>.yaml. With the
# default gains the Crazyflie tilts over within 0.5-1.8 s (its 72 ms motor lag against gains made for no lag).
# The scenario loader fills a gain block from them wherever the scenario gives no gains_file and no value of its
# own (docs/model.md, "Airframes"); bebop2 flies the default gains (tests/test_airframes.py).
PRESET_GAINS = ("crazyflie2",)
TUNED = resources.TUNED  # tuned/ of a checkout, or its copy in an installed wheel


def preset_gains_file(preset: str, kind: str) -> Path | None:
    """The tuned gains file of controller `kind` for `preset` (it may not exist), or None: the preset flies the
    registered defaults."""
    return TUNED / preset / f"{kind}.yaml" if preset in PRESET_GAINS else None


def default_gains_problem(preset: str, kind: str, block, gains) -> str | None:
    """Why controller `kind` cannot fly `preset` with the gain block `block` (the controller block or
    compare.gains.<kind>, resolved: a found tuned file is its ``gains_file``), or None. A preset of PRESET_GAINS
    is refused with the registered defaults `gains` ({block: {name: registry.Gain}}): no gains file (neither its
    tuned one nor the scenario's) and every gain at its default. `scenario.semantics.controller_problem` asks
    this for every controller that is to fly, so `run --controller`, `compare`, `sweep` and `report` refuse the
    combination as the loader refuses it for ``controller.kind`` (scenario/loading.py, `_apply_preset_gains`)."""
    gpath = preset_gains_file(preset, kind)
    if gpath is None or block.get("gains_file") is not None:
        return None
    if any(block[b][k] != g.default for b, blk in gains.items() for k, g in blk.items()):
        return None  # gains of the scenario's own (or a --set): the researcher's choice
    where = "controller" if block.get("kind") == kind else f"compare.gains.{kind}"
    return (f"{preset} has no tuned gains of {kind} ({gpath} does not exist) and {kind}'s default gains, made "
            f"for the paper's vehicle, crash it: give {where}.gains_file or gains of its own, or tune them "
            f"(qsmc tune tuned/{preset}/train.yaml --controller {kind})")
