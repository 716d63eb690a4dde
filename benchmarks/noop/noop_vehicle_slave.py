"""No-op FMU with the VEHICLE interface: the same variables and slave kit, a step that does nothing (baseline)."""
from bogie_core.contracts import VEHICLE
from bogie_core.slave_kit import ContractSlave


class NoopVehicle(ContractSlave):
    description = "no-op baseline with the VEHICLE interface of the perfect-steering bogie project"
    interface = VEHICLE
