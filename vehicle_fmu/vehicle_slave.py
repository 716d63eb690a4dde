"""FMI 2.0 co-simulation slave of the vehicle (thin: registers the contract, delegates to VehicleSimulator)."""
import base64
import json
import operator

import numpy as np
from pythonfmu import Fmi2Slave

from bogie_core.contracts import LEVER_SLOTS, VEHICLE
from bogie_core.names import VEHICLE_INPUT_SLOPES
from bogie_core.slave_kit import (
    ContractValues,
    guard_library_exit,
    install_vectorised_access,
    keep_script_namespace_alive,
    log_error,
    register_contract,
)

keep_script_namespace_alive(globals())  # pythonfmu 0.7.0 re-executes this script on every instantiation

_BODIES = ("w1", "w2", "w3", "w4", "TL", "TR")
_W = ("w1", "w2", "w3", "w4")


class _LazyOutputs(ContractValues):
    """Contract values whose full output set is computed only when a non-fast output is read.

    Every step refreshes the cheap outputs a master exchanges or monitors; the rest (strokes,
    accelerations, creepages, pin forces, the coordinates) is computed on the first read after a step.
    """

    def __init__(self, interface, fast_names):
        super().__init__(interface)
        self.refresh = None  # callable that fills every output
        self.fast = frozenset(fast_names)

    def getter(self, var):
        name = var.name
        values = self.values
        if var.causality != "output" or name in self.fast or name == "distance":
            return lambda: values[name]

        def get():
            if self.refresh is not None:
                refresh, self.refresh = self.refresh, None
                refresh()
            return values[name]

        return get


