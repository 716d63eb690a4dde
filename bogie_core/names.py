"""The domain names shared by the physics, the FMUs and the tools: written here once.

Pure Python: this module imports nothing.

Lever slots: signals that exist per steering lever use the slots L1..L4 = leading-bogie outboard, leading
inboard, trailing outboard, trailing inboard lever (Model I). Model II has one lever a bogie, in slots L1
(leading) and L3 (trailing); its L2 and L4 are unused (inputs ignored, outputs zero).
"""
from __future__ import annotations

__all__ = ["WHEELSETS", "BOGIES", "LEVER_SLOTS", "BODIES_WITH_FRAMES", "FLOOR_POINTS", "DOFS",
           "VEHICLE_REAL_INPUTS", "INPUT_VECTOR_SLICES", "N_VEHICLE_REAL_INPUTS", "VEHICLE_INPUT_SLOPES",
           "SLOPE_PREFIX",
           "JOINT_B_FREE", "JOINT_B_RESTORING", "JOINT_B_LOCKED", "COMMAND_FREE", "COMMAND_LOCK",
           "MODE_CONVENTIONAL", "MODE_PERFECT_STEERING", "MODE_RESTORING"]

#: Wheelsets 1..4, front to rear.
WHEELSETS = ("w1", "w2", "w3", "w4")
#: Bogie frames: leading (TL) and trailing (TR).
BOGIES = ("TL", "TR")
#: Steering-lever slots (see the module docstring).
LEVER_SLOTS = ("L1", "L2", "L3", "L4")
#: Bodies whose local track frame is given relative to the carbody's.
BODIES_WITH_FRAMES = WHEELSETS + BOGIES
#: Carbody floor points A..E of the ride analysis (thesis Eq. 5-1).
FLOOR_POINTS = ("A", "B", "C", "D", "E")
#: The 17 degrees of freedom, in the order of the model's matrices.
DOFS = ("y_w1", "psi_w1", "y_w2", "psi_w2", "y_w3", "psi_w3", "y_w4", "psi_w4",
        "y_TL", "psi_TL", "phi_TL", "y_TR", "psi_TR", "phi_TR", "y_b", "psi_b", "phi_b")

#: The vehicle's real track inputs in the order of its (37,) input vector: curvature w1..w4, cant deficiency,
#: then per body w1..w4, TL, TR the frame yaw, lateral offset, yaw rate and lateral rate, then alignment and
#: cross-level w1..w4. The vehicle contract lists its inputs in this order.
VEHICLE_REAL_INPUTS = (tuple(f"curvature_{w}" for w in WHEELSETS) + ("cant_deficiency",)
                       + tuple(f"frame_yaw_{b}" for b in BODIES_WITH_FRAMES)
                       + tuple(f"frame_lateral_{b}" for b in BODIES_WITH_FRAMES)
                       + tuple(f"frame_yaw_rate_{b}" for b in BODIES_WITH_FRAMES)
                       + tuple(f"frame_lateral_rate_{b}" for b in BODIES_WITH_FRAMES)
                       + tuple(f"alignment_{w}" for w in WHEELSETS)
                       + tuple(f"crosslevel_{w}" for w in WHEELSETS))
N_VEHICLE_REAL_INPUTS = len(VEHICLE_REAL_INPUTS)  # 37

#: Prefix of the first-order-hold slope variables (issue 9).
SLOPE_PREFIX = "slope_"
#: The slopes of :data:`VEHICLE_REAL_INPUTS` over the coming communication step, (u(t + h) - u(t)) / h, in the
#: same order: track outputs and vehicle inputs of the same names. A vehicle whose slopes stay zero (an importer
#: that leaves them unconnected) holds its inputs over each step (zero-order hold); with them it integrates
#: the inputs as linear within the step (first-order hold).
VEHICLE_INPUT_SLOPES = tuple(SLOPE_PREFIX + n for n in VEHICLE_REAL_INPUTS)


def _slices():
    groups = (("curvature_w", 4), ("cant_deficiency", 1), ("frame_yaw", 6), ("frame_lateral", 6),
              ("frame_yaw_rate", 6), ("frame_lateral_rate", 6), ("alignment", 4), ("crosslevel", 4))
    out, start = {}, 0
    for name, n in groups:
        out[name] = slice(start, start + n)
        start += n
    return out


#: Where each group of :data:`VEHICLE_REAL_INPUTS` sits in the (37,) input vector.
INPUT_VECTOR_SLICES = _slices()

# joint-B states reported by the vehicle (Li, thesis, Sec. 7.1.2-7.1.3)
JOINT_B_FREE, JOINT_B_RESTORING, JOINT_B_LOCKED = 0, 1, 2
# joint-B commands sent by a controller
COMMAND_FREE, COMMAND_LOCK = 0, 1
# controller mode per bogie
MODE_CONVENTIONAL, MODE_PERFECT_STEERING, MODE_RESTORING = 0, 1, 2
