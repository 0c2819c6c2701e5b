"""The one table of defaults, and the vocabularies plugins declare against.

The core knows no plugin by name anywhere else: a default below is only what a run
uses when the user names nothing, and every name here is looked up in the registry
like a user's. The paper's three contact modes and its reference numbers (Table I,
section V-C) live here because the benchmark report sets them beside a run's.
"""

from __future__ import annotations

#: What ``explore`` and ``benchmark`` use when no plugin is named.
DEFAULT_GRIPPER = "inspire"
DEFAULT_COMPLETER = "spvd"
DEFAULT_PLANNER = "ompl"
DEFAULT_MODE = "palm-rolling"
#: ``touch`` and dataset generation: the paper's training data are grasps.
DEFAULT_TOUCH_MODE = "grasp-release"
DEFAULT_OBJECT = "ball-small"
#: The sensor model of new runs (:mod:`tactilekit.sensor_model`): ``ideal`` is the exact
#: sensing the simulator always had, ``realistic`` the RH56DFTP as argued in docs/simulator.md.
DEFAULT_SENSOR = "realistic"

#: When an episode has converged (section IV-A; :mod:`tactilekit.explore.convergence`).
#: ``relative``: K consecutive beliefs whose changes above the sampling floor stay under
#: CONVERGENCE_FRACTION of the belief's bounding-box diagonal. Late changes of the first
#: benchmark were 1.6-3.3 % of the diagonal raw, of which a 2048-point sampling floor of
#: 1.2-2.5 mm is about 1-1.6 %: 2 % passes every object's steady state, and a touch that
#: moves the belief (early raw changes of tens of mm) is far above it.
#: ``absolute``: the earlier rule, K raw changes under CONVERGENCE_THRESHOLD metres.
CONVERGENCE_RULE = "relative"
CONVERGENCE_FRACTION = 0.02
CONVERGENCE_THRESHOLD = 0.002
CONVERGENCE_K = 3
#: Explore with the UR5e (IK and planning) rather than a floating hand.
ARM = True

#: The paper's contact modes, in its order: the baseline first, then the dynamic ones.
PAPER_MODES = ("grasp-release", "finger-grazing", "palm-rolling")
BASELINE_MODE = PAPER_MODES[0]
DYNAMIC_MODES = PAPER_MODES[1:]
#: The paper's abbreviations, for table columns; a mode not here shows its name.
MODE_LABELS = {
    "grasp-release": "GR",
    "finger-grazing": "FG",
    "palm-rolling": "PR",
    "adaptive": "AD",
}

#: The paper's real-robot means (Table I, section V-C), per mode.
PAPER = {
    "chamfer": {"grasp-release": 0.114, "finger-grazing": 0.067, "palm-rolling": 0.077},
    "interactions": {"grasp-release": 11.2, "finger-grazing": 9.2, "palm-rolling": 7.6},
    "volume_mm3": {"grasp-release": 70, "finger-grazing": 302, "palm-rolling": 294},
    "fewer_interactions_pct": 34,
    "accuracy_improvement_pct": 55,
}
#: The paper's Table I (real robot, 5 trials each): object -> (Chamfer GR, FG, PR,
#: interactions GR, FG, PR, contact volume mm^3 GR, FG, PR), the modes in PAPER_MODES
#: order. Its Chamfer distances are unitless (the paper does not state the
#: normalisation).
PAPER_TABLE = {
    "ball-small": (0.079, 0.046, 0.048, 6.8, 5.2, 3.2, 52, 263, 472),
    "ball-big": (0.095, 0.073, 0.088, 10.0, 5.4, 7.0, 114, 174, 404),
    "ball-dr": (0.047, 0.048, 0.060, 11.0, 6.2, 4.8, 89, 377, 319),
    "box-small": (0.102, 0.060, 0.042, 13.4, 11.6, 7.2, 65, 417, 137),
    "box-big": (0.099, 0.090, 0.095, 11.8, 10.6, 11.4, 77, 238, 292),
    "box-dr": (0.243, 0.062, 0.100, 13.6, 16.6, 10.0, 39, 234, 362),
    "cylinder-small": (0.084, 0.050, 0.074, 9.6, 4.8, 4.8, 50, 384, 189),
    "cylinder-big": (0.191, 0.114, 0.125, 12.6, 12.4, 8.4, 80, 242, 200),
    "cylinder-dr": (0.070, 0.051, 0.059, 12.6, 10.4, 11.4, 65, 426, 283),
}

#: Gripper capabilities (``Gripper.capabilities``) a contact mode may require
#: (``ContactMode.requires``). A new one is added here, with its meaning, and in the
#: table of docs/plugins.md, so that grippers and modes from different authors agree on
#: it; an unlisted name still works between the plugins that use it.
CAPABILITIES = {
    "fingers": "has finger groups that close until they touch or stall",
    "power-grasp": "can close every finger group around an object at once",
    "curl": "has fingers that keep curling under torque control while the arm moves",
    "palm": "has a tactile palm that can roll on a surface under force control",
}

#: Local surface classes a contact mode declares it suits (``ContactMode.surfaces``);
#: the adaptive mode classifies the predicted surface at a target into one of them.
SURFACES = {
    "flat": "the predicted surface near the target is close to a plane",
    "curved": "the predicted surface near the target bends within the palm's size",
}