class BogieVehicle(Fmi2Slave):
    author = "perfect-steering-bogie project"
    description = ("17-DOF linear lateral model of a bogie vehicle (W. Li's thesis) with the reconfigurable "
                   "joint B of the steering levers")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        guard_library_exit(self)  # pythonfmu 0.7.0 exit crash (slave_support)
        from vehicle_fmu.time_domain import VehicleSimulator

        self.store = _LazyOutputs(VEHICLE, VehicleSimulator.FAST_OUTPUT_NAMES)
        register_contract(self, VEHICLE, self.store)
        lazy = {v.name for v in VEHICLE if v.causality == "output"} - self.store.fast - {"distance"}
        install_vectorised_access(self, self.store, lazy.__contains__)
        self.sim = None
        self.error = None

    # ------------------------------------------------------------------ lifecycle
    def enter_initialization_mode(self):
        # provisional joint-B outputs from the parameters, so that a controller initialised before the
        # vehicle sees the initial configuration (the full set-up happens at exit)
        try:
            from vehicle_fmu.parameters import PRESETS
            from vehicle_fmu.time_domain import lever_slots

            v = self.store.values
            preset = PRESETS.get(v["preset"])
            if preset is not None:
                for slot, lever in zip(LEVER_SLOTS, lever_slots(preset.vehicle_type)):
                    v[f"jointB_state_{slot}"] = int(v["initial_joint_b"]) if lever is not None else 0
        except Exception as exc:  # never let an exception escape (fmi2Fatal)
            log_error(self, f"vehicle: provisional outputs failed: {exc}")

    def exit_initialization_mode(self):
        try:
            self._setup()
        except Exception as exc:  # never let an exception escape (fmi2Fatal)
            self.error = f"vehicle set-up failed: {exc}"
            log_error(self, self.error)

    def _setup(self):
        from vehicle_fmu.parameters import parse_override, vehicle_parameters
        from vehicle_fmu.time_domain import TrackInputs, VehicleSimulator

        v = self.store.values
        overrides = dict(parse_override(item) for item in v["overrides"].split(";") if item.strip())
        params = vehicle_parameters(v["preset"], overrides)
        self.sim = VehicleSimulator(params, v["speed"], v["conicity"], initial_joint_b=v["initial_joint_b"],
                                    lock_tolerance=v["lock_tolerance"], divergence_limit=v["divergence_limit"])
        self.sim.inputs = TrackInputs.from_vector(self._input_vector())  # outputs at t0 see the initial inputs
        self._publish(0.0)

    # names of the real inputs in TrackInputs order, built once (the step is called thousands of times)
    _REAL_INPUTS = ([f"curvature_{w}" for w in _W] + ["cant_deficiency"]
                    + [f"frame_yaw_{b}" for b in _BODIES] + [f"frame_lateral_{b}" for b in _BODIES]
                    + [f"frame_yaw_rate_{b}" for b in _BODIES] + [f"frame_lateral_rate_{b}" for b in _BODIES]
                    + [f"alignment_{w}" for w in _W] + [f"crosslevel_{w}" for w in _W])
    _COMMANDS = [f"jointB_command_{s}" for s in LEVER_SLOTS]
    _FORCES = [f"restoring_force_{s}" for s in LEVER_SLOTS]
    _real_inputs_of = staticmethod(operator.itemgetter(*_REAL_INPUTS))
    _slopes_of = staticmethod(operator.itemgetter(*VEHICLE_INPUT_SLOPES))
    _commands_of = staticmethod(operator.itemgetter(*_COMMANDS))
    _forces_of = staticmethod(operator.itemgetter(*_FORCES))

    def _input_vector(self):
        """The real track inputs as one vector in :data:`~vehicle_fmu.time_domain.INPUT_VECTOR_SLICES` order."""
        return np.array(self._real_inputs_of(self.store.values), dtype=float)

    def _publish(self, t):
        values = self.store.values
        values.update(zip(self.sim.FAST_OUTPUT_NAMES, self.sim.fast_output_values()))
        values["distance"] = values["start_distance"] + values["speed"] * t
        sim = self.sim
        self.store.refresh = lambda: values.update(sim.outputs())

    def do_step(self, current_time, step_size):
        if self.error:
            log_error(self, self.error)
            return False
        if self.store.rejected:
            log_error(self, f"t={current_time:g} s: step refused: " + "; ".join(self.store.rejected))
            self.store.rejected.clear()
            return False
        try:
            from vehicle_fmu.time_domain import input_problems

            v = self.store.values
            u, commands, forces = self._input_vector(), self._commands_of(v), self._forces_of(v)
            problems = input_problems(u, commands, forces)
            if problems:
                log_error(self, f"t={current_time:g} s: step refused: " + "; ".join(problems))
                return False
            slopes = self._slopes_of(v)  # all zero (unconnected): zero-order hold
            self.sim.set_input_vector(u, commands, forces, np.array(slopes, dtype=float) if any(slopes) else None)
            self.sim.step(step_size)
            self._publish(current_time + step_size)
            return True
        except Exception as exc:
            self.error = f"t={current_time:g} s: {exc}"
            log_error(self, self.error)
            return False

    # ------------------------------------------------------------------ state
    # The whole state is the contract values (parameters, inputs, outputs) plus the simulator's arrays;
    # pythonfmu's default would save registered variables only.
    def _get_fmu_state(self):
        if self.store.refresh is not None:  # make every output current before saving
            refresh, self.store.refresh = self.store.refresh, None
            refresh()
        return {"__values__": dict(self.store.values), "__error__": self.error,
                "__sim__": self.sim.get_state() if self.sim is not None else None}

    def _set_fmu_state(self, state):
        self.store.values.update(state["__values__"])
        self.error = state["__error__"]
        sim_state = state["__sim__"]
        if sim_state is not None:
            if self.sim is None:
                self._setup()
            self.sim.set_state(sim_state)

    @staticmethod
    def _fmu_state_to_bytes(state):
        s = dict(state)
        sim = s.pop("__sim__")
        if sim is not None:
            s["__sim__"] = {k: {"dtype": str(np.asarray(a).dtype), "shape": list(np.shape(a)),
                                "b64": base64.b64encode(np.ascontiguousarray(a).tobytes()).decode()}
                            for k, a in sim.items()}
        else:
            s["__sim__"] = None
        return json.dumps(s).encode("utf-8")

    @staticmethod
    def _fmu_state_from_bytes(data):
        s = json.loads(bytes(data).decode("utf-8"))
        if s["__sim__"] is not None:
            s["__sim__"] = {k: np.frombuffer(base64.b64decode(a["b64"]), dtype=a["dtype"]).reshape(a["shape"]).copy()
                            for k, a in s["__sim__"].items()}
        return s
