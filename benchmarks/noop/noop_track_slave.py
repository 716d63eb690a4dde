"""No-op FMU with the TRACK interface: the same variables and slave kit, a step that does nothing (baseline)."""
from bogie_core.contracts import TRACK
from bogie_core.slave_kit import ContractSlave


class NoopTrack(ContractSlave):
    description = "no-op baseline with the TRACK interface of the perfect-steering bogie project"
    interface = TRACK
