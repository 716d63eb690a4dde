"""FMU ``BogieVehicle``: the VEHICLE contract over :class:`vehicle_fmu.nonlinear.NonlinearVehicleSimulator`.

The parameter ``contact`` chooses the wheel-rail contact (:mod:`vehicle_fmu.contact_choice`): 1 linear, the
thesis's model, where the simulator *is* :class:`vehicle_fmu.time_domain.VehicleSimulator` bit for bit; 2
nonlinear (issue 12). Every step refreshes the cheap outputs a master exchanges or monitors (the flange force and
flag among them); the rest (strokes, accelerations, creepages, pin forces, the coordinates, the wheel forces Y, Q
and Y/Q of the chosen contact model) is computed on the first read after a step.
"""
import numpy as np

from bogie_core.contracts import VEHICLE, resolve_choice
from bogie_core.errors import ParameterError
from bogie_core.names import LEVER_SLOTS, VEHICLE_INPUT_SLOPES, VEHICLE_REAL_INPUTS, WHEELSETS
from bogie_core.slave_kit import ContractSlave


#: The contact outputs refreshed every step (cheap: from the wheelsets' lateral displacements).
FLANGE_OUTPUT_NAMES = [f"flange_force_{w}" for w in WHEELSETS] + [f"flange_contact_{w}" for w in WHEELSETS]
#: The contact outputs computed on the first read after a step (the contact forces at the current state).
WHEEL_FORCE_OUTPUT_NAMES = ([f"lateral_wheel_force_{w}" for w in WHEELSETS]
                            + [f"vertical_wheel_force_{w}" for w in WHEELSETS]
                            + [f"derailment_quotient_{w}" for w in WHEELSETS])


class BogieVehicle(ContractSlave):
    description = ("17-DOF lateral model of a bogie vehicle (W. Li's thesis) with the reconfigurable joint B of "
                   "the steering levers; linear (the thesis's) or nonlinear wheel-rail contact")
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
        self.flange_outputs = self.slot(FLANGE_OUTPUT_NAMES)
        self.wheel_forces = self.slot(WHEEL_FORCE_OUTPUT_NAMES)
        self.lazy_outputs([n for n in Sim.OUTPUT_NAMES if n not in Sim.FAST_OUTPUT_NAMES] + WHEEL_FORCE_OUTPUT_NAMES)
        self.sim, self.built_from = None, None
        self.flange_stiffness = 0.0  # of the chosen contact: 0 for the linear one, which has no flange
        self.flange_clearance = 0.0  # of the vehicle parameters (set up at initialisation)

    def preview(self):  # provisional joint-B states, so that a controller initialised first sees them
        from vehicle_fmu.parameters import PRESETS
        from vehicle_fmu.time_domain import lever_slots

        preset = PRESETS.get(resolve_choice(self.parameters(), "preset", VEHICLE)[0])  # None: setup names it
        if preset is not None:
            for vr, lever in zip(self.joint_states, lever_slots(preset.vehicle_type)):
                self.values[vr] = int(self.value("initial_joint_b")) if lever is not None else 0

    def setup(self):
        from vehicle_fmu.contact import flange_forces
        from vehicle_fmu.contact_choice import contact_setting
        from vehicle_fmu.nonlinear import NonlinearVehicleSimulator
        from vehicle_fmu.parameters import parse_overrides, vehicle_parameters
        from vehicle_fmu.time_domain import TrackInputs

        v = self.value
        overrides = parse_overrides(v("overrides"))
        preset, problem = resolve_choice(self.parameters(), "preset", VEHICLE)  # preset_number > 0 first
        if problem:
            raise ParameterError([problem])
        contact, substeps = contact_setting(self.parameters())  # every contact problem at once
        params = vehicle_parameters(preset, overrides)
        self.sim = NonlinearVehicleSimulator(params, v("speed"), v("conicity"), contact=contact, substeps=substeps,
                                             initial_joint_b=v("initial_joint_b"),
                                             lock_tolerance=v("lock_tolerance"),
                                             divergence_limit=v("divergence_limit"))
        self.flange_forces = flange_forces
        self.flange_clearance = float(params.flange_clearance)
        self.flange_stiffness = 0.0 if contact is None else float(contact.flange_stiffness)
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
        fast = self.sim.fast_output_values()
        self.fast.write(self.values, fast)
        # the flange law on the wheelsets' lateral displacements from the track centre (the first four fast
        # outputs); tests/test_nl_cosim.py checks it against the simulator's contact_quantities()
        force, flag = self.flange_forces(fast[:4], self.flange_clearance, self.flange_stiffness)
        self.flange_outputs.write(self.values, force + flag)
        self.values[self.vr["distance"]] = self.value("start_distance") + self.value("speed") * t
        self.mark_stale()

    def refresh(self):
        self.full.write(self.values, self.sim.output_values())  # joint-B states as ints
        Y, Q = self.sim.wheel_forces()  # the flanging wheel's (the larger outward force)
        self.wheel_forces.write(self.values, Y.tolist() + [float(Q)] * len(WHEELSETS) + (Y / Q).tolist())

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
