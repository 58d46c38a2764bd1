"""A simulated card with what the PCIe-6738 lacks: AO idle output behaviour and AO watchdog
expiration states (as a cDAQ chassis's watchdog covers its analog output modules), so that the
driver's use of them, where a card has them, is tested too."""

from dataclasses import replace

from simulators.daqmx_grpc.device import PCIE_6738

CARD_WITH_AO_SAFE_STATES = replace(
    PCIE_6738, product="AO card with safe states", ao_idle_behaviour=True, ao_watchdog_states=True
)
