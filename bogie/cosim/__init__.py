"""Co-simulation: building the FMUs, the system description and its SSP I/O, the fmpy master and the scenarios."""
