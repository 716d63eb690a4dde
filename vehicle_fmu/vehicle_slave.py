"""FMU ``BogieVehicle``: the VEHICLE contract over :class:`vehicle_fmu.time_domain.VehicleSimulator`.

Every step refreshes the cheap outputs a master exchanges or monitors; the rest (strokes, accelerations,
creepages, pin forces, the coordinates) is computed on the first read after a step.
"""
import numpy as np

from bogie_core.contracts import VEHICLE, resolve_choice
from bogie_core.errors import ParameterError
from bogie_core.names import LEVER_SLOTS, VEHICLE_INPUT_SLOPES, VEHICLE_REAL_INPUTS
from bogie_core.slave_kit import ContractSlave


class BogieVehicle(ContractSlave):
    description = ("17-DOF linear lateral model of a bogie vehicle (W. Li's thesis) with the reconfigurable "
                   "joint B of the steering levers")
    interface = VEHICLE
    state_format = "vehicle_fmu-state-1"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        from vehicle_fmu.time_domain import VehicleSimulator as Sim

        self.track_inputs = self.slot(VEHICLE_REAL_INPUTS)
        self.track_slopes = self.slot(VEHICLE_INPUT_SLOPES)  # first-order hold (issue 9)
        self.commands = self.slot(f"jointB_command_{s}" for s in LEVER_SLOTS)
        self.forces = self.slot(f"restoring_force_{s}" for s in LEVER_SLOTS)
        self.fast, self.full = self.slot(Sim.FAST_OUTPUT_NAMES), self.slot(Sim.OUTPUT_NAMES)
        self.joint_states = [self.vr[f"jointB_state_{s}"] for s in LEVER_SLOTS]
        self.lazy_outputs(n for n in Sim.OUTPUT_NAMES if n not in Sim.FAST_OUTPUT_NAMES)
        self.sim, self.built_from = None, None

    def preview(self):  # provisional joint-B states, so that a controller initialised first sees them
        from vehicle_fmu.parameters import PRESETS
        from vehicle_fmu.time_domain import lever_slots

        preset = PRESETS.get(resolve_choice(self.parameters(), "preset", VEHICLE)[0])  # None: setup names it
        if preset is not None:
            for vr, lever in zip(self.joint_states, lever_slots(preset.vehicle_type)):
                self.values[vr] = int(self.value("initial_joint_b")) if lever is not None else 0

    def setup(self):
        from vehicle_fmu.parameters import parse_overrides, vehicle_parameters
        from vehicle_fmu.time_domain import TrackInputs, VehicleSimulator

        v = self.value
        overrides = parse_overrides(v("overrides"))
        preset, problem = resolve_choice(self.parameters(), "preset", VEHICLE)  # preset_number > 0 first
        if problem:
            raise ParameterError([problem])
        self.sim = VehicleSimulator(vehicle_parameters(preset, overrides), v("speed"), v("conicity"),
                                    initial_joint_b=v("initial_joint_b"), lock_tolerance=v("lock_tolerance"),
                                    divergence_limit=v("divergence_limit"))
        self.built_from = self.parameters()
        self.sim.inputs = TrackInputs.from_vector(np.array(self.track_inputs.read(self.values)))  # outputs at t0
        self._publish(self.start_time)

    def step(self, current_time, step_size):
        from vehicle_fmu.time_domain import input_problems

        u = np.array(self.track_inputs.read(self.values))
        commands, forces = self.commands.read(self.values), self.forces.read(self.values)
        problems = input_problems(u, commands, forces)
        if problems:
            raise ParameterError(problems)
        slopes = self.track_slopes.read(self.values)  # all zero (unconnected): zero-order hold
        self.sim.set_input_vector(u, commands, forces, np.array(slopes) if any(slopes) else None)
        self.sim.step(step_size)
        self._publish(current_time + step_size)

    def _publish(self, t):
        self.fast.write(self.values, self.sim.fast_output_values())
        self.values[self.vr["distance"]] = self.value("start_distance") + self.value("speed") * t
        self.mark_stale()

    def refresh(self):
        self.full.write(self.values, self.sim.output_values())  # joint-B states as ints

    def physics_state(self):
        return None if self.sim is None else self.sim.get_state()

    def restore_physics_state(self, state):
        if state is None:
            self.sim = None
            return
        if self.sim is None or self.built_from != self.parameters():
            saved = list(self.values)
            self.setup()
            self.values[:] = saved  # the restored outputs, not the rebuilt vehicle's initial ones
        self.sim.set_state(state)
