"""FMU ``BogieTrack``: the TRACK contract over :class:`track_fmu.track_model.TrackModel` (physics there).

Bad parameters never raise (an exception escaping a callback is fmi2Fatal): initialisation logs one error
naming every culprit, every output is NaN and every later ``do_step`` returns False (the kit's failure latch).
"""
from bogie_core.contracts import TRACK
from bogie_core.slave_kit import ContractSlave
from track_fmu.track_model import OUTPUT_NAMES, GridOutputs, TrackModel


class BogieTrack(ContractSlave):
    """Track FMU: geometry, local frames and irregularities along a route at constant speed."""

    description = ("Track of the perfect-steering bogie vehicle (Li, thesis): curvature, cant, local track "
                   "frames of the wheelsets and bogies relative to the carbody and track irregularities, "
                   "as functions of time at constant speed")
    interface = TRACK
    state_format = "track_fmu-state-1"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)  # cheap: runs at build time and on every fmi2Instantiate / fmi2Reset
        self.outputs = self.slot(OUTPUT_NAMES)
        self.model, self.grid, self.time = None, None, 0.0
        self.slope_step = None  # the step the slopes are taken over: None = the communication_step parameter

    def setup(self):
        self.model = TrackModel(self.parameters(), self.start_time, self.stop_time)
        self.grid = GridOutputs(self.model)  # step ends compared with a tolerance, bounded look-ahead (issue 8)
        self.slope_step = None
        self._publish(self.start_time)
        self.log_info(f"{self.instance_name}: {self.model.describe()}")

    def _publish(self, t):
        """Outputs at t, with the slopes over :attr:`slope_step` (None: the ``communication_step`` parameter)."""
        out = self.model.outputs(t, self.slope_step)
        self.outputs.write(self.values, [out[n] for n in OUTPUT_NAMES])
        self.time = t

    def step(self, current_time, step_size):
        """Outputs at the end of the step on the host's grid t = start + k*h, tabulated in batches
        (:class:`~track_fmu.track_model.GridOutputs`), with the slopes over the grid step (a fixed-step host
        assumed; the ``communication_step`` parameter sets them at the start time only): a value depends on
        its grid time only, so a restored state reproduces the run bit for bit."""
        _, values, self.time = self.grid.at_step_end(current_time, step_size)
        self.outputs.write(self.values, values)
        self.slope_step = self.grid.cache["h"] if self.grid.cache is not None else float(step_size)

    def physics_state(self):
        return {"time": self.time, "slope_step": self.slope_step}

    def restore_physics_state(self, state):
        if self.failure is not None:  # saved after a failed initialisation: outputs NaN, steps refused
            self.model = None
            return
        if self.model is None or self.model.params != self.parameters():
            self.setup()
        self.slope_step = state.get("slope_step")
        self._publish(float(state["time"]))
