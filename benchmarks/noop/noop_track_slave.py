"""No-op FMU with the TRACK interface: same variables, do_step does nothing (benchmark baseline)."""
from pythonfmu import Fmi2Slave

from bogie_core.contracts import TRACK
from bogie_core.slave_kit import (
    ContractValues,
    guard_library_exit,
    install_vectorised_access,
    keep_script_namespace_alive,
    register_contract,
)

keep_script_namespace_alive(globals())


class NoopTrack(Fmi2Slave):
    description = "no-op baseline with the TRACK interface of the perfect-steering bogie project"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        guard_library_exit(self)
        self.store = ContractValues(TRACK)
        register_contract(self, TRACK, self.store)
        install_vectorised_access(self, self.store)  # the same kit as the real FMUs

    def do_step(self, current_time, step_size):
        return True
