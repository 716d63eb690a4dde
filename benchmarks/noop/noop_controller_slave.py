"""No-op FMU with the CONTROLLER interface: the same variables and slave kit, a step that does nothing (baseline)."""
from bogie_core.contracts import CONTROLLER
from bogie_core.slave_kit import ContractSlave


class NoopController(ContractSlave):
    description = "no-op baseline with the CONTROLLER interface of the perfect-steering bogie project"
    interface = CONTROLLER
