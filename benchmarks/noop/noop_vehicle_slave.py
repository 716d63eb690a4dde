"""No-op FMU with the VEHICLE interface: same variables, do_step does nothing (benchmark baseline)."""
from pythonfmu import Fmi2Slave

from bogie_core.contracts import VEHICLE
from bogie_core.slave_kit import (
    ContractValues,
    guard_library_exit,
    install_vectorised_access,
    keep_script_namespace_alive,
    register_contract,
)

keep_script_namespace_alive(globals())


class NoopVehicle(Fmi2Slave):
    description = "no-op baseline with the VEHICLE interface of the perfect-steering bogie project"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        guard_library_exit(self)
        self.store = ContractValues(VEHICLE)
        register_contract(self, VEHICLE, self.store)
        install_vectorised_access(self, self.store)  # the same kit as the real FMUs

    def do_step(self, current_time, step_size):
        return True
